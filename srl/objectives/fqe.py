"""Fitted Q evaluation (Le et al. 2019): the value of a *fixed* policy from logged transitions.

``FQELoss`` is a TorchRL ``LossModule``: a TD critic of the given policy, whose target
network TorchRL's ``SoftUpdate``/``HardUpdate`` move; :meth:`FQELoss.value` reads
``Q(s, π(s))``, the off-policy estimate of the policy's value at ``s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import get_args

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictModuleBase, dispatch
from tensordict.utils import NestedKey, unravel_key
from torch import Tensor

from srl.objectives.actor_critic import NOT_RELABELLED, Reduction, TransitionLoss, check_choice

__all__ = ["FQELoss"]


class FQELoss(TransitionLoss):
    r"""Fitted Q evaluation of a fixed policy :math:`\pi` (Le, Voloshin & Yue 2019, Alg. 3).

    The critic regresses the policy's own TD target on logged transitions ``(s, a, r, s')``,
    with ``d`` = ``terminated`` (a truncated step still bootstraps) and ``c`` = ``reward_scale``:

    .. math::

        y = c\,r + \gamma^n (1 - d)\, Q_{\bar\theta}\bigl(s', \pi(s')\bigr), \qquad
        L_Q = \mathbb{E}\bigl[(Q_\theta(s, a) - y)^2\bigr],

    which is CRR's policy evaluation (Wang et al. 2020, eq. 1) with the actor frozen: the
    logged action ``a`` is what the critic is asked about, ``π(s')`` what it is bootstrapped
    from. Its fixed point is :math:`c\,Q^\pi`; :meth:`value` reads :math:`c\,Q^\pi(s, \pi(s))`.
    With rewards in ``[0, 1]`` and ``c = 1 - γ`` that is the *normalised* value, in
    ``[0, 1]``, and the regression targets stay of order 1 whatever ``γ``.

    The policy is not a submodule: nothing trains it, the loss's ``state_dict`` and
    ``parameters()`` hold the critic only, and ``loss.to(device)`` leaves it where it is.
    It is called under ``no_grad`` on a selection of its ``in_keys`` and must write
    ``tensor_keys.action``: srl's evaluation policy
    (:class:`~srl.objectives.ActorPolicy`, deterministic, or
    :class:`~srl.objectives.CriticWeightedPolicy`) is the one to evaluate.

    ``γ`` comes from the value estimator, ``loss.make_value_estimator(gamma=0.99)`` (TD(0);
    a batch's ``steps_to_next_obs``, from a ``MultiStep`` transform, is honoured). The
    critic has target parameters, updated by TorchRL's ``SoftUpdate(loss, tau=...)`` or
    ``HardUpdate(loss, value_network_update_interval=...)``; hard updates every ``k`` steps
    are Le et al.'s iterations of fitted Q.

    Args:
        policy: the fixed policy: reads ``policy.in_keys`` and writes ``action``.
        qvalue_network: reads observations and ``action``, writes ``state_action_value``
            ``(*batch, 1)``, e.g. ``TensorDictSequential(make_encoder(...),
            make_critic(...))``; a scalar head (:class:`~srl.nets.QValueHead`).

    Keyword Args:
        reward_scale: ``c`` > 0, the factor on the logged reward.
        reduction: ``"mean"`` (default), ``"sum"`` or ``"none"`` (per transition).

    Output keys: ``loss_qvalue`` and, for logging, ``qvalue_mean`` and ``target_value_mean``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> from torchrl.objectives import HardUpdate
        >>> from srl.nets import make_critic
        >>> policy = TensorDictModule(lambda s: s[..., :2].tanh(), ["observation"], ["action"])
        >>> loss = FQELoss(policy, make_critic(3, 2, in_keys=["observation"]), reward_scale=0.01)
        >>> _ = loss.make_value_estimator(gamma=0.99)
        >>> updater = HardUpdate(loss, value_network_update_interval=10)
        >>> batch = TensorDict({"observation": torch.randn(4, 3), "action": torch.rand(4, 2),
        ...     "next": {"observation": torch.randn(4, 3), "reward": torch.ones(4, 1),
        ...              "done": torch.zeros(4, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(4, 1, dtype=torch.bool)}}, batch_size=[4])
        >>> out = loss(batch)
        >>> sorted(out.keys())
        ['loss_qvalue', 'qvalue_mean', 'target_value_mean']
        >>> out["loss_qvalue"].backward()
        >>> updater.step()
        >>> loss.value(batch).shape
        torch.Size([4])
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (``loss.set_keys(name=key)``).

        Attributes:
            action: the logged action, what the critic reads and the policy writes.
                Defaults to ``"action"``.
            value: the value estimator's next-state value key. Defaults to ``"state_value"``.
            state_action_value: the critic's Q output. Defaults to ``"state_action_value"``.
            reward: reward, read under ``"next"``. Defaults to ``"reward"``.
            done: done flag, read under ``"next"``. Defaults to ``"done"``.
            terminated: termination flag, read under ``"next"``. Defaults to ``"terminated"``.
        """

        action: NestedKey = "action"
        value: NestedKey = "state_value"
        state_action_value: NestedKey = "state_action_value"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys

    qvalue_network: TensorDictModule
    qvalue_network_params: TensorDictParams
    target_qvalue_network_params: TensorDictParams

    def __init__(
        self,
        policy: TensorDictModuleBase,
        qvalue_network: TensorDictModule,
        *,
        reward_scale: float = 1.0,
        reduction: Reduction | None = None,
    ) -> None:
        super().__init__()
        reduction = "mean" if reduction is None else reduction
        check_choice("reduction", reduction, get_args(Reduction))
        if not reward_scale > 0:
            raise ValueError(f"reward_scale must be > 0, got {reward_scale!r}.")
        self.reduction = reduction
        self.reward_scale = float(reward_scale)
        self.__dict__["policy"] = policy  # not a submodule: frozen, out of the state_dict
        self._in_keys = None
        self.convert_to_functional(qvalue_network, "qvalue_network", create_target_params=True)

    # --- keys ---

    @property
    def observation_keys(self) -> list[NestedKey]:
        """The root keys the critic and the policy read as the observation."""
        action = unravel_key(self.tensor_keys.action)
        keys = [*self.qvalue_network.in_keys, *self.policy.in_keys]
        return [k for k in dict.fromkeys(unravel_key(k) for k in keys) if k != action]

    def _set_in_keys(self) -> None:
        obs = self.observation_keys
        keys = [
            self.tensor_keys.action,
            *obs,
            *(unravel_key(("next", k)) for k in obs),
            *(
                unravel_key(("next", getattr(self.tensor_keys, k)))
                for k in ("reward", "done", "terminated")
            ),
        ]
        self._in_keys = list(dict.fromkeys(keys))

    # --- the policy and the critic ---

    @torch.no_grad()
    def policy_action(self, tensordict: TensorDictBase) -> Tensor:
        """``π(s)``, ``(*B, A)``: the fixed policy on a selection of ``tensordict``."""
        inputs = tensordict.select(*self.policy.in_keys).copy()
        return self.policy(inputs).get(self.tensor_keys.action)

    def _q(self, tensordict: TensorDictBase, action: Tensor, params: TensorDictParams) -> Tensor:
        """``Q(s, action)``, ``(*B)``, with ``params`` (online or target)."""
        action_key = unravel_key(self.tensor_keys.action)
        obs = [k for k in self.qvalue_network.in_keys if unravel_key(k) != action_key]
        inputs = tensordict.select(*obs)
        inputs.set(self.tensor_keys.action, action)
        with params.to_module(self.qvalue_network, preserve_module_state=False):
            out = self.qvalue_network(inputs)
        return out.get(self.tensor_keys.state_action_value).squeeze(-1)  # (*B, 1) -> (*B)

    @torch.no_grad()
    def value(self, tensordict: TensorDictBase) -> Tensor:
        """``c Q(s, π(s))``, ``(*B)``, from the online critic: the estimate of the policy's
        (scaled) value at each state of ``tensordict``."""
        return self._q(tensordict, self.policy_action(tensordict), self.qvalue_network_params)

    # --- the loss ---

    def _target(self, tensordict: TensorDictBase) -> Tensor:
        """``y = c r + γ^n (1 - d) Q̄(s', π(s'))``, ``(*B)``; no grad."""
        next_td = tensordict.get("next")
        next_q = self._q(next_td, self.policy_action(next_td), self.target_qvalue_network_params)
        reward = tensordict.get(("next", self.tensor_keys.reward))  # (*B, 1)
        gamma = self.value_estimator.gamma.to(reward.device)
        steps = tensordict.get(self.value_estimator.tensor_keys.steps_to_next_obs, None)
        if steps is not None:
            gamma = gamma ** steps.view_as(reward)
        done = tensordict.get(("next", self.tensor_keys.done))
        terminated = tensordict.get(("next", self.tensor_keys.terminated), default=done)
        discount = gamma * (~terminated.bool()).to(reward.dtype)  # (*B, 1)
        target = self.reward_scale * reward + discount * next_q.unsqueeze(-1)
        return target.squeeze(-1)  # (*B, 1) -> (*B)

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The critic's loss on one batch of logged transitions."""
        key = unravel_key(("next", self.tensor_keys.reward))
        if key not in tensordict.keys(include_nested=True):
            raise KeyError(NOT_RELABELLED.format(key=key))
        with torch.no_grad():
            target = self._target(tensordict)
        pred = self._q(
            tensordict, tensordict.get(self.tensor_keys.action), self.qvalue_network_params
        )  # (*B)
        loss = self._reduce(pred - target)
        return TensorDict(
            {
                "loss_qvalue": loss,
                "qvalue_mean": pred.detach().mean(),
                "target_value_mean": target.mean(),
            },
            batch_size=[],
        )

    def _reduce(self, error: Tensor) -> Tensor:
        squared = error.pow(2)
        if self.reduction == "none":
            return squared
        return squared.sum() if self.reduction == "sum" else squared.mean()
