"""``UpdateStep``: one whole gradient update of an srl loss, eager or compiled as a whole.

One update is: the loss module's forward on a batch, the sum of its ``loss_*`` terms,
backward, an optional gradient-norm clip, the optimiser's step, and the target networks'
update. :class:`UpdateStep` runs them in three parts:

1. *losses*: the forward and the sum;
2. the check: every ``loss_*`` term finite, else :class:`NonFiniteLossError` before the
   backward and before anything touches the weights;
3. *gradients and apply*: backward, the gradient norm (and clip), the optimiser step,
   ``zero_grad`` and the target update: ``SoftUpdate`` as one fused ``torch._foreach_lerp_`` over all target
   tensors (TorchRL's walks its TensorDicts every call: ~1 ms of a 5-10 ms update here),
   ``HardUpdate`` by its own counter; neither for a loss whose ``uses_target_networks`` is
   false (``crr_mc``'s Monte-Carlo critic reads no target network).

With ``compile=True`` the losses are one ``torch.compile`` graph whose backward
(AOTAutograd) the ``backward`` call runs, so the loss's TensorDict plumbing, its many small
ops and their gradients run as a few generated kernels around the matmuls (TorchRL's SOTA scripts compile their
update functions the same way). The rest stays eager: the apply half is already three fused
kernels (``_foreach_norm``, fused Adam, ``_foreach_lerp_``), and tracing it split into nine
graphs (the optimiser's ``step`` and ``zero_grad`` are not traceable, fused Adam is
``compiler.disable``-d), whose guard checks cost more than the kernels: 82 against 92
updates/s for the study's configuration here (lift features, crr_mc, batch 512, bf16).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import LossModule, SoftUpdate
from torchrl.objectives.utils import TargetNetUpdater

__all__ = ["NonFiniteLossError", "UpdateStep"]


class NonFiniteLossError(RuntimeError):
    """A loss term was NaN or infinite; training stopped before the optimiser stepped."""

    def __init__(self, step: int, key: str, value: float) -> None:
        super().__init__(
            f"non-finite loss at step {step}: {key} = {value}; training stopped, the last "
            "checkpoint (if any) is the last good one."
        )
        self.step, self.key, self.value = step, key, value


def _soft_update_lists(updater: SoftUpdate) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """The source and target tensors of a ``SoftUpdate``, paired as its ``step`` pairs them."""
    if not updater.initialized:
        updater.init_()
    sources, targets = [], []
    for key, param in updater._sources.items():
        target = updater._targets.get(f"target_{key}")
        source_leaves = param.flatten_keys()
        target_leaves = target.flatten_keys()
        for leaf in source_leaves.keys():
            sources.append(source_leaves.get(leaf).data)
            targets.append(target_leaves.get(leaf).data)
    return sources, targets


def _skip_memo_guards(guard_entries) -> list[bool]:
    """Keeps every dynamo guard but those on tensordict's type memo (``_TENSORCLASS_MEMO``,
    a cache of ``is_tensorclass`` per type): the first evaluation adds the env's types to
    it, and a guard on its length recompiled the loss once per run (13-20 s) for a cache
    whose contents cannot change what the graph computes."""
    return ["_TENSORCLASS_MEMO" not in entry.name for entry in guard_entries]


class UpdateStep:
    """One gradient update: losses, backward, clip, optimiser step, target update.

    Args:
        loss_module: a TorchRL loss whose output's ``loss_*`` entries are summed.
        optimizer: over ``loss_module``'s parameters (e.g. :func:`srl.optim.adam`).

    Keyword Args:
        updater: the target-network updater (``SoftUpdate``, ``HardUpdate``) or ``None``.
        clip_norm: clip the global gradient norm to this (``None``: no clip; the norm is
            reported either way as ``grad_norm``).
        compile: run the losses (and so their backward) under ``torch.compile``.

    Calling it with a batch returns the loss module's output, detached, plus
    ``grad_norm``; ``step`` counts its calls (the trainer passes its own count, which
    its checkpoints keep, for the error message).

    Raises:
        NonFiniteLossError: from a call whose ``loss_*`` term is not finite (the weights,
            the optimiser's state and the targets are left as they were).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.objectives import SoftUpdate
        >>> from srl.nets import make_actor, make_critic
        >>> from srl.objectives import CRRLoss
        >>> from srl.optim import adam
        >>> actor = make_actor(3, -torch.ones(2), torch.ones(2), in_keys=["observation"])
        >>> critic = make_critic(3, 2, in_keys=["observation"])
        >>> loss = CRRLoss(actor, critic)
        >>> _ = loss.make_value_estimator(gamma=0.99)
        >>> update = UpdateStep(loss, adam(loss.parameters(), lr=1e-3),
        ...                     updater=SoftUpdate(loss, tau=0.005))
        >>> obs = torch.randn(8, 3)
        >>> batch = TensorDict({"observation": obs, "action": torch.rand(8, 2) * 2 - 1,
        ...     "next": {"observation": obs, "reward": torch.ones(8, 1),
        ...              "done": torch.zeros(8, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(8, 1, dtype=torch.bool)}}, [8])
        >>> out = update(batch)
        >>> sorted(k for k in out.keys() if k.startswith("loss")), update.step
        (['loss_actor', 'loss_qvalue'], 1)
    """

    def __init__(
        self,
        loss_module: LossModule,
        optimizer: torch.optim.Optimizer,
        *,
        updater: TargetNetUpdater | None = None,
        clip_norm: float | None = None,
        compile: bool = False,
    ) -> None:
        self.loss_module, self.optimizer, self.updater = loss_module, optimizer, updater
        self.clip_norm = clip_norm
        self.step = 0
        loss_module.in_keys  # built once here, not on the first (traced) call  # noqa: B018
        self.params = [p for group in optimizer.param_groups for p in group["params"]]
        self._soft = None
        # a loss that reads no target network (a Monte-Carlo critic) skips their update;
        # the updater stays, so its counter is checkpointed as before
        self._update_targets = getattr(loss_module, "uses_target_networks", True)
        if isinstance(updater, SoftUpdate) and self._update_targets:
            self._soft = (*_soft_update_lists(updater), 1.0 - updater.eps)
        self._losses = self._eager_losses
        if compile:
            options = {"guard_filter_fn": _skip_memo_guards}
            self._losses = torch.compile(self._eager_losses, options=options)

    def _eager_losses(self, batch: TensorDictBase) -> tuple[TensorDictBase, torch.Tensor]:
        losses = self.loss_module(batch)
        return losses, sum(value for key, value in losses.items() if key.startswith("loss"))

    def _apply(self) -> torch.Tensor:
        grads = [p.grad for p in self.params if p.grad is not None]
        norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))
        if self.clip_norm is not None:
            scale = (self.clip_norm / (norm + 1e-6)).clamp(max=1.0)
            torch._foreach_mul_(grads, scale)
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        if self._soft is not None:
            sources, targets, weight = self._soft
            torch._foreach_lerp_(targets, sources, weight)
        return norm

    def __call__(self, batch: TensorDictBase, *, step: int | None = None) -> TensorDictBase:
        """One update on ``batch``; ``step`` names it in a :class:`NonFiniteLossError`
        (default: this object's count)."""
        losses, total = self._losses(batch)
        for key, value in losses.items():
            if key.startswith("loss") and not bool(torch.isfinite(value).all()):
                where = self.step if step is None else step
                raise NonFiniteLossError(where, key, float(value.detach().float().mean()))
        total.backward()  # the compiled graph's own backward (AOTAutograd) when compiled
        losses = losses.detach()
        norm = self._apply()
        if self.updater is not None and self._soft is None and self._update_targets:
            self.updater.step()  # HardUpdate: its counter copies every interval
        self.step += 1
        out = losses if isinstance(losses, TensorDict) else losses.to_tensordict()
        out.set("grad_norm", norm.detach())
        return out
