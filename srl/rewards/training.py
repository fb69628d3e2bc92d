"""Training reward heads on pools of labelled rows, selected and stopped early on V.

:func:`train_reward` trains one head: :class:`~srl.rewards.pools.PoolSampler` draws each
batch equally from every pool (a pool is one expectation of the paper's loss),
:func:`train_step` takes one gradient step, :func:`evaluate` scores V every
``eval_every`` steps, and the best state is kept and checkpointed. :class:`HeadTrainer`
is what a :class:`~srl.rewards.methods.RewardMethod` trains with: it builds each head
from the ``reward`` config, trains it on the method's pools and reports it.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import Tensor
from tqdm.auto import tqdm

from srl.data.annotate import Annotations
from srl.metrics import reward_quality
from srl.nets.precision import resolve_precision
from srl.optim import adam
from srl.rewards.config import RewardConfig
from srl.rewards.losses import LossFn, pooled_bce
from srl.rewards.models import NetReward
from srl.rewards.nets import input_keys
from srl.rewards.pools import Pool, PoolSampler, RowCache
from srl.rng import set_torch_rng_state, torch_rng_state

log = logging.getLogger(__name__)

__all__ = [
    "FitReport",
    "HeadTrainer",
    "TrainResult",
    "TrainSettings",
    "evaluate",
    "score_rows",
    "train_reward",
    "train_step",
]


@dataclass
class TrainSettings:
    """How one reward head trains.

    Attributes:
        steps: gradient steps (at most; early stopping may end sooner).
        batch_size: rows per step, shared equally among the pools.
        lr, weight_decay: Adam's.
        eval_every: steps between scores on V.
        patience: evaluations without improvement before stopping (0: never).
        metric: the :mod:`srl.metrics` field that selects the best state.
        seed: for the batches and the initialisation.
        progress: show a tqdm bar.
        desc: the bar's label.
        checkpoint: a file to write the latest state to at each evaluation (and resume
            from if it exists and ``resume``).
        resume: continue from ``checkpoint`` when it exists.
    """

    steps: int = 2000
    batch_size: int = 256
    lr: float = 3e-4
    weight_decay: float = 0.0
    eval_every: int = 200
    patience: int = 10
    metric: str = "auc_pr"
    seed: int = 0
    progress: bool = True
    desc: str = "reward"
    checkpoint: Path | None = None
    resume: bool = True


@dataclass
class TrainResult:
    """What training did: the best V score, when, and every evaluation."""

    best_step: int
    best_value: float
    metric: str
    steps_done: int
    stopped_early: bool
    history: list[dict] = field(default_factory=list)

    @property
    def best(self) -> dict:
        """The evaluation at ``best_step`` (every metric), or ``{}`` without V."""
        return next((h for h in self.history if h["step"] == self.best_step), {})


@torch.no_grad()
def score_rows(model: NetReward, cache: RowCache, rows: Tensor, chunk: int | None = None) -> Tensor:
    """R of ``rows``' next states, ``(n,)``, in eval mode and batched chunks (``None``: the
    model's :meth:`~srl.rewards.models.RewardModel.chunk_rows`)."""
    was_training = model.training
    model.eval()
    chunk = chunk or model.chunk_rows()
    out = [
        torch.sigmoid(model.logits(*cache.get(rows[i : i + chunk]))).reshape(-1).cpu()
        for i in range(0, len(rows), chunk)
    ]
    model.train(was_training)
    return torch.cat(out) if out else torch.zeros(0)


def train_step(
    model: NetReward, optimizer: torch.optim.Optimizer, sampler: PoolSampler,
    loss_fn: LossFn | None = None,
) -> Tensor:  # fmt: skip
    """One gradient step on one batch of ``sampler``; returns the batch's loss before it.

    Args:
        model: the reward model, in train mode.
        optimizer: over ``model``'s parameters.
        sampler: draws the batch.
        loss_fn: maps ``{pool: (logits, targets)}`` to the loss; ``None``: the weighted
            sum of per-pool cross-entropies, :func:`~srl.rewards.losses.pooled_bce` over
            the whole batch with the sampler's slot weights.

    Returns:
        The loss, detached (a 0-dim tensor on the model's device).
    """
    pick = sampler.draw()
    targets = sampler.targets[pick]
    logits = model.logits(*sampler.inputs(pick)).reshape(-1)
    if loss_fn is None:
        loss = pooled_bce(logits, targets, sampler.weights)
    else:
        loss, _ = loss_fn(sampler.by_pool(logits, targets))
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return loss.detach()


def evaluate(
    model: NetReward, cache: RowCache, validation: tuple[Tensor, Tensor] | None, *, step: int,
    loss: float,
) -> dict:  # fmt: skip
    """One history entry: ``step``, the last batch's ``loss`` and V's :mod:`srl.metrics` scores.

    Without ``validation`` the entry holds ``step`` and ``loss`` only.
    """
    entry = {"step": step, "loss": loss}
    if validation is not None:
        scores = score_rows(model, cache, validation[0])
        entry.update(dataclasses.asdict(reward_quality(scores, validation[1])))
    return entry


@dataclass
class _Progress:
    """Where training stands: the step, the best V score so far and the history."""

    best_state: dict
    step: int = 0
    best_value: float = -math.inf
    best_step: int = 0
    since_best: int = 0
    history: list[dict] = field(default_factory=list)

    def record(self, entry: dict, value: float, model: NetReward) -> None:
        """Appends ``entry``; keeps ``model``'s state when ``value`` beats the best."""
        self.history.append(entry)
        if value > self.best_value:
            self.best_value, self.best_step, self.since_best = value, self.step, 0
            self.best_state = copy.deepcopy(model.state_dict())
        else:
            self.since_best += 1


def _atomic_save(obj, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _save_checkpoint(path: Path, model, optimizer, sampler: PoolSampler, progress: _Progress):
    _atomic_save(
        {
            "model": model.state_dict(), "optimizer": optimizer.state_dict(),
            "generator": sampler.generator.get_state(), "best_state": progress.best_state,
            "history": progress.history, "step": progress.step,
            "best_value": progress.best_value, "best_step": progress.best_step,
            "since_best": progress.since_best, "rng": torch_rng_state(),
        },
        path,
    )  # fmt: skip


def _resume(path: Path, model, optimizer, sampler: PoolSampler) -> _Progress:
    saved = torch.load(path, map_location="cpu", weights_only=True)
    model.load_state_dict(saved["model"])
    optimizer.load_state_dict(saved["optimizer"])
    sampler.generator.set_state(saved["generator"])
    if "rng" in saved:  # checkpoints written before it resume with the seeded generators
        set_torch_rng_state(saved["rng"])
    return _Progress(
        best_state=saved["best_state"], step=saved["step"], best_value=saved["best_value"],
        best_step=saved["best_step"], since_best=saved["since_best"], history=saved["history"],
    )  # fmt: skip


def train_reward(
    model: NetReward,
    pools: list[Pool],
    *,
    cache: RowCache,
    settings: TrainSettings,
    loss_fn: LossFn | None = None,
    validation: tuple[Tensor, Tensor] | None = None,
) -> TrainResult:
    """Trains ``model`` on ``pools``; ends in the state that scored best on V.

    Departure from the paper: it selects the training step on V (the best checkpoint of
    ``settings.metric``, and early stopping after ``patience`` evaluations without
    improvement); the paper selects among hyper-parameters on V, not among steps.

    Args:
        model: the reward model (its head's normalisation already set).
        pools: the loss terms; each batch takes ``batch_size / len(pools)`` rows of each
            (:class:`~srl.rewards.pools.PoolSampler`).
        cache: the inputs of every pool row and of V.
        settings: steps, batch, optimiser, evaluation and checkpointing.
        loss_fn: maps the batch's per-pool logits and targets to the loss; the weighted
            sum of per-pool cross-entropies (:func:`~srl.rewards.losses.pooled_bce`) by
            default.
        validation: ``(rows, labels)`` of V; without it the last state is kept.

    Returns:
        A :class:`TrainResult`.
    """
    sampler = PoolSampler(pools, settings.batch_size, cache, settings.seed)
    optimizer = adam(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    progress = _Progress(best_state=copy.deepcopy(model.state_dict()))
    ckpt = Path(settings.checkpoint) if settings.checkpoint else None
    if ckpt is not None and settings.resume and ckpt.exists():
        progress = _resume(ckpt, model, optimizer, sampler)
        log.info("%s: resumed from %s at step %d", settings.desc, ckpt, progress.step)
    model.train()
    bar = tqdm(
        total=settings.steps, initial=progress.step, desc=settings.desc, unit="step",
        disable=not settings.progress, leave=False,
    )  # fmt: skip
    # A resumed run that had already stopped early stays stopped.
    stopped_early = bool(settings.patience and progress.since_best >= settings.patience)
    while not stopped_early and progress.step < settings.steps:
        loss = train_step(model, optimizer, sampler, loss_fn)
        progress.step += 1
        bar.update(1)
        if progress.step % settings.eval_every == 0 or progress.step == settings.steps:
            entry = evaluate(model, cache, validation, step=progress.step, loss=float(loss))
            value = entry[settings.metric] if validation is not None else float(progress.step)
            progress.record(entry, value, model)
            if ckpt is not None:
                _save_checkpoint(ckpt, model, optimizer, sampler, progress)
            bar.set_postfix(
                loss=f"{entry['loss']:.3f}",
                **{
                    settings.metric: f"{entry.get(settings.metric, math.nan):.3f}",
                    "best": f"{progress.best_value:.3f}",
                },
            )
            stopped_early = bool(settings.patience and progress.since_best >= settings.patience)
    bar.close()
    model.load_state_dict(progress.best_state)
    model.eval()
    result = TrainResult(
        progress.best_step, progress.best_value, settings.metric, progress.step, stopped_early,
        progress.history,
    )  # fmt: skip
    log.info(
        "%s: best %s %.4f at step %d of %d%s", settings.desc, settings.metric, result.best_value,
        result.best_step, result.steps_done, " (stopped early)" if stopped_early else "",
    )  # fmt: skip
    return result


@dataclass
class FitReport:
    """One trained head: its name, training rows, who made its labels, and V's scores."""

    name: str
    train_episodes: list[int]
    labeller: str
    result: TrainResult | None = None


class HeadTrainer:
    """Builds, trains and scores the reward heads of a method, as the ``reward`` config says.

    The training plumbing of :class:`~srl.rewards.methods.RewardMethod`: one per method,
    holding the inputs' :class:`~srl.rewards.pools.RowCache` and a :class:`FitReport` of
    every head it trained.

    Args:
        config: the ``reward`` options (the head's widths, Adam, evaluation on V).
        obs: ``"features"`` or ``"pixels"``: what a head reads.
        steps, batch_size: training size per head.
        seed: initialisation and batches; head ``index`` is seeded ``seed + 1000 * index``
            and its batches ``seed + index``.
        progress: show tqdm bars.
        out_dir: where checkpoints go (``<out_dir>/checkpoints/<tag>.pt``), if given.
        preload_bytes: :class:`~srl.rewards.pools.RowCache`'s RAM limit.
        device: where heads train; they come back there.

    Attributes:
        reports: one :class:`FitReport` per trained head, in training order.
    """

    def __init__(
        self,
        config: RewardConfig,
        *,
        obs: str = "features",
        steps: int = 2000,
        batch_size: int = 256,
        seed: int = 0,
        progress: bool = True,
        out_dir: str | Path | None = None,
        preload_bytes: int = 2 * 1024**3,
        device: str = "cpu",
    ) -> None:
        self.config, self.obs, self.seed, self.device = config, obs, seed, device
        self.steps, self.batch_size = steps, batch_size
        self.progress, self.preload_bytes = progress, preload_bytes
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.reports: list[FitReport] = []
        self._cache: RowCache | None = None

    def cache(self, annotations: Annotations) -> RowCache:
        """The inputs of every row of D (kept while the dataset stays the same)."""
        if self._cache is None or self._cache.dataset is not annotations.dataset:
            rows = annotations.rows(annotations.reward)
            self._cache = RowCache(
                annotations.dataset, rows, input_keys(self.obs), preload_bytes=self.preload_bytes,
                device=self.device,
            )  # fmt: skip
        return self._cache

    def score(self, model: NetReward, annotations: Annotations, rows: Tensor) -> Tensor:
        """R of ``rows``' next states, ``(n,)`` on the CPU (:func:`score_rows`)."""
        return score_rows(model, self.cache(annotations), rows)

    def new_model(self, annotations: Annotations, index: int = 0) -> NetReward:
        """A fresh head for the dataset's inputs, initialised from ``seed + 1000 * index``."""
        torch.manual_seed(self.seed + 1000 * index)
        specs = annotations.dataset.manifest.keys["steps"]
        features_dim = specs["features"].shape[0] if "features" in specs else None
        kwargs = {"hidden_dims": list(self.config.hidden_dims)}
        if self.obs == "pixels":
            kwargs["augment"] = self.config.augment
            kwargs["channels"] = self.config.pixel_channels
            kwargs["precision"] = resolve_precision(self.config.pixel_precision, self.device)
            image_size = specs["pixels_front"].shape[0] if "pixels_front" in specs else 64
        else:
            image_size = 64
        model = NetReward(self.obs, features_dim=features_dim, image_size=image_size, **kwargs)
        return model.to(self.device)

    def settings(self, tag: str, index: int = 0, checkpoint: str | None = None) -> TrainSettings:
        """Head ``tag``'s :class:`TrainSettings`: its checkpoint is
        ``out_dir/checkpoints/<checkpoint or tag>.pt``, a name that says which head it is
        among all those of the method's configuration."""
        cfg = self.config
        path = None
        if self.out_dir is not None:
            (self.out_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
            path = self.out_dir / "checkpoints" / f"{checkpoint or tag}.pt"
        return TrainSettings(
            steps=self.steps, batch_size=self.batch_size, lr=cfg.lr,
            weight_decay=cfg.weight_decay, eval_every=cfg.eval_every, patience=cfg.patience,
            metric=cfg.metric, seed=self.seed + index, progress=self.progress, desc=tag,
            checkpoint=path,
        )  # fmt: skip

    def train(
        self,
        annotations: Annotations,
        pools: list[Pool],
        loss: LossFn | None = None,
        *,
        tag: str,
        index: int = 0,
        labeller: str = "annotations",
        checkpoint: str | None = None,
    ) -> tuple[NetReward, TrainResult]:
        """Trains a fresh head on ``pools``, selected on V; records its :class:`FitReport`.

        Args:
            annotations: D, V and the sets.
            pools: the loss terms.
            loss: ``None``: the weighted sum of the pools' cross-entropies.
            tag: the head's name (its report, bar and, by default, checkpoint).
            index: which head of the method (its seeds).
            labeller: who made the pools' labels, for the report.
            checkpoint: the checkpoint's name where the tag does not say which head it
                is: one name, one training, whatever the method's other options (the
                pipeline shares finished heads between reward stages that differ only in
                ``iterations`` and ``combine``: :mod:`srl.pipeline.share`).

        Returns:
            The trained head (in eval mode, at its best state on V) and its result.
        """
        cache = self.cache(annotations)
        model = self.new_model(annotations, index)
        train_rows = torch.cat([p.rows for p in pools])
        model.head.set_normalization(cache.normalization(train_rows))
        validation = (annotations.rows(annotations.validation), annotations.validation_labels)
        result = train_reward(
            model, pools, cache=cache, settings=self.settings(tag, index, checkpoint), loss_fn=loss,
            validation=validation,
        )  # fmt: skip
        starts = annotations.dataset.episodes.get("start").reshape(-1)
        episodes = torch.unique(torch.searchsorted(starts, train_rows, right=True) - 1)
        self.reports.append(FitReport(tag, episodes.tolist(), labeller, result))
        return model, result
