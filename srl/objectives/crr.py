"""Critic-Regularized Regression (Wang et al. 2020), the offline RL loss of the paper (Sec. 3.4).

``CRRLoss`` is a TorchRL ``LossModule``: a weighted-likelihood actor loss and a TD
critic loss (MSE or categorical); ``CriticWeightedPolicy`` acts with the trained pair.
"""

from __future__ import annotations

import math
from copy import deepcopy
from dataclasses import dataclass
from typing import Literal, Protocol, get_args

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import (
    ProbabilisticTensorDictSequential,
    TensorDictModule,
    TensorDictModuleBase,
    dispatch,
)
from tensordict.utils import NestedKey, unravel_key
from torch import Tensor, nn
from torch.distributions import Categorical, Distribution
from torchrl.objectives.common import LossModule
from torchrl.objectives.utils import ValueEstimators, _vmap_func, dispatch_value_estimator

from srl.nets.critic import CategoricalQValueHead
from srl.objectives.distributional import categorical_projection

WeightType = Literal["exp", "binary", "bc"]
AdvantageType = Literal["mean", "max"]
EnsembleReduce = Literal["min", "mean"]
EncoderUpdate = Literal["critic", "actor", "both"]
Selection = Literal["softmax", "argmax"]

NOT_RELABELLED = (
    "the batch has no {key}: dataset not relabelled: run the RewardRelabel transform "
    "or use reward=gt."
)


def _check_choice(key: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{key}={value!r} is not allowed; choose one of: {', '.join(allowed)}.")


# --- f, the advantage filter: one typed strategy per choice (Acme's crr/losses.py) ---


class WeightFn(Protocol):
    """Maps advantages ``(*batch,)`` to the non-negative weights ``f`` of the actor loss."""

    def __call__(self, advantage: Tensor, *, beta: float, max_weight: float) -> Tensor: ...


def exp_weight(advantage: Tensor, *, beta: float, max_weight: float) -> Tensor:
    """CRR-exp: ``f = min(exp(A / β), max_weight)`` (Wang et al. 2020, Sec. 3).

    The clip (20 by default) is Acme's and d3rlpy's; clamping the exponent at
    ``log(max_weight)`` gives the same values without overflowing to ``inf`` first.
    """
    return (advantage / beta).clamp(max=math.log(max_weight)).exp()


def binary_weight(advantage: Tensor, *, beta: float, max_weight: float) -> Tensor:
    """CRR-binary: ``f = 1[A > 0]`` (Wang et al. 2020, Sec. 3); ignores ``beta``, ``max_weight``."""
    return (advantage > 0).to(advantage.dtype)


def bc_weight(advantage: Tensor, *, beta: float, max_weight: float) -> Tensor:
    """Behaviour cloning: ``f = 1``, so the actor loss is the data's negative log-likelihood."""
    return torch.ones_like(advantage)


WEIGHT_FNS: dict[str, WeightFn] = {"exp": exp_weight, "binary": binary_weight, "bc": bc_weight}


# --- the baseline subtracted from Q(s, a) to form the advantage ---


class BaselineFn(Protocol):
    """Reduces ``Q(s, a_j)`` of ``m`` policy samples, ``(m, *batch)``, to ``(*batch,)``."""

    def __call__(self, sampled_q: Tensor) -> Tensor: ...


def mean_baseline(sampled_q: Tensor) -> Tensor:
    """CRR(mean): ``(1/m) Σ_j Q(s, a_j)``, ``a_j ~ π(·|s)`` (Wang et al. 2020, Sec. 3)."""
    return sampled_q.mean(dim=0)


def max_baseline(sampled_q: Tensor) -> Tensor:
    """CRR(max): ``max_j Q(s, a_j)``, ``a_j ~ π(·|s)`` (Wang et al. 2020, Sec. 3 and Table 1)."""
    return sampled_q.amax(dim=0)


BASELINE_FNS: dict[str, BaselineFn] = {"mean": mean_baseline, "max": max_baseline}


@dataclass
class CRRConfig:
    r"""Options of :class:`CRRLoss`; the maths they select.

    Actor loss, over a batch of logged ``(s, a)``:

    .. math::

        L_\pi = -\,\mathbb{E}\bigl[f(A(s, a)) \log \pi(a \mid s)\bigr],\qquad
        A(s, a) = Q(s, a) - b\bigl(Q(s, a_1), \dots, Q(s, a_m)\bigr),\;
        a_j \sim \pi(\cdot \mid s)

    with no gradient through ``A``; Q is the online critic, averaged over the ensemble.

    Attributes:
        weight: ``f``. ``"exp"``: :math:`\min(e^{A/\beta}, \text{max\_weight})`;
            ``"binary"``: :math:`1[A > 0]`; ``"bc"``: 1 (behaviour cloning).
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

    Examples:
        >>> CRRConfig(weight="binary", advantage="max").num_action_samples
        4
        >>> CRRConfig(weight="softmax")
        Traceback (most recent call last):
        ...
        ValueError: CRRConfig.weight='softmax' is not allowed; choose one of: exp, binary, bc.
    """

    weight: WeightType = "exp"
    advantage: AdvantageType = "mean"
    beta: float = 1.0
    max_weight: float = 20.0
    num_action_samples: int = 4
    num_qvalue_nets: int = 1
    target_ensemble: EnsembleReduce = "min"
    encoder_update: EncoderUpdate = "critic"

    def __post_init__(self) -> None:
        _check_choice("CRRConfig.weight", self.weight, tuple(WEIGHT_FNS))
        _check_choice("CRRConfig.advantage", self.advantage, tuple(BASELINE_FNS))
        _check_choice("CRRConfig.target_ensemble", self.target_ensemble, get_args(EnsembleReduce))
        _check_choice("CRRConfig.encoder_update", self.encoder_update, get_args(EncoderUpdate))
        for key in ("beta", "max_weight"):
            if not getattr(self, key) > 0:
                raise ValueError(f"CRRConfig.{key} must be > 0, got {getattr(self, key)!r}.")
        for key in ("num_action_samples", "num_qvalue_nets"):
            value = getattr(self, key)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"CRRConfig.{key} must be an integer >= 1, got {value!r}.")


def _independent_copies(module: nn.Module, n: int) -> list[nn.Module]:
    """``module`` and ``n - 1`` deep copies with freshly initialised parameters."""
    copies = [module]
    for _ in range(n - 1):
        copy = deepcopy(module)
        for sub in copy.modules():
            reset = getattr(sub, "reset_parameters", None)
            if sub is not copy and callable(reset):
                reset()
        copies.append(copy)
    return copies


class CRRLoss(LossModule):
    r"""CRR's actor and critic losses (Wang et al. 2020), as used by Konyushkova et al. (Sec. 3.4).

    Actor (see :class:`CRRConfig` for ``f`` and the baseline):

    .. math::

        L_\pi = -\,\mathbb{E}_{(s,a)\sim\mathcal{D}}\bigl[f(A(s,a)) \log\pi(a\mid s)\bigr].

    Critic, with targets from the target actor and critic and ``d`` = ``terminated``
    (a truncated step still bootstraps):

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
        actor_network: a ``ProbabilisticTensorDictSequential`` (``get_dist``), e.g.
            :func:`~srl.nets.actor.make_actor`.
        qvalue_network: reads observations (or the embedding) and ``action``, writes
            ``state_action_value`` ``(*batch, 1)`` and, if categorical,
            ``state_action_value_logits``; e.g. :func:`~srl.nets.critic.make_critic`.

    Keyword Args:
        encoder_network: optional shared encoder, e.g. :func:`~srl.nets.encoders.make_encoder`.
        config: the options; :class:`CRRConfig` defaults if ``None``.

    Output keys: ``loss_actor``, ``loss_qvalue`` (the trainer sums these) and, for
    logging, ``advantage_mean``, ``weight_mean``, ``qvalue_mean``, ``target_value_mean``.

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
        >>> obs = lambda: {"features": torch.randn(4, 5), "proprio": torch.randn(4, 33)}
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

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (``loss.set_keys(name=key)``).

        Attributes:
            action: logged action, and where the critic reads actions. Defaults to ``"action"``.
            value: the value estimator's next-state value key. Defaults to ``"state_value"``.
            state_action_value: the critic's Q output. Defaults to ``"state_action_value"``.
            state_action_value_logits: the categorical critic's logits.
                Defaults to ``"state_action_value_logits"``.
            reward: reward, read under ``"next"``. Defaults to ``"reward"``.
            done: done flag, read under ``"next"``. Defaults to ``"done"``.
            terminated: termination flag, read under ``"next"``. Defaults to ``"terminated"``.
        """

        action: NestedKey = "action"
        value: NestedKey = "state_value"
        state_action_value: NestedKey = "state_action_value"
        state_action_value_logits: NestedKey = "state_action_value_logits"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    default_value_estimator = ValueEstimators.TD0
    SUPPORTED_VALUE_ESTIMATORS = (ValueEstimators.TD0,)
    out_keys = [
        "loss_actor",
        "loss_qvalue",
        "advantage_mean",
        "weight_mean",
        "qvalue_mean",
        "target_value_mean",
    ]

    actor_network: ProbabilisticTensorDictSequential
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    qvalue_network: TensorDictModule
    qvalue_network_params: TensorDictParams
    target_qvalue_network_params: TensorDictParams
    encoder_network: TensorDictModule | None
    encoder_network_params: TensorDictParams
    target_encoder_network_params: TensorDictParams

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        qvalue_network: TensorDictModule,
        *,
        encoder_network: TensorDictModule | None = None,
        config: CRRConfig | None = None,
    ) -> None:
        super().__init__()
        self._in_keys = None
        self.config = config if config is not None else CRRConfig()
        self.reduction = "mean"
        self._weight_fn = WEIGHT_FNS[self.config.weight]
        self._baseline_fn = BASELINE_FNS[self.config.advantage]

        self.convert_to_functional(actor_network, "actor_network", create_target_params=True)

        heads = [m for m in qvalue_network.modules() if isinstance(m, CategoricalQValueHead)]
        self.distributional = bool(heads)
        if self.distributional:
            self.register_buffer("support", heads[0].support.detach().clone())
        num_nets = self.config.num_qvalue_nets
        self.convert_to_functional(
            qvalue_network if num_nets == 1 else _independent_copies(qvalue_network, num_nets),
            "qvalue_network",
            None if num_nets == 1 else num_nets,
            create_target_params=True,
        )

        if encoder_network is None:
            self.encoder_network = None
        else:
            self.convert_to_functional(
                encoder_network, "encoder_network", create_target_params=True
            )
        self._make_vmap()

    def _make_vmap(self) -> None:
        vmapped = _vmap_func(self.qvalue_network, (None, 0), randomness=self.vmap_randomness)
        if self.qvalue_network_params.ndim == 0:
            self._vmap_qvalue = lambda td, params: vmapped(td, params.unsqueeze(0))
        else:
            self._vmap_qvalue = vmapped

    def train(self, mode: bool = True) -> CRRLoss:
        """Sets the mode of the loss and of its functional modules (encoder augmentation)."""
        super().train(mode)
        for module in (self.actor_network, self.qvalue_network, self.encoder_network):
            if module is not None:
                module.train(mode)
        return self

    # --- keys ---

    @property
    def observation_keys(self) -> list[NestedKey]:
        """The root keys the loss (and the policy) read as the observation."""
        if self.encoder_network is not None:
            return list(self.encoder_network.in_keys)
        action = unravel_key(self.tensor_keys.action)
        keys = [*self.actor_network.in_keys, *self.qvalue_network.in_keys]
        return [k for k in dict.fromkeys(unravel_key(k) for k in keys) if k != action]

    def _critic_obs_keys(self) -> list[NestedKey]:
        action = unravel_key(self.tensor_keys.action)
        return [k for k in self.qvalue_network.in_keys if unravel_key(k) != action]

    def _set_in_keys(self) -> None:
        obs = self.observation_keys
        keys = [
            self.tensor_keys.action,
            *obs,
            *(unravel_key(("next", k)) for k in obs),
            unravel_key(("next", self.tensor_keys.reward)),
            unravel_key(("next", self.tensor_keys.done)),
            unravel_key(("next", self.tensor_keys.terminated)),
        ]
        self._in_keys = list(dict.fromkeys(keys))

    @property
    def in_keys(self) -> list[NestedKey]:
        if self._in_keys is None:
            self._set_in_keys()
        return self._in_keys

    @in_keys.setter
    def in_keys(self, values: list[NestedKey]) -> None:
        self._in_keys = values

    # --- value estimator ---

    def make_value_estimator(self, value_type: ValueEstimators | None = None, **hyperparams):
        """Builds the TD(0) estimator that holds ``γ``: ``loss.make_value_estimator(gamma=0.99)``.

        Only TD(0): the next-state value comes from a sampled target action on a flat
        batch of transitions, with no time dimension for TD(λ).
        """
        value_type, hp = self._prepare_value_estimator_kwargs(value_type, **hyperparams)
        if value_type is None:
            return self
        dispatch_value_estimator(
            self,
            value_type,
            supported=self.SUPPORTED_VALUE_ESTIMATORS,
            tensor_keys={
                "value": self.tensor_keys.value,
                "reward": self.tensor_keys.reward,
                "done": self.tensor_keys.done,
                "terminated": self.tensor_keys.terminated,
            },
            value_network=None,
            **hp,
        )
        return self

    # --- checks ---

    def _check_reward(self, tensordict: TensorDictBase) -> None:
        key = unravel_key(("next", self.tensor_keys.reward))
        if key not in tensordict.keys(include_nested=True):
            raise KeyError(NOT_RELABELLED.format(key=key))

    def _check_action(self, action: Tensor, dist: Distribution) -> None:
        expected = dist.event_shape[-1:]
        if action.shape[-1:] != expected:
            raise ValueError(
                f"the batch's {self.tensor_keys.action!r} has {action.shape[-1]} dimensions "
                f"but the actor's actions have {expected[0]}."
            )

    # --- functional calls ---

    def _encode(self, tensordict: TensorDictBase, params: TensorDictParams) -> TensorDictBase:
        """A shallow copy of ``tensordict`` with the encoder's outputs set (root keys only)."""
        out = tensordict.copy()
        with params.to_module(self.encoder_network, preserve_module_state=False):
            encoded = self.encoder_network(tensordict.select(*self.encoder_network.in_keys))
        for key in self.encoder_network.out_keys:
            out.set(key, encoded.get(key))
        return out

    def _embed(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Runs the encoder on ``s`` (online, with grad) and ``s'`` (target, no grad)."""
        if self.encoder_network is None:
            return tensordict
        embedded = self._encode(tensordict, self.encoder_network_params)
        with torch.no_grad():
            next_td = self._encode(tensordict.get("next"), self.target_encoder_network_params)
        embedded.set("next", next_td)
        return embedded

    def _route(self, tensordict: TensorDictBase, consumer: str) -> TensorDictBase:
        """Detaches the embedding unless ``consumer`` ("actor"/"critic") trains the encoder."""
        if self.encoder_network is None or self.config.encoder_update in (consumer, "both"):
            return tensordict
        routed = tensordict.copy()
        for key in self.encoder_network.out_keys:
            routed.set(key, routed.get(key).detach())
        return routed

    def _dist(self, tensordict: TensorDictBase, params: TensorDictParams) -> Distribution:
        with params.to_module(self.actor_network, preserve_module_state=False):
            return self.actor_network.get_dist(tensordict)

    def _qvalues(
        self, tensordict: TensorDictBase, action: Tensor, params: TensorDictParams
    ) -> TensorDictBase:
        """Runs every ensemble member; the output's batch is ``(K, *tensordict.batch_size)``."""
        inputs = tensordict.select(*self._critic_obs_keys())
        if action.shape[:-1] != inputs.batch_size:
            # m action samples per state: (*batch) -> (m, *batch), a view
            inputs = inputs.expand(*action.shape[:-1])
        inputs.set(self.tensor_keys.action, action)
        return self._vmap_qvalue(inputs, params)

    def _q(self, tensordict: TensorDictBase, action: Tensor, params: TensorDictParams) -> Tensor:
        out = self._qvalues(tensordict, action, params)
        return out.get(self.tensor_keys.state_action_value).squeeze(-1)  # (K, *b, 1) -> (K, *b)

    # --- losses ---

    def _advantage(self, tensordict: TensorDictBase, dist: Distribution) -> Tensor:
        """``A = Q(s, a) - b(Q(s, a_j))`` with the online critic's ensemble mean; no grad."""
        params = self.qvalue_network_params
        q_data = self._q(tensordict, tensordict.get(self.tensor_keys.action), params).mean(0)
        samples = dist.sample(torch.Size([self.config.num_action_samples]))  # (m, *B, A)
        q_samples = self._q(tensordict, samples, params).mean(0)  # (K, m, *B) -> (m, *B)
        return q_data - self._baseline_fn(q_samples)  # (*B)

    def _actor_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        dist = self._dist(self._route(tensordict, "actor"), self.actor_network_params)
        action = tensordict.get(self.tensor_keys.action)
        self._check_action(action, dist)
        log_prob = dist.log_prob(action)  # (*B)
        with torch.no_grad():
            advantage = self._advantage(tensordict, dist)
            weight = self._weight_fn(
                advantage, beta=self.config.beta, max_weight=self.config.max_weight
            )
        loss = self._reduce_loss(-(weight * log_prob), tensordict=tensordict)
        metadata = {
            "advantage_mean": self._reduce_loss(advantage, tensordict=tensordict),
            "weight_mean": self._reduce_loss(weight, tensordict=tensordict),
        }
        return loss, metadata

    def _discount(self, tensordict: TensorDictBase) -> Tensor:
        """``γ^n (1 - terminated)``, ``(*B, 1)``, with ``n`` = ``steps_to_next_obs`` if present."""
        estimator = self.value_estimator
        reward = tensordict.get(("next", self.tensor_keys.reward))
        gamma = estimator.gamma.to(reward.device)
        steps = tensordict.get(estimator.tensor_keys.steps_to_next_obs, None)
        if steps is not None:
            gamma = gamma ** steps.view_as(reward)
        done = tensordict.get(("next", self.tensor_keys.done))
        terminated = tensordict.get(("next", self.tensor_keys.terminated), default=done)
        return gamma * (~terminated).to(reward.dtype)

    def _qvalue_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        with torch.no_grad():
            next_td = tensordict.get("next")
            next_dist = self._dist(next_td, self.target_actor_network_params)
            self._check_action(tensordict.get(self.tensor_keys.action), next_dist)
            next_out = self._qvalues(
                next_td, next_dist.sample(), self.target_qvalue_network_params
            )  # batch (K, *B)
            next_q = next_out.get(self.tensor_keys.state_action_value)  # (K, *B, 1)
            if self.distributional:
                next_probs = next_out.get(self.tensor_keys.state_action_value_logits).softmax(-1)
                if self.config.target_ensemble == "min":
                    # the member with the lowest mean, per transition: (K, *B, N) -> (*B, N)
                    index = next_q.argmin(0, keepdim=True).expand_as(next_probs[:1])
                    next_probs = next_probs.gather(0, index).squeeze(0)
                else:
                    next_probs = next_probs.mean(0)
                reward = tensordict.get(("next", self.tensor_keys.reward))
                target_probs = categorical_projection(
                    next_probs, reward, self._discount(tensordict), self.support
                )  # (*B, N)
                target_value = (target_probs * self.support).sum(-1)  # (*B)
            else:
                reduce = torch.amin if self.config.target_ensemble == "min" else torch.mean
                next_value = reduce(next_q, dim=0)  # (K, *B, 1) -> (*B, 1)
                target_value = self.value_estimator.value_estimate(
                    tensordict, next_value=next_value
                ).squeeze(-1)  # (*B, 1) -> (*B)

        out = self._qvalues(
            self._route(tensordict, "critic"),
            tensordict.get(self.tensor_keys.action),
            self.qvalue_network_params,
        )
        pred = out.get(self.tensor_keys.state_action_value).squeeze(-1)  # (K, *B)
        if self.distributional:
            log_probs = out.get(self.tensor_keys.state_action_value_logits).log_softmax(-1)
            per_net = -(target_probs * log_probs).sum(-1)  # (K, *B, N) -> (K, *B)
        else:
            per_net = (pred - target_value).pow(2)  # (K, *B)
        loss = self._reduce_loss(per_net.sum(0), tensordict=tensordict)
        metadata = {
            "qvalue_mean": self._reduce_loss(pred.detach().mean(0), tensordict=tensordict),
            "target_value_mean": self._reduce_loss(target_value, tensordict=tensordict),
        }
        return loss, metadata

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        """``L_π`` and its logged entries (``advantage_mean``, ``weight_mean``)."""
        return self._actor_loss(self._embed(tensordict))

    def qvalue_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        """``L_Q`` and its logged entries (``qvalue_mean``, ``target_value_mean``)."""
        self._check_reward(tensordict)
        return self._qvalue_loss(self._embed(tensordict))

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Both losses on one batch, the encoder run once; see the class docstring."""
        self._check_reward(tensordict)
        embedded = self._embed(tensordict)
        loss_actor, metadata = self._actor_loss(embedded)
        loss_qvalue, metadata_qvalue = self._qvalue_loss(embedded)
        return TensorDict(
            {"loss_actor": loss_actor, "loss_qvalue": loss_qvalue, **metadata, **metadata_qvalue},
            batch_size=[],
        )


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
            td = tensordict
            if loss.encoder_network is not None:
                td = loss._encode(tensordict, loss.encoder_network_params)
            dist = loss._dist(td, loss.actor_network_params)
            samples = dist.sample(torch.Size([self.num_samples]))  # (m, *B, A)
            q = loss._q(td, samples, loss.qvalue_network_params).mean(0)  # (K, m, *B) -> (m, *B)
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
