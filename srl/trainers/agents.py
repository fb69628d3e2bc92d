"""From an ``agent`` config to a loss, its target updater and the policy that acts."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from torch import Tensor
from torchrl.objectives import HardUpdate, LossModule, SoftUpdate
from torchrl.objectives.utils import TargetNetUpdater

from srl.envs.layout import PROPRIO_DIM, hand_frame_dim
from srl.nets import make_actor, make_critic, make_encoder
from srl.objectives import (
    ActorPolicy,
    BCLoss,
    CriticWeightedPolicy,
    CRRConfig,
    CRRLoss,
    D4PGConfig,
    D4PGLoss,
)

if TYPE_CHECKING:  # the schema lives with the configs; the trainer only reads its fields
    from srl.config import AgentConfig


@dataclass
class Agent:
    """What the trainer needs from an agent.

    Attributes:
        loss: the TorchRL loss module (its parameters are what the optimiser trains).
        updater: the target-network updater, ``None`` for BC.
        policy: what acts in evaluation.
    """

    loss: LossModule
    updater: TargetNetUpdater | None
    policy: torch.nn.Module


def make_agent(
    cfg: AgentConfig,
    *,
    obs: str,
    action_low: Tensor,
    action_high: Tensor,
    gamma: float,
    features_dim: int | None = None,
    proprio_dim: int = PROPRIO_DIM,
    num_props: int = 0,
    normalization: tuple[Tensor, Tensor] | None = None,
) -> Agent:
    """Builds the encoder, actor and critic of ``cfg`` and the loss that trains them.

    Args:
        cfg: the ``agent`` config.
        obs: ``"features"`` or ``"pixels"``: what the policy reads.
        action_low: the env's lower action bounds.
        action_high: the env's upper action bounds.
        gamma: discount.
        features_dim: size of ``features`` (``obs="features"``).
        proprio_dim: size of ``proprio``.
        num_props: props in ``features`` (the env's ``num_props``), for ``cfg.hand_frame``:
            the encoder then reads ``hand_frame`` too, which the env and the batches must
            carry (:func:`srl.jobs.train.policy_transform`).
        normalization: ``(loc, scale)`` of the feature encoder's
            :meth:`~srl.nets.FeatureEncoder.inputs`, set before the loss copies the
            targets (:func:`srl.jobs.train.feature_normalization` computes them).

    Returns:
        An :class:`Agent`.
    """
    if obs == "features":
        encoder = make_encoder(
            "features", features_dim=features_dim, proprio_dim=proprio_dim, embed_dim=None,
            hand_frame_dim=hand_frame_dim(features_dim, num_props) if cfg.hand_frame else 0,
        )  # fmt: skip
        if normalization is not None:
            encoder.module.set_normalization(*normalization)
    else:
        encoder = make_encoder("pixels", proprio_dim=proprio_dim, precision=cfg.pixel_precision)
    dim, hidden = encoder.module.out_dim, tuple(cfg.hidden_dims)
    actor = make_actor(dim, action_low, action_high, hidden_dims=hidden, std=cfg.actor_std)
    if cfg.name == "bc":
        loss = BCLoss(actor, encoder_network=encoder)
        return Agent(loss, None, ActorPolicy(loss))
    kwargs = (
        {"num_atoms": cfg.num_atoms, "v_min": cfg.v_min, "v_max": cfg.v_max}
        if cfg.critic == "categorical"
        else {}
    )
    critic = make_critic(dim, action_low.numel(), head=cfg.critic, hidden_dims=hidden, **kwargs)
    if cfg.name == "crr":
        config = CRRConfig(
            weight=cfg.weight,
            advantage=cfg.advantage,
            advantage_q=cfg.advantage_q,
            beta=cfg.beta,
            max_weight=cfg.max_weight,
            num_action_samples=cfg.num_action_samples,
            num_qvalue_nets=cfg.num_qvalue_nets,
            target_ensemble=cfg.target_ensemble,
            encoder_update=cfg.encoder_update,
            return_weight=cfg.return_weight,
        )
        loss = CRRLoss(actor, critic, encoder_network=encoder, config=config)
    else:
        config = D4PGConfig(
            num_qvalue_nets=cfg.num_qvalue_nets,
            target_ensemble=cfg.target_ensemble,
            encoder_update=cfg.encoder_update,
            return_weight=cfg.return_weight,
        )
        loss = D4PGLoss(actor, critic, encoder_network=encoder, config=config)
    loss.make_value_estimator(gamma=gamma)
    if cfg.target_update == "soft":
        updater = SoftUpdate(loss, tau=cfg.tau)
    else:
        updater = HardUpdate(loss, value_network_update_interval=cfg.hard_interval)
    if cfg.policy == "cwp":
        policy = CriticWeightedPolicy(loss, num_samples=cfg.cwp_samples, selection="argmax")
    else:
        policy = ActorPolicy(loss)
    return Agent(loss, updater, policy)
