"""From an ``agent`` config to a loss, its target updater and the policy that acts."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor
from torchrl.objectives import HardUpdate, LossModule, SoftUpdate
from torchrl.objectives.utils import TargetNetUpdater

from srl.envs.layout import PIXEL_EMBEDDING_KEY, PROPRIO_DIM, PROPRIO_KEY, hand_frame_dim
from srl.nets import EMBEDDING_KEY, FeatureEncoder, make_actor, make_critic, make_encoder
from srl.nets.precision import Precision
from srl.objectives import (
    ActorPolicy,
    BCLoss,
    CriticWeightedPolicy,
    CRRConfig,
    CRRLoss,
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
        precision: the arithmetic its nets run in (``fp32`` or ``bf16``).
    """

    loss: LossModule
    updater: TargetNetUpdater | None
    policy: torch.nn.Module
    precision: Precision = "fp32"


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
    precision: Precision = "fp32",
    frames: int = 1,
) -> Agent:
    """Builds the encoder, actor and critic of ``cfg`` and the loss that trains them.

    The loss is the one ``cfg.loss`` configures, taking those options as they are
    (:class:`~srl.objectives.CRRConfig`: :class:`~srl.objectives.CRRLoss`;
    :class:`~srl.objectives.D4PGConfig`: :class:`~srl.objectives.D4PGLoss`; none, as for
    ``agent=bc``: :class:`~srl.objectives.BCLoss`); ``cfg.model`` sizes the nets.

    Args:
        cfg: the ``agent`` config: a :class:`~srl.config.CRRAgentConfig`,
            :class:`~srl.config.D4PGAgentConfig` or :class:`~srl.config.BCAgentConfig`.
        obs: ``"features"``, ``"pixels"`` or ``"embedding"``: what the policy reads
            (``embedding``: a frozen pixel encoder's ``pixel_embedding`` and ``proprio``,
            standardised and concatenated as ``features`` are, so the actor and critic cost
            what a feature policy's do).
        action_low: the env's lower action bounds.
        action_high: the env's upper action bounds.
        gamma: discount.
        features_dim: size of ``features`` (``obs="features"``), or of ``pixel_embedding``
            (``obs="embedding"``).
        proprio_dim: size of ``proprio``.
        num_props: props in ``features`` (the env's ``num_props``), for ``cfg.model.hand_frame``:
            the encoder then reads ``hand_frame`` too, which the env and the batches must
            carry (:func:`srl.jobs.train.policy_transform`).
        normalization: ``(loc, scale)`` of the feature encoder's
            :meth:`~srl.nets.FeatureEncoder.inputs`, set before the loss copies the
            targets (:func:`srl.jobs.train.feature_normalization` computes them).
        precision: every net's arithmetic, ``fp32`` or ``bf16`` (:mod:`srl.nets.precision`;
            ``train.precision`` as :func:`~srl.nets.precision.resolve_precision` resolves it).
        frames: ``obs.policy_frames``: each vector input holds this many steps, concatenated
            (``features`` and ``embedding`` policies; the sizes above are one step's).

    Returns:
        An :class:`Agent`.
    """
    model = cfg.model
    if frames != 1 and obs == "pixels":
        raise ValueError(
            f"frames={frames}: a pixel policy reads one frame (features or embedding)."
        )
    if obs == "embedding":
        encoder = TensorDictModule(
            FeatureEncoder(frames * features_dim, frames * proprio_dim, embed_dim=None),
            in_keys=[PIXEL_EMBEDDING_KEY, PROPRIO_KEY], out_keys=[EMBEDDING_KEY],
        )  # fmt: skip
        if normalization is not None:
            encoder.module.set_normalization(*normalization)
    elif obs == "features":
        hand = hand_frame_dim(features_dim, num_props) if model.hand_frame else 0
        encoder = make_encoder(
            "features", features_dim=frames * features_dim, proprio_dim=frames * proprio_dim,
            embed_dim=None, hand_frame_dim=frames * hand, precision=precision,
        )  # fmt: skip
        if normalization is not None:
            encoder.module.set_normalization(*normalization)
    else:
        encoder = make_encoder("pixels", proprio_dim=proprio_dim, precision=precision)
    dim, hidden = encoder.module.out_dim, tuple(model.hidden_dims)
    actor = make_actor(
        dim, action_low, action_high, hidden_dims=hidden, std=model.actor_std, precision=precision
    )
    options = getattr(cfg, "loss", None)
    if options is None:  # BC: no critic, no loss options
        loss = BCLoss(actor, encoder_network=encoder)
        return Agent(loss, None, ActorPolicy(loss), precision)
    kwargs = (
        {"num_atoms": model.num_atoms, "v_min": model.v_min, "v_max": model.v_max}
        if model.critic == "categorical"
        else {}
    )
    critic = make_critic(
        dim, action_low.numel(), head=model.critic, hidden_dims=hidden, precision=precision,
        **kwargs,
    )  # fmt: skip
    loss_cls = CRRLoss if isinstance(options, CRRConfig) else D4PGLoss
    loss = loss_cls(actor, critic, encoder_network=encoder, config=options)
    loss.make_value_estimator(gamma=gamma)
    if cfg.target_update == "soft":
        updater = SoftUpdate(loss, tau=cfg.tau)
    else:
        updater = HardUpdate(loss, value_network_update_interval=cfg.hard_interval)
    if getattr(cfg, "policy", "actor") == "cwp":  # CRR's critic-weighted policy
        policy = CriticWeightedPolicy(loss, num_samples=cfg.cwp_samples, selection="argmax")
    else:
        policy = ActorPolicy(loss)
    return Agent(loss, updater, policy, precision)
