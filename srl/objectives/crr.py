"""Critic-Regularized Regression (Wang et al. 2020), the offline RL loss of the paper (Sec. 3.4).

``CRRLoss`` is a TorchRL ``LossModule``: a weighted-likelihood actor loss and a TD
critic loss (MSE or categorical); ``CriticWeightedPolicy`` acts with the trained pair.

Equations are cited by Wang et al.'s numbers (arXiv:2006.15134): eq. 1 the critic's
policy evaluation, eq. 2 the weighted regression of the policy, eq. 3 its binary ``f``
and eq. 4 its exponential ``f``, both of the advantage estimate ``Â`` from ``m`` policy
samples (their Sec. 3.2; the mean and max baselines are Table 1's CRR variants).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import ClassVar, Literal, Protocol, get_args

import torch
from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, TensorDictModuleBase
from torch import Tensor
from torch.distributions import Categorical, Distribution

from srl.nets.precision import precision_of
from srl.objectives.actor_critic import (
    NOT_RELABELLED,
    ActorCriticLoss,
    EncoderUpdate,
    EnsembleReduce,
    Reduction,
)
from srl.objectives.actor_critic import check_choice as _check_choice

WeightType = Literal["exp", "binary", "bc"]
AdvantageType = Literal["mean", "max"]
AdvantageQ = Literal["critic", "return"]
Selection = Literal["softmax", "argmax"]

__all__ = ["NOT_RELABELLED", "CRRConfig", "CRRLoss", "CriticWeightedPolicy"]


# --- f, the advantage filter: one typed strategy per choice (Acme's crr/losses.py) ---


class WeightFn(Protocol):
    """Maps advantages ``(*batch,)`` to the non-negative weights ``f`` of the actor loss."""

    def __call__(self, advantage: Tensor, *, beta: float, max_weight: float) -> Tensor: ...


def exp_weight(advantage: Tensor, *, beta: float, max_weight: float) -> Tensor:
    """CRR-exp: ``f = min(exp(A / β), max_weight)`` (Wang et al. 2020, eq. 4, clipped).

    The clip (20 by default) is Acme's and d3rlpy's; clamping the exponent at
    ``log(max_weight)`` gives the same values without overflowing to ``inf`` first.
    """
    return (advantage / beta).clamp(max=math.log(max_weight)).exp()


def binary_weight(advantage: Tensor, *, beta: float, max_weight: float) -> Tensor:
    """CRR-binary: ``f = 1[A > 0]`` (Wang et al. 2020, eq. 3); ignores ``beta``, ``max_weight``."""
    return (advantage > 0).to(advantage.dtype)


def bc_weight(advantage: Tensor, *, beta: float, max_weight: float) -> Tensor:
    """Behaviour cloning: ``f = 1`` in eq. 2 (Wang et al. 2020), the data's negative log-likelihood."""
    return torch.ones_like(advantage)


WEIGHT_FNS: dict[str, WeightFn] = {"exp": exp_weight, "binary": binary_weight, "bc": bc_weight}


# --- the baseline subtracted from Q(s, a) to form the advantage ---


class BaselineFn(Protocol):
    """Reduces ``Q(s, a_j)`` of ``m`` policy samples, ``(m, *batch)``, to ``(*batch,)``."""

    def __call__(self, sampled_q: Tensor) -> Tensor: ...


def mean_baseline(sampled_q: Tensor) -> Tensor:
    """CRR(mean): ``(1/m) Σ_j Q(s, a_j)``, ``a_j ~ π(·|s)``, the baseline of Wang et al.'s
    advantage estimate ``Â`` (Sec. 3.2, used in eqs. 3-4)."""
    return sampled_q.mean(dim=0)


def max_baseline(sampled_q: Tensor) -> Tensor:
    """CRR(max): ``max_j Q(s, a_j)``, ``a_j ~ π(·|s)`` (Wang et al. 2020, Sec. 3.2 and Table 1)."""
    return sampled_q.amax(dim=0)


BASELINE_FNS: dict[str, BaselineFn] = {"mean": mean_baseline, "max": max_baseline}


@dataclass
class CRRConfig:
    r"""Options of :class:`~srl.objectives.CRRLoss`; the maths they select.

    Actor loss, over a batch of logged ``(s, a)`` (Wang et al. 2020, eq. 2):

    .. math::

        L_\pi = -\,\mathbb{E}\bigl[f(A(s, a)) \log \pi(a \mid s)\bigr],\qquad
        A(s, a) = Q(s, a) - b\bigl(Q(s, a_1), \dots, Q(s, a_m)\bigr),\;
        a_j \sim \pi(\cdot \mid s)

    with no gradient through ``A``; Q is the online critic, averaged over the ensemble.
    The defaults are Wang et al.'s main variant: CRR-exp, mean baseline, ``β = 1``,
    ``m = 4``, a TD critic (``agent=crr``).

    Attributes:
        weight: ``f``. ``"exp"``: :math:`\min(e^{A/\beta}, \text{max\_weight})` (eq. 4,
            clipped); ``"binary"``: :math:`1[A > 0]` (eq. 3); ``"bc"``: 1 (behaviour cloning).
        advantage: the baseline ``b``: ``"mean"`` or ``"max"`` over the ``m`` samples.
        beta: ``β`` of ``"exp"`` (> 0).
        max_weight: upper clip of ``"exp"`` (> 0; Acme and d3rlpy use 20).
        num_action_samples: ``m`` (>= 1; CRR uses 4).
        num_qvalue_nets: size of the Q ensemble (>= 1); members start from independent
            initialisations and each regresses the same target; their losses are summed.
        target_ensemble: how the target critics' values at ``(s', a')`` combine:
            ``"min"`` (d3rlpy's CRR, clipped double-Q) or ``"mean"``. For the
            categorical critic, ``"min"`` takes the distribution of the member with
            the lowest mean and ``"mean"`` averages the probabilities.
        encoder_update: which loss trains a shared encoder; the others see its
            output detached. ``"critic"`` (DrQ's choice), ``"actor"`` or ``"both"``.
        return_weight: share ``w`` in ``[0, 1]`` of the logged return-to-go in the
            critic's target (:class:`~srl.objectives.actor_critic.ActorCriticLoss`);
            0 is CRR's TD target (eq. 1). Departure from CRR: ``w > 0`` (``agent=crr_mc``
            uses 1, a Monte-Carlo critic) makes Q the behaviour policy's value, not the
            learned policy's.
        advantage_q: the first term of ``A``. ``"critic"``: :math:`Q(s, a)`, CRR's;
            ``"return"``: the logged discounted return-to-go :math:`G` from ``(s, a)``
            (key ``return_to_go``), as in AWR (Peng et al. 2019): a one-sample estimate
            of the behaviour's :math:`Q(s, a)` that knows whether this episode succeeded.
            Departure from CRR: ``"return"`` (``agent=crr_mc``) filters on how the
            logged episode ended, where CRR's ``Â`` reads the critic only.
        critic_folds: ``F`` >= 1. With ``F > 1`` (``num_qvalue_nets = F``), *cross-fitted
            critics*: the episodes are split into ``F`` folds (``episode % F``), critic
            ``k`` learns only from the other folds' episodes, and each transition's ``Â`` is
            computed with the critic that never saw its episode. Departure from CRR (ours,
            off in every agent config): a Monte-Carlo critic fits each logged episode's own return,
            so on the data it trained on ``G - Q(s, a_j)`` is near 0 and ``1[Â > 0]`` close to
            a coin flip; a held-out critic's ``Q`` is the average over similar states' episodes.

    Examples:
        >>> CRRConfig(weight="binary", advantage="max").num_action_samples
        4
        >>> CRRConfig(weight="softmax")
        Traceback (most recent call last):
        ...
        ValueError: CRRConfig.weight='softmax' is not allowed; choose one of: exp, binary, bc.
    """

    #: How the checks name this config's keys (a Hydra schema built from it names the
    #: node it validates, e.g. ``agent.loss``).
    _config_key: ClassVar[str] = "CRRConfig"

    weight: WeightType = "exp"
    advantage: AdvantageType = "mean"
    beta: float = 1.0
    max_weight: float = 20.0
    num_action_samples: int = 4
    num_qvalue_nets: int = 1
    target_ensemble: EnsembleReduce = "min"
    encoder_update: EncoderUpdate = "critic"
    return_weight: float = 0.0
    advantage_q: AdvantageQ = "critic"
    critic_folds: int = 1

    def __post_init__(self) -> None:
        key = self._config_key
        if not 0.0 <= self.return_weight <= 1.0:
            raise ValueError(f"{key}.return_weight must be in [0, 1], got {self.return_weight!r}.")
        _check_choice(f"{key}.weight", self.weight, tuple(WEIGHT_FNS))
        _check_choice(f"{key}.advantage", self.advantage, tuple(BASELINE_FNS))
        _check_choice(f"{key}.advantage_q", self.advantage_q, get_args(AdvantageQ))
        _check_choice(f"{key}.target_ensemble", self.target_ensemble, get_args(EnsembleReduce))
        _check_choice(f"{key}.encoder_update", self.encoder_update, get_args(EncoderUpdate))
        for name in ("beta", "max_weight"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{key}.{name} must be > 0, got {getattr(self, name)!r}.")
        for name in ("num_action_samples", "num_qvalue_nets", "critic_folds"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{key}.{name} must be an integer >= 1, got {value!r}.")
        if self.critic_folds > 1 and self.num_qvalue_nets != self.critic_folds:
            raise ValueError(
                f"{key}.critic_folds={self.critic_folds} needs one critic per fold: set "
                f"num_qvalue_nets={self.critic_folds} (got {self.num_qvalue_nets})."
            )


class CRRLoss(ActorCriticLoss):
    r"""CRR's actor and critic losses (Wang et al. 2020), as used by Konyushkova et al. (Sec. 3.4).

    Actor, Wang et al.'s eq. 2 (see :class:`CRRConfig` for ``f`` and the baseline):

    .. math::

        L_\pi = -\,\mathbb{E}_{(s,a)\sim\mathcal{D}}\bigl[f(A(s,a)) \log\pi(a\mid s)\bigr].

    Critic, Wang et al.'s policy evaluation (eq. 1), with targets from the target actor
    and critic and ``d`` = ``terminated`` (a truncated step still bootstraps):

    .. math::

        y = r + \gamma (1 - d)\, Q_{\bar\theta}(s', a'),\quad a' \sim \pi_{\bar\phi}(\cdot\mid s'),
        \qquad L_Q = \sum_k \mathbb{E}\bigl[(Q_{\theta_k}(s, a) - y)^2\bigr],

    where :math:`Q_{\bar\theta}` reduces the target ensemble by ``target_ensemble``.
    With a categorical critic (:class:`~srl.nets.critic.CategoricalQValueHead`,
    detected in ``qvalue_network``), the target distribution of
    :math:`r + \gamma(1-d) Z_{\bar\theta}(s', a')` is projected onto the support
    (:func:`~srl.objectives.distributional.categorical_projection`) and
    :math:`L_Q = \sum_k \mathbb{E}[-\sum_i m_i \log p_{\theta_k, i}(s, a)]`.

    ``γ`` comes from the value estimator: ``loss.make_value_estimator(gamma=0.99)``
    (TD(0); n-step returns come from a ``MultiStep`` buffer transform, whose
    ``steps_to_next_obs`` is honoured). Actor, critic and encoder all have target
    parameters, updated by TorchRL's ``SoftUpdate(loss, tau=...)`` or
    ``HardUpdate(loss, value_network_update_interval=...)``.

    With ``encoder_network``, the encoder runs once per batch on ``s`` (online
    parameters) and once on ``s'`` (target parameters), and the actor and critic read
    its output: pass them heads that read the encoder's ``out_keys``. Without it,
    actor and critic read the observation keys themselves.

    Args:
        actor_network: a :class:`~tensordict.nn.ProbabilisticTensorDictSequential`
            (``get_dist``), e.g. :func:`~srl.nets.actor.make_actor`.
        qvalue_network: reads observations (or the embedding) and ``action``, writes
            ``state_action_value`` ``(*batch, 1)`` and, if categorical,
            ``state_action_value_logits``; e.g. :func:`~srl.nets.critic.make_critic`.

    Keyword Args:
        encoder_network: optional shared encoder, e.g. :func:`~srl.nets.encoders.make_encoder`.
        config: the options; :class:`CRRConfig` defaults if ``None``.
        reduction: ``"mean"`` (default), ``"sum"`` or ``"none"``, as in TorchRL's losses.
        use_prioritized_weights: weight by a batch's ``priority_weight`` (``"auto"``).
        deactivate_vmap: a loop over the critic ensemble instead of ``torch.vmap``.

    Output keys: ``loss_actor``, ``loss_qvalue`` (the trainer sums these) and, for
    logging, ``advantage_mean``, ``weight_mean``, ``qvalue_mean``, ``target_value_mean``.
    The batch gets ``td_error``, its priorities for a prioritized replay buffer
    (:class:`~srl.objectives.actor_critic.ActorCriticLoss`).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.objectives import SoftUpdate
        >>> from srl.nets import make_actor, make_critic, make_encoder
        >>> encoder = make_encoder("features", features_dim=5, embed_dim=16)
        >>> actor = make_actor(16, -torch.ones(9), torch.ones(9), hidden_dims=(32,))
        >>> critic = make_critic(16, 9, hidden_dims=(32,))
        >>> config = CRRConfig(weight="binary")
        >>> loss = CRRLoss(actor, critic, encoder_network=encoder, config=config)
        >>> _ = loss.make_value_estimator(gamma=0.99)
        >>> updater = SoftUpdate(loss, tau=0.005)
        >>> obs = lambda: {"features": torch.randn(4, 5), "proprio": torch.randn(4, 36)}
        >>> batch = TensorDict({**obs(), "action": torch.rand(4, 9) * 2 - 1, "next": {
        ...     **obs(), "reward": torch.rand(4, 1),
        ...     "done": torch.zeros(4, 1, dtype=torch.bool),
        ...     "terminated": torch.zeros(4, 1, dtype=torch.bool)}}, batch_size=[4])
        >>> out = loss(batch)
        >>> sorted(out.keys())  # doctest: +NORMALIZE_WHITESPACE
        ['advantage_mean', 'loss_actor', 'loss_qvalue', 'qvalue_mean',
         'target_value_mean', 'weight_mean']
        >>> (out["loss_actor"] + out["loss_qvalue"]).backward()
        >>> updater.step()
    """

    out_keys = [
        "loss_actor",
        "loss_qvalue",
        "advantage_mean",
        "weight_mean",
        "qvalue_mean",
        "target_value_mean",
    ]

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        qvalue_network: TensorDictModule,
        *,
        encoder_network: TensorDictModule | None = None,
        config: CRRConfig | None = None,
        reduction: Reduction | None = None,
        use_prioritized_weights: str | bool = "auto",
        deactivate_vmap: bool = False,
    ) -> None:
        config = config if config is not None else CRRConfig()
        super().__init__(
            actor_network,
            qvalue_network,
            encoder_network=encoder_network,
            num_qvalue_nets=config.num_qvalue_nets,
            target_ensemble=config.target_ensemble,
            encoder_update=config.encoder_update,
            return_weight=config.return_weight,
            critic_folds=config.critic_folds,
            reduction=reduction,
            use_prioritized_weights=use_prioritized_weights,
            deactivate_vmap=deactivate_vmap,
        )
        self.config = config
        self._weight_fn = WEIGHT_FNS[config.weight]
        self._baseline_fn = BASELINE_FNS[config.advantage]

    @property
    def needs_return_to_go(self) -> bool:
        """Whether batches must carry ``return_to_go`` (the critic's target or ``A`` reads it)."""
        return super().needs_return_to_go or self.config.advantage_q == "return"

    # --- losses ---

    def _advantage(self, tensordict: TensorDictBase, dist: Distribution) -> Tensor:
        """``Â = Q(s, a) - b(Q(s, a_j))`` (Wang et al. Sec. 3.2) with the online critic's
        ensemble mean; no grad.

        Departure from CRR: with ``advantage_q="return"`` (``agent=crr_mc``) the first
        term is the logged return-to-go ``G``, not ``Q(s, a)``, so ``f`` keeps the actions
        of episodes that went better than the policy's average, as the critic rates it.
        """
        params = self.qvalue_network_params
        samples = dist.sample(torch.Size([self.config.num_action_samples]))  # (m, *B, A)
        held_out = functools.partial(self._held_out, tensordict=tensordict)  # (K, ...) -> (...)
        if self._last_qvalue is not None:  # Q(s, a) from the critic loss of this batch
            q_data = held_out(self._last_qvalue)  # (K, *B) -> (*B)
            q_samples = held_out(self._q(tensordict, samples, params))  # (K, m, *B) -> (m, *B)
        else:
            # the logged action and the m samples in one critic pass: (1 + m, *B, A)
            actions = torch.cat([tensordict.get(self.tensor_keys.action)[None], samples])
            q_all = held_out(self._q(tensordict, actions, params))  # (K, 1+m, *B) -> (1+m, *B)
            q_data, q_samples = q_all[0], q_all[1:]
        if self.config.advantage_q == "return":
            # the logged return from (s, a) on: a one-sample estimate of Q^beta(s, a) that
            # knows how this episode ended, where the critic's Q(s, a) averages over them
            q_data = self._return_to_go(tensordict).squeeze(-1)  # (*B, 1) -> (*B)
        return q_data - self._baseline_fn(q_samples)  # (*B)

    def _actor_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        dist = self._dist(self._route(tensordict, "actor"), self.actor_network_params)
        action = tensordict.get(self.tensor_keys.action)
        self._check_action(action, dist.event_shape[-1])
        log_prob = dist.log_prob(action)  # (*B)
        with torch.no_grad():
            advantage = self._advantage(tensordict, dist)
            weight = self._weight_fn(
                advantage, beta=self.config.beta, max_weight=self.config.max_weight
            )
        loss = self._reduce_loss(
            -(weight * log_prob),
            tensordict=tensordict,
            weights=self._maybe_get_priority_weight(tensordict),
        )
        metadata = {
            "advantage_mean": self._log_mean(advantage, tensordict),
            "weight_mean": self._log_mean(weight, tensordict),
        }
        return loss, metadata

    def _target_action(self, next_td: TensorDictBase) -> Tensor:
        """``a' ~ π_targ(·|s')``, one sample."""
        return self._dist(next_td, self.target_actor_network_params).sample()


class CriticWeightedPolicy(TensorDictModuleBase):
    r"""CRR's critic-weighted policy (CWP; Wang et al. 2020, Sec. 3): act by re-ranking samples.

    Draws ``m`` actions :math:`a_j \sim \pi(\cdot\mid s)` and returns :math:`a_J` with
    :math:`P(J = j) = \mathrm{softmax}_j(Q(s, a_j) / \tau)` (``"softmax"``, as d3rlpy's
    ``predict``) or :math:`J = \arg\max_j Q(s, a_j)` (``"argmax"``). Q is the online
    critic's ensemble mean.

    It reads the loss's current online parameters, so it follows training without
    copies. It runs the networks in eval mode (no image augmentation) and restores
    their modes afterwards; the loss is not a submodule, so ``policy.eval()`` leaves
    training untouched.

    Args:
        loss: the trained :class:`CRRLoss`.

    Keyword Args:
        num_samples: ``m`` (>= 1).
        selection: ``"softmax"`` or ``"argmax"``.
        temperature: ``τ`` of ``"softmax"`` (> 0).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from srl.nets import make_actor, make_critic
        >>> actor = make_actor(3, -torch.ones(2), torch.ones(2), in_keys=["observation"])
        >>> critic = make_critic(3, 2, in_keys=["observation"])
        >>> policy = CriticWeightedPolicy(CRRLoss(actor, critic), num_samples=8)
        >>> policy(TensorDict(observation=torch.zeros(3), batch_size=[]))["action"].shape
        torch.Size([2])
    """

    def __init__(
        self,
        loss: CRRLoss,
        *,
        num_samples: int = 4,
        selection: Selection = "softmax",
        temperature: float = 1.0,
    ) -> None:
        super().__init__()
        _check_choice("CriticWeightedPolicy.selection", selection, get_args(Selection))
        if num_samples < 1 or not temperature > 0:
            raise ValueError(
                f"need num_samples >= 1 and temperature > 0, got {num_samples} and {temperature}."
            )
        self.__dict__["loss"] = loss
        self.num_samples = num_samples
        self.selection = selection
        self.temperature = temperature
        self.in_keys = loss.observation_keys
        self.out_keys = [loss.tensor_keys.action]

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        loss = self.loss
        modules = [
            m
            for m in (loss.actor_network, loss.qvalue_network, loss.encoder_network)
            if m is not None
        ]
        modes = [m.training for m in modules]
        for module in modules:
            module.eval()
        try:
            with precision_of(modules, "fp32"):  # acting: the float32 weights as they are
                td = tensordict
                if loss.encoder_network is not None:
                    td = loss._encode(tensordict, loss.encoder_network_params)
                dist = loss._dist(td, loss.actor_network_params)
                samples = dist.sample(torch.Size([self.num_samples]))  # (m, *B, A)
                q = loss._q(td, samples, loss.qvalue_network_params).mean(
                    0
                )  # (K, m, *B) -> (m, *B)
        finally:
            for module, mode in zip(modules, modes):
                module.train(mode)
        if self.selection == "argmax":
            index = q.argmax(0)  # (*B)
        else:
            index = Categorical(logits=(q / self.temperature).movedim(0, -1)).sample()  # (*B)
        index = index[None, ..., None].expand(1, *samples.shape[1:])  # (*B) -> (1, *B, A)
        action = samples.gather(0, index).squeeze(0)  # (m, *B, A) -> (*B, A)
        tensordict.set(self.out_keys[0], action)
        return tensordict
