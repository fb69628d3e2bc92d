"""The machinery CRR and D4PG share: actor, (ensemble) critic, encoder, targets, TD loss.

``ActorCriticLoss`` is a TorchRL ``LossModule`` base; subclasses say how the target
action is drawn at ``s'`` and what the actor minimises.
"""

from __future__ import annotations

from copy import deepcopy
from dataclasses import dataclass
from typing import Literal, get_args

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, dispatch
from tensordict.utils import NestedKey, unravel_key
from torch import Tensor, nn
from torch.distributions import Distribution
from torchrl.objectives.common import LossModule
from torchrl.objectives.utils import ValueEstimators, _vmap_func, dispatch_value_estimator

from srl.nets.critic import CategoricalQValueHead
from srl.objectives.distributional import categorical_point_mass, categorical_projection

EnsembleReduce = Literal["min", "mean"]
EncoderUpdate = Literal["critic", "actor", "both"]
Reduction = Literal["mean", "sum", "none"]

NOT_RELABELLED = (
    "the batch has no {key}: dataset not relabelled: run the RewardRelabel transform "
    "or use reward=gt."
)


def check_choice(key: str, value: str, allowed: tuple[str, ...]) -> None:
    """Raises ``ValueError`` naming ``key`` and the allowed values."""
    if value not in allowed:
        raise ValueError(f"{key}={value!r} is not allowed; choose one of: {', '.join(allowed)}.")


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


class TransitionLoss(LossModule):
    """What srl's losses over flat batches of logged transitions share: ``in_keys`` built on
    first use by :meth:`_set_in_keys` and rebuilt after :meth:`set_keys`, and a TD(0) value
    estimator that holds ``γ`` (``loss.make_value_estimator(gamma=0.99)``).

    Subclasses set ``self._in_keys = None`` in ``__init__`` and write :meth:`_set_in_keys`;
    their ``tensor_keys`` have ``value``, ``reward``, ``done`` and ``terminated``.
    """

    default_value_estimator = ValueEstimators.TD0
    SUPPORTED_VALUE_ESTIMATORS = (ValueEstimators.TD0,)

    def _set_in_keys(self) -> None:
        raise NotImplementedError

    def set_keys(self, **kwargs) -> None:
        super().set_keys(**kwargs)
        self._in_keys = None  # rebuilt from the new keys

    @property
    def in_keys(self) -> list[NestedKey]:
        if self._in_keys is None:
            self._set_in_keys()
        return self._in_keys

    @in_keys.setter
    def in_keys(self, values: list[NestedKey]) -> None:
        self._in_keys = values

    def make_value_estimator(self, value_type: ValueEstimators | None = None, **hyperparams):
        """Builds the TD(0) estimator that holds ``γ``: ``loss.make_value_estimator(gamma=0.99)``.

        Only TD(0): the next-state value comes from the target critic on a flat batch of
        transitions, with no time dimension for TD(λ).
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


class ActorCriticLoss(TransitionLoss):
    r"""An actor, a Q critic (optionally a vmapped ensemble) and a shared encoder, all with targets.

    The critic's TD loss is shared: with ``a'`` from :meth:`_target_action` and
    ``d`` = ``terminated`` (a truncated step still bootstraps),

    .. math::

        y = r + \gamma^n (1 - d)\, Q_{\bar\theta}(s', a'), \qquad
        L_Q = \sum_k \mathbb{E}\bigl[(Q_{\theta_k}(s, a) - y)^2\bigr],

    where :math:`Q_{\bar\theta}` reduces the target ensemble by ``target_ensemble``
    and ``n`` is ``steps_to_next_obs`` (1 without a ``MultiStep`` transform). With a
    categorical critic (:class:`~srl.nets.critic.CategoricalQValueHead`, detected in
    ``qvalue_network``) the target distribution of :math:`r + \gamma^n(1-d) Z_{\bar\theta}(s', a')`
    is projected onto the support
    (:func:`~srl.objectives.distributional.categorical_projection`) and
    :math:`L_Q = \sum_k \mathbb{E}[-\sum_i m_i \log p_{\theta_k, i}(s, a)]`.

    With ``return_weight`` :math:`w > 0` the target mixes in the logged episode's
    discounted return-to-go :math:`G = \sum_{k \ge 0} \gamma^k r_{t+k+1}` (key
    ``return_to_go``, e.g. from :meth:`srl.data.TrajectoryDataset.returns_to_go`):
    :math:`y_w = (1 - w)\,y + w\,G` (for the categorical critic, the mixture of the
    projected distribution and a projected point mass at :math:`G`). :math:`w = 1`
    regresses Q on Monte-Carlo returns: the value of the behaviour policy, which
    propagates a sparse success reward through a 300-step episode at once, where TD(0)
    needs tens of thousands of updates (docs/results/training.md). Departure from CRR: Wang et
    al.'s critic is the TD target alone (their eq. 1, ``w = 0``, ``agent=crr``); the
    Monte-Carlo critic of ``agent=crr_mc`` (``w = 1``) evaluates the data's behaviour,
    not the policy being learned.

    As TorchRL's TD3 and SAC losses: ``reduction="none"`` returns per-transition
    ``loss_*`` terms (the logged ``*_mean`` entries stay batch means); :meth:`forward`
    writes each transition's priority under ``td_error`` into the caller's batch (the
    critic loss of the transition, its largest over the ensemble: the squared TD error,
    or the cross-entropy for a categorical critic), which a
    :class:`~torchrl.data.TensorDictPrioritizedReplayBuffer` reads with
    ``update_tensordict_priority``; a batch's ``priority_weight`` (the buffer's
    importance weights) weights every loss term, as TorchRL's ``_reduce`` does. Nothing
    else in the caller's batch is written.

    Subclasses implement :meth:`_target_action` and :meth:`_actor_loss`.

    Args:
        actor_network: a :class:`~tensordict.nn.ProbabilisticTensorDictSequential` (``get_dist``).
        qvalue_network: reads observations (or the embedding) and ``action``, writes
            ``state_action_value`` ``(*batch, 1)`` and, if categorical,
            ``state_action_value_logits``.

    Keyword Args:
        encoder_network: optional shared encoder; it runs once on ``s`` (online
            parameters) and once on ``s'`` (target parameters) per batch.
        num_qvalue_nets: ensemble size; members start from independent initialisations.
        target_ensemble: ``"min"`` or ``"mean"`` over the target ensemble.
        encoder_update: which loss trains the encoder (``"critic"``, ``"actor"``, ``"both"``).
        return_weight: ``w`` in ``[0, 1]``, the share of the return-to-go in the target.
        reduction: ``"mean"`` (default), ``"sum"`` or ``"none"`` (per transition), as in
            every TorchRL loss.
        use_prioritized_weights: ``"auto"`` or ``True``: weight the losses by the batch's
            ``priority_weight`` when it has one; ``False``: ignore it.
        deactivate_vmap: run the critic ensemble as a plain loop instead of ``torch.vmap``
            (TorchRL's option of the same name); the results are the same.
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
            return_to_go: the logged discounted return from this step, read when
                :attr:`needs_return_to_go`. Defaults to ``"return_to_go"``.
            priority: where :meth:`forward` writes each transition's priority.
                Defaults to ``"td_error"``.
            priority_weight: the importance weights a prioritized buffer samples.
                Defaults to ``"priority_weight"``.
            episode: the logged episode's index, read with ``critic_folds > 1`` (its fold).
                Defaults to ``"episode"``.
        """

        action: NestedKey = "action"
        value: NestedKey = "state_value"
        state_action_value: NestedKey = "state_action_value"
        state_action_value_logits: NestedKey = "state_action_value_logits"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"
        return_to_go: NestedKey = "return_to_go"
        priority: NestedKey = "td_error"
        priority_weight: NestedKey = "priority_weight"
        episode: NestedKey = "episode"

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys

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
        num_qvalue_nets: int = 1,
        target_ensemble: EnsembleReduce = "min",
        encoder_update: EncoderUpdate = "critic",
        return_weight: float = 0.0,
        critic_folds: int = 1,
        reduction: Reduction | None = None,
        use_prioritized_weights: str | bool = "auto",
        deactivate_vmap: bool = False,
    ) -> None:
        super().__init__()
        if not 0.0 <= return_weight <= 1.0:
            raise ValueError(f"return_weight must be in [0, 1], got {return_weight!r}.")
        if critic_folds > 1 and critic_folds != num_qvalue_nets:
            raise ValueError(
                f"critic_folds={critic_folds} needs one critic per fold: num_qvalue_nets="
                f"{critic_folds}, got {num_qvalue_nets}."
            )
        self.critic_folds = int(critic_folds)
        reduction = "mean" if reduction is None else reduction
        check_choice("reduction", reduction, get_args(Reduction))
        self.return_weight = float(return_weight)
        self._in_keys = None
        self._last_qvalue: Tensor | None = None
        self.reduction = reduction
        self.use_prioritized_weights = use_prioritized_weights
        self.deactivate_vmap = deactivate_vmap
        self.target_ensemble = target_ensemble
        self.encoder_update = encoder_update

        self.convert_to_functional(actor_network, "actor_network", create_target_params=True)

        heads = [m for m in qvalue_network.modules() if isinstance(m, CategoricalQValueHead)]
        self.distributional = bool(heads)
        if self.distributional:
            self.register_buffer("support", heads[0].support.detach().clone())
        self.convert_to_functional(
            qvalue_network
            if num_qvalue_nets == 1
            else _independent_copies(qvalue_network, num_qvalue_nets),
            "qvalue_network",
            None if num_qvalue_nets == 1 else num_qvalue_nets,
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
        if self.qvalue_network_params.ndim == 0:
            # One critic: a plain functional call (vmap over a single member costs a
            # batched matmul per layer for nothing); the output gets the K = 1 dim.
            self._vmap_qvalue = self._single_qvalue
        else:
            self._vmap_qvalue = _vmap_func(
                self.qvalue_network,
                (None, 0),
                randomness=self.vmap_randomness,
                pseudo_vmap=self.deactivate_vmap,
            )

    def _single_qvalue(self, tensordict: TensorDictBase, params: TensorDictParams):
        with params.to_module(self.qvalue_network, preserve_module_state=False):
            return self.qvalue_network(tensordict).unsqueeze(0)  # (*B) -> (1, *B)

    def train(self, mode: bool = True) -> ActorCriticLoss:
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
        # the next observation feeds the TD target only (none with return_weight = 1)
        next_obs = [unravel_key(("next", k)) for k in obs] if self.return_weight < 1 else []
        keys = [
            self.tensor_keys.action,
            *obs,
            *next_obs,
            unravel_key(("next", self.tensor_keys.reward)),
            unravel_key(("next", self.tensor_keys.done)),
            unravel_key(("next", self.tensor_keys.terminated)),
        ]
        if self.needs_return_to_go:
            keys.append(unravel_key(self.tensor_keys.return_to_go))
        if self.critic_folds > 1:
            keys.append(unravel_key(self.tensor_keys.episode))
        self._in_keys = list(dict.fromkeys(keys))

    # --- checks ---

    def _check_reward(self, tensordict: TensorDictBase) -> None:
        key = unravel_key(("next", self.tensor_keys.reward))
        if key not in tensordict.keys(include_nested=True):
            raise KeyError(NOT_RELABELLED.format(key=key))

    def _check_action(self, action: Tensor, actor_dim: int) -> None:
        if action.shape[-1] != actor_dim:
            raise ValueError(
                f"the batch's {self.tensor_keys.action!r} has {action.shape[-1]} dimensions "
                f"but the actor's actions have {actor_dim}."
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
        """Runs the encoder on ``s`` (online, with grad) and ``s'`` (target, no grad; not
        with ``return_weight = 1``, whose target reads no ``s'``)."""
        if self.encoder_network is None:
            return tensordict
        embedded = self._encode(tensordict, self.encoder_network_params)
        if self.return_weight == 1:
            return embedded
        with torch.no_grad():
            next_td = self._encode(tensordict.get("next"), self.target_encoder_network_params)
        embedded.set("next", next_td)
        return embedded

    def _route(self, tensordict: TensorDictBase, consumer: str) -> TensorDictBase:
        """Detaches the embedding unless ``consumer`` ("actor"/"critic") trains the encoder."""
        if self.encoder_network is None or self.encoder_update in (consumer, "both"):
            return tensordict
        routed = tensordict.copy()
        for key in self.encoder_network.out_keys:
            routed.set(key, routed.get(key).detach())
        return routed

    def _dist(self, tensordict: TensorDictBase, params: TensorDictParams) -> Distribution:
        # on a selection: the actor's intermediate outputs (loc, scale) stay out of the
        # caller's batch
        inputs = tensordict.select(*self.actor_network.in_keys)
        with params.to_module(self.actor_network, preserve_module_state=False):
            return self.actor_network.get_dist(inputs)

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

    def _fold(self, tensordict: TensorDictBase) -> Tensor:
        """Each transition's fold, ``episode % critic_folds``, ``(*B)``: critic ``k`` trains on
        the other folds' episodes, and rates the actions of fold ``k``'s."""
        episode = tensordict.get(self.tensor_keys.episode, None)
        if episode is None:
            raise KeyError(
                f"critic_folds={self.critic_folds} needs each transition's episode index under "
                f"{self.tensor_keys.episode!r} (TrajectoryDataset batches carry it)."
            )
        reward = tensordict.get(("next", self.tensor_keys.reward))
        return episode.reshape(reward.shape[:-1]).long() % self.critic_folds

    def _held_out(self, values: Tensor, tensordict: TensorDictBase) -> Tensor:
        """``values`` ``(K, ..., *B)`` of the K critics to ``(..., *B)``: with
        ``critic_folds > 1``, each transition's value by the critic that never trained on its
        episode; else the ensemble mean."""
        if self.critic_folds == 1:
            return values.mean(0)
        fold = self._fold(tensordict)
        index = fold.expand(values.shape[1:])[None]  # (1, ..., *B)
        return values.gather(0, index).squeeze(0)

    # --- losses ---

    def _target_action(self, next_td: TensorDictBase) -> Tensor:
        """The action ``a'`` at ``s'`` (embedded by the target encoder), ``(*B, A)``; no grad."""
        raise NotImplementedError

    def _actor_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        """The actor's loss on an embedded batch, and its logged entries."""
        raise NotImplementedError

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

    @property
    def needs_return_to_go(self) -> bool:
        """Whether batches must carry ``return_to_go`` (``return_weight > 0``)."""
        return self.return_weight > 0

    @property
    def uses_target_networks(self) -> bool:
        """Whether any loss term reads the target networks: only the TD target does, so not
        with ``return_weight = 1`` (a Monte-Carlo critic), whose targets need no update."""
        return self.return_weight < 1

    def _return_to_go(self, tensordict: TensorDictBase) -> Tensor:
        """The batch's ``return_to_go``, ``(*B, 1)``; a clear error when it is missing."""
        key = self.tensor_keys.return_to_go
        value = tensordict.get(key, None)
        if value is None:
            raise KeyError(
                f"{type(self).__name__} needs the logged return-to-go under {key!r} in every "
                f"batch (return_weight={self.return_weight}; see needs_return_to_go): "
                "TrajectoryDataset.returns_to_go, which srl-train adds."
            )
        reward = tensordict.get(("next", self.tensor_keys.reward))
        return value.reshape(reward.shape).to(reward.dtype)

    def _td_target(self, tensordict: TensorDictBase) -> Tensor:
        """The TD target from the target actor and critic at ``s'``: the projected
        distribution ``(*B, N)`` for a categorical critic, else the value ``(*B, 1)``."""
        next_td = tensordict.get("next")
        next_action = self._target_action(next_td)  # (*B, A)
        self._check_action(tensordict.get(self.tensor_keys.action), next_action.shape[-1])
        next_out = self._qvalues(
            next_td, next_action, self.target_qvalue_network_params
        )  # batch (K, *B)
        next_q = next_out.get(self.tensor_keys.state_action_value)  # (K, *B, 1)
        if self.distributional:
            next_probs = next_out.get(self.tensor_keys.state_action_value_logits).softmax(-1)
            if self.target_ensemble == "min":
                # the member with the lowest mean, per transition: (K, *B, N) -> (*B, N)
                index = next_q.argmin(0, keepdim=True).expand_as(next_probs[:1])
                next_probs = next_probs.gather(0, index).squeeze(0)
            else:
                next_probs = next_probs.mean(0)
            reward = tensordict.get(("next", self.tensor_keys.reward))
            return categorical_projection(
                next_probs, reward, self._discount(tensordict), self.support
            )  # (*B, N)
        reduce = torch.amin if self.target_ensemble == "min" else torch.mean
        next_value = reduce(next_q, dim=0)  # (K, *B, 1) -> (*B, 1)
        return self.value_estimator.value_estimate(tensordict, next_value=next_value)

    def _qvalue_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        w = self.return_weight
        with torch.no_grad():
            # w = 1 (a Monte-Carlo critic): the TD target has weight 0, so neither the
            # target actor nor the target critic runs
            td_target = self._td_target(tensordict) if w < 1 else None
            if self.distributional:
                target_probs = td_target
                if w:
                    # a point mass at G (categorical_projection of any probs, shifted by
                    # G with discount 0)
                    point = categorical_point_mass(self._return_to_go(tensordict), self.support)
                    target_probs = point if td_target is None else (1 - w) * td_target + w * point
                target_value = (target_probs * self.support).sum(-1)  # (*B)
            else:
                target_value = td_target
                if w:
                    g = self._return_to_go(tensordict)
                    target_value = g if td_target is None else (1 - w) * td_target + w * g
                target_value = target_value.squeeze(-1)  # (*B, 1) -> (*B)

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
        if self.critic_folds > 1:  # critic k learns only from the other folds' episodes
            members = torch.arange(per_net.shape[0], device=per_net.device)
            fold = self._fold(tensordict)
            keep = members.view(-1, *[1] * fold.ndim) != fold[None]  # (K, *B)
            per_net = per_net * keep.to(per_net.dtype)
        weights = self._maybe_get_priority_weight(tensordict)
        loss = self._reduce_loss(per_net.sum(0), tensordict=tensordict, weights=weights)
        metadata = {
            "qvalue_mean": self._log_mean(pred.detach().mean(0), tensordict),
            "target_value_mean": self._log_mean(target_value, tensordict),
            # the priority, as TorchRL's TD3: the largest member's error, (K, *B) -> (*B)
            "td_error": per_net.detach().amax(0),
        }
        self._last_qvalue = pred.detach()  # (K, *B): Q(s, a) for the actor loss to reuse
        return loss, metadata

    def _log_mean(self, value: Tensor, tensordict: TensorDictBase) -> Tensor:
        """The batch mean of a logged entry, whatever ``reduction`` and ``priority_weight``."""
        return self._reduce_loss(value, tensordict=tensordict, reduction="mean")

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        """The actor's loss and its logged entries."""
        return self._actor_loss(self._embed(tensordict))

    def qvalue_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        """``L_Q`` and its logged entries (``qvalue_mean``, ``target_value_mean``), with
        ``td_error``, the ``(*B)`` priorities that :meth:`forward` writes."""
        self._check_reward(tensordict)
        return self._qvalue_loss(self._embed(tensordict))

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Both losses on one batch, the encoder run once."""
        self._check_reward(tensordict)
        embedded = self._embed(tensordict)
        # The critic loss first: its Q(s, a), detached, is the actor's Q(s, a) too (same
        # parameters, same batch), which saves one critic pass per update.
        loss_qvalue, metadata_qvalue = self._qvalue_loss(embedded)
        try:
            loss_actor, metadata = self._actor_loss(embedded)
        finally:
            self._last_qvalue = None
        tensordict.set(self.tensor_keys.priority, metadata_qvalue.pop("td_error"))
        return TensorDict(
            {"loss_actor": loss_actor, "loss_qvalue": loss_qvalue, **metadata, **metadata_qvalue},
            batch_size=[],
        )
