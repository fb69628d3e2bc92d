"""D4PG (Barth-Maron et al. 2018), distributional DDPG, on the same actor, critic and encoder.

The paper's supplementary compares CRR with D4PG under learned rewards; offline, D4PG's
actor climbs the critic wherever it extrapolates, which is what that comparison shows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, get_args

from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from torch import Tensor

from srl.objectives.actor_critic import (
    ActorCriticLoss,
    EncoderUpdate,
    EnsembleReduce,
    Reduction,
    check_choice,
)


@dataclass
class D4PGConfig:
    r"""Options of :class:`~srl.objectives.D4PGLoss`.

    Attributes:
        num_qvalue_nets: critic ensemble size (>= 1; D4PG uses one).
        target_ensemble: ``"min"`` or ``"mean"`` over the target ensemble.
        encoder_update: which loss trains a shared encoder: ``"critic"`` (default),
            ``"actor"`` or ``"both"``.
        return_weight: share ``w`` in ``[0, 1]`` of the logged return-to-go in the
            critic's target (0: D4PG's TD target).

    Examples:
        >>> D4PGConfig().num_qvalue_nets
        1
    """

    #: How the checks name this config's keys (a Hydra schema built from it names the
    #: node it validates, e.g. ``agent.loss``).
    _config_key: ClassVar[str] = "D4PGConfig"

    num_qvalue_nets: int = 1
    target_ensemble: EnsembleReduce = "min"
    encoder_update: EncoderUpdate = "critic"
    return_weight: float = 0.0

    def __post_init__(self) -> None:
        key = self._config_key
        if not 0.0 <= self.return_weight <= 1.0:
            raise ValueError(f"{key}.return_weight must be in [0, 1], got {self.return_weight!r}.")
        check_choice(f"{key}.target_ensemble", self.target_ensemble, get_args(EnsembleReduce))
        check_choice(f"{key}.encoder_update", self.encoder_update, get_args(EncoderUpdate))
        if not isinstance(self.num_qvalue_nets, int) or self.num_qvalue_nets < 1:
            raise ValueError(
                f"{key}.num_qvalue_nets must be an integer >= 1, got {self.num_qvalue_nets!r}."
            )


class D4PGLoss(ActorCriticLoss):
    r"""Distributional DDPG: a deterministic policy gradient through a (C51) critic.

    The policy is the actor's deterministic action :math:`\mu_\phi(s)`, the mode of the
    tanh-Gaussian (``dist.deterministic_sample``), so the same
    :func:`~srl.nets.actor.make_actor` serves CRR and D4PG. Actor loss, through the
    online critic's mean (ensemble mean) with the critic's parameters held fixed:

    .. math::

        L_\mu = -\,\mathbb{E}_{s\sim\mathcal{D}}\bigl[Q_\theta(s, \mu_\phi(s))\bigr].

    Critic: the TD loss of :class:`~srl.objectives.actor_critic.ActorCriticLoss` with
    the target policy's action :math:`a' = \mu_{\bar\phi}(s')`; categorical (as in
    D4PG) when ``qvalue_network`` has a categorical head, MSE (DDPG) otherwise.
    n-step returns: a ``MultiStep`` transform's ``steps_to_next_obs`` gives ``γⁿ``.

    Args:
        actor_network: a :class:`~tensordict.nn.ProbabilisticTensorDictSequential`, e.g.
            :func:`~srl.nets.actor.make_actor`.
        qvalue_network: e.g. :func:`~srl.nets.critic.make_critic` with
            ``head="categorical"``.

    Keyword Args:
        encoder_network: optional shared encoder.
        config: the options; :class:`D4PGConfig` defaults if ``None``.
        reduction: ``"mean"`` (default), ``"sum"`` or ``"none"``, as in TorchRL's losses.
        use_prioritized_weights: weight by a batch's ``priority_weight`` (``"auto"``).
        deactivate_vmap: a loop over the critic ensemble instead of ``torch.vmap``.

    Output keys: ``loss_actor``, ``loss_qvalue`` and, for logging, ``qvalue_mean``,
    ``target_value_mean``, ``policy_qvalue_mean``. The batch gets ``td_error``, its
    priorities for a prioritized replay buffer
    (:class:`~srl.objectives.actor_critic.ActorCriticLoss`).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.objectives import SoftUpdate
        >>> from srl.nets import make_actor, make_critic
        >>> actor = make_actor(3, -torch.ones(2), torch.ones(2), in_keys=["observation"])
        >>> critic = make_critic(3, 2, head="categorical", in_keys=["observation"])
        >>> loss = D4PGLoss(actor, critic)
        >>> _ = loss.make_value_estimator(gamma=0.99)
        >>> _ = SoftUpdate(loss, tau=0.005)
        >>> batch = TensorDict({"observation": torch.randn(4, 3), "action": torch.zeros(4, 2),
        ...     "next": {"observation": torch.randn(4, 3), "reward": torch.ones(4, 1),
        ...              "done": torch.zeros(4, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(4, 1, dtype=torch.bool)}}, [4])
        >>> sorted(loss(batch).keys())
        ['loss_actor', 'loss_qvalue', 'policy_qvalue_mean', 'qvalue_mean', 'target_value_mean']
    """

    out_keys = [
        "loss_actor",
        "loss_qvalue",
        "policy_qvalue_mean",
        "qvalue_mean",
        "target_value_mean",
    ]

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        qvalue_network: TensorDictModule,
        *,
        encoder_network: TensorDictModule | None = None,
        config: D4PGConfig | None = None,
        reduction: Reduction | None = None,
        use_prioritized_weights: str | bool = "auto",
        deactivate_vmap: bool = False,
    ) -> None:
        config = config if config is not None else D4PGConfig()
        super().__init__(
            actor_network,
            qvalue_network,
            encoder_network=encoder_network,
            num_qvalue_nets=config.num_qvalue_nets,
            target_ensemble=config.target_ensemble,
            encoder_update=config.encoder_update,
            return_weight=config.return_weight,
            reduction=reduction,
            use_prioritized_weights=use_prioritized_weights,
            deactivate_vmap=deactivate_vmap,
        )
        self.config = config

    def _target_action(self, next_td: TensorDictBase) -> Tensor:
        """``a' = μ_targ(s')``, the target actor's deterministic action."""
        return self._dist(next_td, self.target_actor_network_params).deterministic_sample

    def _actor_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        routed = self._route(tensordict, "actor")
        dist = self._dist(routed, self.actor_network_params)
        self._check_action(tensordict.get(self.tensor_keys.action), dist.event_shape[-1])
        action = dist.deterministic_sample  # (*B, A), differentiable in φ
        # The critic is a constant here: detached parameters, so only μ (and, per
        # encoder_update, the encoder) get gradients from L_μ.
        q = self._q(routed, action, self.qvalue_network_params.detach()).mean(0)  # (K, *B) -> (*B)
        loss = self._reduce_loss(
            -q, tensordict=tensordict, weights=self._maybe_get_priority_weight(tensordict)
        )
        return loss, {"policy_qvalue_mean": self._log_mean(q.detach(), tensordict)}
