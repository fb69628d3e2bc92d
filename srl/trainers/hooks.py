"""Trainer hooks for offline training: batches, targets, RNG, evaluation, checkpoints, NaN stop.

Each hook has ``state_dict``/``load_state_dict`` (TorchRL's ``TrainerHookBase``), so a
checkpoint holds everything a resumed run needs to continue bit-for-bit on CPU.
"""

from __future__ import annotations

import json
import logging
import os
import pickle
import random
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.objectives.utils import TargetNetUpdater
from torchrl.trainers.trainers import OptimizationStepper, Trainer, TrainerHookBase

from srl.evaluation import evaluate
from srl.rng import set_torch_rng_state, torch_rng_state
from srl.trainers.update import UpdateStep

log = logging.getLogger(__name__)

#: What a checkpoint holds beyond tensors and plain types: numpy's RNG state, a uint32
#: array (the array type, its dtype and numpy's array-rebuilding function).
RNG_STATE_GLOBALS = (
    np.ndarray, np.dtype, type(np.dtype(np.uint32)), np.ndarray.__reduce__(np.zeros(1))[0]
)  # fmt: skip


class UpdateStepper(OptimizationStepper):
    """TorchRL's optimisation stepper for srl: each update is one :class:`UpdateStep`
    call (losses, backward, clip, optimiser, targets; compiled as a whole with
    ``train.compile``), which refuses a non-finite ``loss_*`` term before it reaches the
    weights: :class:`NonFiniteLossError` names the step and the key, and no checkpoint is
    written after it.

    Args:
        update: the update step; its optimiser is the trainer's.
    """

    def __init__(self, update: UpdateStep) -> None:
        self.update = update

    def step(self, trainer: Trainer, sub_batch: TensorDictBase) -> TensorDictBase:
        return self.update(sub_batch, step=trainer._optim_count)


class ReturnToGo:
    """``batch -> batch``: adds each sampled row's logged return-to-go, read by ``"index"``.

    For :class:`SampleBatch`'s ``transform`` (a replay-buffer transform runs before the
    sample's ``"index"`` is set, so it could not look rows up).

    Args:
        table: ``(rows,)`` returns, e.g. :meth:`srl.data.TrajectoryDataset.returns_to_go`.
        key: where the ``(*batch, 1)`` value goes.
    """

    def __init__(self, table: torch.Tensor, key: str = "return_to_go") -> None:
        self.table, self.key = table, key

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        batch.set(self.key, self.table[batch.get("index")].unsqueeze(-1))
        return batch


class FrameHistory:
    """``batch -> batch``: each policy input over the policy's last ``frames`` steps, read by
    ``"index"``, as the env's ``CatFrames(N=frames, dim=-1, padding="same")`` gives it.

    Each of ``keys`` becomes the concatenation, on its last dim and oldest first, of its
    values at the ``frames - 1`` earlier steps of the row's episode and at the row itself;
    before the episode's first step that step is repeated. The next observation under
    ``"next"``, where the batch holds it, gets its own window (the row's ``frames - 2``
    earlier steps, the row, the next observation), so a transition never reads another
    episode. The earlier steps are read from the storage and go through ``transform`` first
    (e.g. :class:`~srl.envs.HandFrame`, which the batch's rows went through).

    For :class:`SampleBatch`'s ``transform``; :func:`srl.jobs.train.make_policy_env` builds
    the env side, so that a policy reads the same window offline and in the env.

    Args:
        dataset: the :class:`~srl.data.TrajectoryDataset` the batches come from.
        frames: steps per window, at least 2.
        keys: the policy's input keys (what its encoder reads).
        transform: what made the keys that are not stored, from stored ones.
    """

    def __init__(self, dataset, frames: int, keys, *, transform=None) -> None:
        if isinstance(frames, bool) or not isinstance(frames, int) or frames < 2:
            raise ValueError(f"FrameHistory needs frames >= 2, got {frames!r}.")
        self.dataset, self.frames, self.keys = dataset, frames, tuple(keys)
        self.transform = transform
        made = set(transform.out_keys) if transform is not None else set()
        read = tuple(transform.in_keys) if transform is not None else ()
        self.stored_keys = tuple(dict.fromkeys([*(k for k in self.keys if k not in made), *read]))

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        index = batch.get("index")
        rows = self.dataset.history_rows(index.reshape(-1), self.frames)  # (B, frames - 1)
        earlier = self.dataset.storage.rows(rows.reshape(-1), self.stored_keys)
        if self.transform is not None:
            earlier = self.transform(earlier)
        following = batch.get("next", None)
        for key in self.keys:
            now = batch.get(key)
            past = earlier.get(key).reshape(*now.shape[:-1], self.frames - 1, now.shape[-1])
            if following is not None and key in following.keys(include_nested=True):
                window = [past[..., 1:, :].flatten(-2), now, following.get(key)]
                following.set(key, torch.cat(window, -1))
            batch.set(key, torch.cat([past.flatten(-2), now], -1))
        return batch

    def __repr__(self) -> str:
        return f"{type(self).__name__}(frames={self.frames}, keys={list(self.keys)})"


class BatchTransforms:
    """``batch -> batch``: several batch transforms, in order (:class:`SampleBatch`'s
    ``transform`` takes one).

    Args:
        transforms: ``batch -> batch`` callables; ``None`` entries are left out.
    """

    def __init__(self, *transforms: Callable | None) -> None:
        self.transforms = tuple(t for t in transforms if t is not None)

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        for transform in self.transforms:
            batch = transform(batch)
        return batch

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(map(repr, self.transforms))})"


class SampleBatch(TrainerHookBase):
    """``process_optim_batch``: replaces the shim's empty batch with a dataset sample.

    Args:
        buffer: a TorchRL replay buffer (e.g. :class:`~srl.data.TrajectoryDataset`).
        transform: optional ``batch -> batch`` applied to each sample (e.g. a relabel).
        device: where batches go.
    """

    def __init__(self, buffer, *, transform: Callable | None = None, device="cpu") -> None:
        self.buffer, self.transform, self.device = buffer, transform, torch.device(device)

    def __call__(self, _: TensorDictBase) -> TensorDictBase:
        batch = self.buffer.sample()
        if self.transform is not None:
            batch = self.transform(batch)
        return batch.to(self.device) if batch.device != self.device else batch

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        pass

    def register(self, trainer: Trainer, name: str = "sample_batch") -> None:
        trainer.register_op("process_optim_batch", self)
        trainer.register_module(name, self)


class TargetUpdate(TrainerHookBase):
    """The checkpointed state of a TorchRL ``SoftUpdate``/``HardUpdate`` (and, with
    ``register(..., step=True)``, a ``post_optim`` hook that steps it; srl's trainer steps
    it inside :class:`UpdateStep` instead).

    :class:`~torchrl.objectives.HardUpdate` counts calls and copies on every
    ``(interval + 1)``-th; the counter is saved so that a resumed run copies on the same
    steps.
    """

    def __init__(self, updater: TargetNetUpdater) -> None:
        self.updater = updater

    def __call__(self) -> None:
        self.updater.step()

    def state_dict(self) -> dict[str, Any]:
        return {"counter": getattr(self.updater, "counter", None)}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        if state_dict.get("counter") is not None:
            self.updater.counter = state_dict["counter"]

    def register(self, trainer: Trainer, name: str = "target_update", *, step: bool = True) -> None:
        if step:
            trainer.register_op("post_optim", self)
        trainer.register_module(name, self)


class LRSchedule(TrainerHookBase):
    """``post_optim``: steps a ``torch.optim.lr_scheduler`` once per update; keeps its state.

    ``cosine`` is ``CosineAnnealingLR`` from the optimiser's learning rate to 0 over
    ``total_steps`` updates; for ``constant``, :meth:`make` gives no hook at all. The
    scheduler's state is checkpointed, so a resumed run continues the same curve.
    """

    def __init__(self, scheduler: torch.optim.lr_scheduler.LRScheduler) -> None:
        self.scheduler = scheduler

    @classmethod
    def make(
        cls, kind: str, optimizer: torch.optim.Optimizer, total_steps: int
    ) -> LRSchedule | None:
        """The hook for ``kind`` (``constant``: ``None``, nothing to step)."""
        if kind == "constant":
            return None
        if kind == "cosine":
            return cls(torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=total_steps))
        raise ValueError(f"lr_schedule must be 'constant' or 'cosine', got {kind!r}.")

    def __call__(self) -> None:
        self.scheduler.step()

    def state_dict(self) -> dict[str, Any]:
        return self.scheduler.state_dict()

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.scheduler.load_state_dict(state_dict)

    def register(self, trainer: Trainer, name: str = "lr_schedule") -> None:
        trainer.register_op("post_optim", self)
        trainer.register_module(name, self)


class RNGState(TrainerHookBase):
    """Not a hook: a checkpointed component holding the torch (CPU and, where this process
    initialised CUDA, every CUDA device's: :func:`srl.rng.torch_rng_state`), numpy and
    random states."""

    def state_dict(self) -> dict[str, Any]:
        torch_state = torch_rng_state()
        return {
            "torch": torch_state["cpu"],
            "cuda": torch_state["cuda"],
            "numpy": np.random.get_state(),
            "random": random.getstate(),
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        set_torch_rng_state({"cpu": state_dict["torch"], "cuda": state_dict.get("cuda", [])})
        np.random.set_state(state_dict["numpy"])
        random.setstate(state_dict["random"])

    def register(self, trainer: Trainer, name: str = "rng") -> None:
        trainer.register_module(name, self)


class Evaluation(TrainerHookBase):
    """``post_steps``: every ``every`` steps, the policy's success rate and return in the env.

    A fresh env from ``make_env`` per evaluation (so every evaluation sees the same start
    states when the env is seeded), under ``torch.random.fork_rng`` (so evaluating
    consumes none of the training RNG stream: the weights are the same with or without
    it). Results are logged (``eval/success_rate``, ``eval/return``), shown in the
    progress bar, and appended to ``history`` and to ``path`` (JSON lines).

    Args:
        policy: what acts (CWP, or the actor).
        make_env: builds the evaluation env.
        every: period in optimisation steps (> 0).
        episodes: episodes per evaluation.
        path: optional JSON-lines file.
        on_result: optional callback ``(step, EvalResult)`` (e.g. to keep the best weights).
    """

    def __init__(
        self,
        policy: Callable,
        make_env: Callable[[], EnvBase],
        *,
        every: int,
        episodes: int,
        path: str | Path | None = None,
        on_result: Callable | None = None,
    ) -> None:
        if every < 1 or episodes < 1:
            raise ValueError(f"need every >= 1 and episodes >= 1, got {every} and {episodes}.")
        self.policy, self.make_env = policy, make_env
        self.every, self.episodes = every, episodes
        self.path = None if path is None else Path(path)
        self.on_result = on_result
        self.history: list[dict] = []
        self._trainer: Trainer | None = None

    def __call__(self) -> None:
        trainer = self._trainer
        step = trainer._optim_count
        if step % self.every and step < trainer.total_frames:
            return
        if self.history and self.history[-1]["step"] == step:
            return
        self.run(step)

    def run(self, step: int) -> dict:
        env = self.make_env()
        loss = self._trainer.loss_module if self._trainer is not None else None
        mode = loss.training if loss is not None else None
        try:
            if loss is not None:
                loss.eval()
            with torch.random.fork_rng():
                result = evaluate(self.policy, env, self.episodes)
        finally:
            env.close()
            if loss is not None:
                loss.train(mode)
        entry = {"step": step, "success_rate": result.success_rate, "return": result.return_mean}
        self.history.append(entry)
        log.info(
            "step %d: success %.2f, return %.2f", step, result.success_rate, result.return_mean
        )
        if self.path is not None:
            with self.path.open("a") as f:
                f.write(json.dumps(entry) + "\n")
        if self._trainer is not None:
            trainer = self._trainer
            if trainer.logger is not None:
                trainer.logger.log_scalar("eval/success_rate", result.success_rate, step=step)
                trainer.logger.log_scalar("eval/return", result.return_mean, step=step)
            if trainer.progress_bar:
                trainer._pbar_str["success"] = result.success_rate
        if self.on_result is not None:
            self.on_result(step, result)
        return entry

    def state_dict(self) -> dict[str, Any]:
        return {"history": list(self.history)}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.history = list(state_dict["history"])

    def register(self, trainer: Trainer, name: str = "evaluation") -> None:
        self._trainer = trainer
        trainer.register_op("post_steps", self)
        trainer.register_module(name, self)


class Checkpoint(TrainerHookBase):
    """``post_steps``: every ``every`` steps (and at the end), the trainer's whole state.

    Written to ``<dir>/last.pt`` through a temporary file and an atomic rename, so a kill
    mid-write leaves the previous checkpoint intact; with ``keep_every``, also a copy at
    ``<dir>/step_<n>.pt`` every ``keep_every`` steps. ``load`` restores a trainer.

    Args:
        directory: where checkpoints go.
        every: period in optimisation steps (> 0).
        keep_every: optional period of the kept step copies.
    """

    FILE = "last.pt"

    def __init__(self, directory: str | Path, *, every: int, keep_every: int | None = None) -> None:
        if every < 1:
            raise ValueError(f"checkpoint every must be >= 1, got {every}.")
        self.directory = Path(directory)
        self.every, self.keep_every = every, keep_every
        self._trainer: Trainer | None = None

    @property
    def path(self) -> Path:
        return self.directory / self.FILE

    def __call__(self) -> None:
        trainer = self._trainer
        step = trainer._optim_count
        if step % self.every == 0 or step >= trainer.total_frames:
            self.save(trainer)
        if self.keep_every and step % self.keep_every == 0:
            torch.save(trainer.loss_module.state_dict(), self.directory / f"step_{step}.pt")

    def save(self, trainer: Trainer) -> Path:
        self.directory.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.FILE + ".tmp")
        torch.save({"trainer": trainer.state_dict(), "step": trainer._optim_count}, tmp)
        os.replace(tmp, self.path)
        return self.path

    @classmethod
    def load(cls, trainer: Trainer, path: str | Path) -> int:
        """Restores ``trainer`` from ``path``; returns the step it was saved at.

        The file is loaded weights-only (tensors, plain types and :data:`RNG_STATE_GLOBALS`):
        a checkpoint that would run code when unpickled is refused, not run.

        Raises:
            pickle.UnpicklingError: the file holds anything else.
        """
        try:
            with torch.serialization.safe_globals(list(RNG_STATE_GLOBALS)):
                state = torch.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError as error:
            reason = str(error).strip().splitlines()[0]
            raise pickle.UnpicklingError(
                f"{path}: refusing to load it: a checkpoint may hold only tensors, plain types "
                f"and RNG states (a weights-only load), and this one holds more ({reason}). "
                "It was not written by srl-train: delete it, or resume from another run."
            ) from None
        trainer.load_state_dict(state["trainer"])
        return int(state["step"])

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        pass

    def register(self, trainer: Trainer, name: str = "checkpoint") -> None:
        self._trainer = trainer
        trainer.register_op("post_steps", self)
