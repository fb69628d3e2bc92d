"""Training a reward head on pools of labelled rows, selected and stopped early on V.

Each batch draws equally from every pool (a pool is one expectation of the paper's
loss); V is scored every ``eval_every`` steps and the best state is kept and checkpointed.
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
import torch.nn.functional as F
from torch import Tensor
from tqdm.auto import tqdm

from srl.data import TrajectoryDataset
from srl.metrics import reward_quality
from srl.optim import adam
from srl.rewards.losses import LossFn, weighted_bce
from srl.rewards.models import NetReward

log = logging.getLogger(__name__)

__all__ = ["Pool", "RowCache", "TrainResult", "TrainSettings", "split_by_label", "train_reward"]


@dataclass
class Pool:
    """Rows of the dataset with their synthetic labels: one expectation of a loss.

    Attributes:
        name: the term's name (the loss looks pools up by it).
        rows: ``(n,)`` int64 storage rows; the input is each row's next observation.
        targets: ``(n,)`` float labels in [0, 1] (soft for TGR-i's refinement).
        weight: the term's weight in :func:`~srl.rewards.losses.weighted_bce`.
    """

    name: str
    rows: Tensor
    targets: Tensor
    weight: float = 1.0

    def __post_init__(self) -> None:
        self.rows = torch.as_tensor(self.rows, dtype=torch.long).reshape(-1)
        self.targets = torch.as_tensor(self.targets, dtype=torch.float32).reshape(-1)
        if self.rows.shape != self.targets.shape:
            raise ValueError(
                f"pool {self.name!r}: {len(self.rows)} rows but {len(self.targets)} targets."
            )


def split_by_label(name: str, rows: Tensor, targets: Tensor, weight: float = 1.0) -> list[Pool]:
    """Splits one mixed term into ``<name>_pos`` (r̄ >= 0.5) and ``<name>_neg`` pools.

    Each keeps its own (possibly soft) targets and gets ``weight``, so positives and
    negatives weigh the same however rare one class is; an empty side is dropped.
    """
    positive = targets >= 0.5
    pools = []
    for suffix, mask in (("pos", positive), ("neg", ~positive)):
        if mask.any():
            pools.append(Pool(f"{name}_{suffix}", rows[mask], targets[mask], weight))
    return pools


class RowCache:
    """The next-observation inputs of a set of rows, for training and scoring.

    Preloaded into RAM (gathered in chunks through the dataset's storage) when their
    size is under ``preload_bytes``; otherwise each batch is gathered from the memmaps.

    Args:
        dataset: the dataset (without ground truth).
        rows: every row that will be asked for.
        keys: observation keys, read under ``"next"``.
        preload_bytes: the RAM limit for preloading (0: never).
        device: where the inputs are handed out (preloaded tensors live there).
    """

    def __init__(
        self,
        dataset: TrajectoryDataset,
        rows: Tensor,
        keys: tuple[str, ...],
        *,
        preload_bytes: int = 2 * 1024**3,
        chunk: int = 8192,
        device: str | torch.device = "cpu",
    ) -> None:
        self.dataset, self.keys, self.device = dataset, keys, torch.device(device)
        rows = torch.unique(torch.as_tensor(rows, dtype=torch.long))
        specs = dataset.manifest.keys["steps"]
        missing = [k for k in keys if k not in specs]
        if missing:
            raise ValueError(
                f"{dataset.root}: the reward net reads {list(keys)}, but the dataset has no "
                f"{missing} (it was generated with obs={dataset.manifest.obs}); set obs.reward "
                "to what the dataset holds."
            )
        row_bytes = sum(
            math.prod(specs[k].shape) * (1 if specs[k].dtype == "uint8" else 4) for k in keys
        )
        self.preloaded = len(rows) * row_bytes <= preload_bytes
        if self.preloaded:
            self.pos = torch.full((len(dataset),), -1, dtype=torch.long)
            self.pos[rows] = torch.arange(len(rows))
            parts = [self._gather(rows[i : i + chunk]) for i in range(0, len(rows), chunk)]
            self.tensors = [
                torch.cat([p[j] for p in parts]).to(self.device) for j in range(len(keys))
            ]
            self.pos = self.pos.to(self.device)

    def _gather(self, rows: Tensor) -> list[Tensor]:
        td = self.dataset.storage.get(rows.cpu())
        return [td.get(("next", k)).to(self.device, non_blocking=True) for k in self.keys]

    def get(self, rows: Tensor) -> list[Tensor]:
        """The inputs of ``rows``, one tensor per key, leading dim ``len(rows)``."""
        return self.take(self.positions(rows))

    def positions(self, rows: Tensor) -> Tensor:
        """Where ``rows`` are held: indices for :meth:`take` (the rows themselves if not preloaded)."""
        return self.pos[rows.to(self.device)] if self.preloaded else rows

    def take(self, positions: Tensor) -> list[Tensor]:
        """The inputs at ``positions`` (from :meth:`positions`)."""
        if not self.preloaded:
            return self._gather(positions)
        return [t.index_select(0, positions.to(self.device)) for t in self.tensors]

    def normalization(self, rows: Tensor, limit: int = 50000) -> dict:
        """Mean and std of the float inputs over (a sample of) ``rows``."""
        if len(rows) > limit:
            rows = rows[
                torch.randperm(len(rows), generator=torch.Generator().manual_seed(0))[:limit]
            ]
        stats = {}
        for key, value in zip(self.keys, self.get(rows)):
            if value.is_floating_point():
                stats[key] = (value.mean(0).cpu(), value.std(0).cpu())
        return stats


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
def score_rows(model: NetReward, cache: RowCache, rows: Tensor, chunk: int = 4096) -> Tensor:
    """R of ``rows``' next states, ``(n,)``, in eval mode and batched chunks."""
    was_training = model.training
    model.eval()
    out = [
        torch.sigmoid(model.logits(*cache.get(rows[i : i + chunk]))).reshape(-1).cpu()
        for i in range(0, len(rows), chunk)
    ]
    model.train(was_training)
    return torch.cat(out) if out else torch.zeros(0)


def _atomic_save(obj, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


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

    Args:
        model: the reward model (its head's normalisation already set).
        pools: the loss terms; each batch takes ``batch_size / len(pools)`` rows of each.
        cache: the inputs of every pool row and of V.
        settings: steps, batch, optimiser, evaluation and checkpointing.
        loss_fn: maps the batch's per-pool logits and targets to the loss; the weighted
            sum of per-pool cross-entropies (``weighted_bce``) by default.
        validation: ``(rows, labels)`` of V; without it the last state is kept.

    Returns:
        A :class:`TrainResult`.
    """
    empty = [p.name for p in pools if len(p.rows) == 0]
    if not pools or empty:
        raise ValueError(f"every pool needs rows; empty: {empty or 'no pools given'}.")
    fused = loss_fn is None
    loss_fn = loss_fn or weighted_bce({p.name: p.weight for p in pools})
    k = len(pools)
    sizes = [settings.batch_size // k + (i < settings.batch_size % k) for i in range(k)]
    if min(sizes) < 1:
        raise ValueError(f"batch_size={settings.batch_size} is smaller than the {k} pools.")
    # Each slot of a batch belongs to one pool: its pool's length, offset and loss weight,
    # so one uniform draw per slot samples every pool at once (B,).
    slot_pool = torch.repeat_interleave(torch.arange(k), torch.tensor(sizes))
    lengths = torch.tensor([len(p.rows) for p in pools])
    slot_len = lengths[slot_pool]
    slot_offset = (torch.cumsum(lengths, 0) - lengths)[slot_pool]
    slot_weight = torch.tensor([p.weight / n for p, n in zip(pools, sizes)])[slot_pool]
    device = cache.device
    slot_len, slot_offset = slot_len.to(device), slot_offset.to(device)
    slot_weight = slot_weight.to(device)
    all_positions = cache.positions(torch.cat([p.rows for p in pools]).to(device))
    all_targets = torch.cat([p.targets for p in pools]).to(device)
    optimizer = adam(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    generator = torch.Generator().manual_seed(settings.seed)
    step, best_value, best_step, history, since_best = 0, -math.inf, 0, [], 0
    best_state = copy.deepcopy(model.state_dict())
    ckpt = Path(settings.checkpoint) if settings.checkpoint else None
    if ckpt is not None and settings.resume and ckpt.exists():
        saved = torch.load(ckpt, map_location="cpu", weights_only=True)
        model.load_state_dict(saved["model"])
        optimizer.load_state_dict(saved["optimizer"])
        generator.set_state(saved["generator"])
        best_state, history = saved["best_state"], saved["history"]
        step, best_value, best_step = saved["step"], saved["best_value"], saved["best_step"]
        since_best = saved["since_best"]
        log.info("%s: resumed from %s at step %d", settings.desc, ckpt, step)

    def evaluate(loss_value: float) -> None:
        nonlocal best_value, best_step, since_best, best_state
        entry = {"step": step, "loss": loss_value}
        if validation is not None:
            scores = score_rows(model, cache, validation[0])
            entry.update(dataclasses.asdict(reward_quality(scores, validation[1])))
            value = entry[settings.metric]
        else:
            value = float(step)
        history.append(entry)
        if value > best_value:
            best_value, best_step, since_best = value, step, 0
            best_state = copy.deepcopy(model.state_dict())
        else:
            since_best += 1
        if ckpt is not None:
            _atomic_save(
                {
                    "model": model.state_dict(), "optimizer": optimizer.state_dict(),
                    "generator": generator.get_state(), "best_state": best_state,
                    "history": history, "step": step, "best_value": best_value,
                    "best_step": best_step, "since_best": since_best,
                },
                ckpt,
            )  # fmt: skip

    model.train()
    bar = tqdm(
        total=settings.steps, initial=step, desc=settings.desc, unit="step",
        disable=not settings.progress, leave=False,
    )  # fmt: skip
    # A resumed run that had already stopped early stays stopped.
    stopped_early = bool(settings.patience and since_best >= settings.patience)
    loss_value = math.nan
    while not stopped_early and step < settings.steps:
        draw = torch.rand(len(slot_pool), generator=generator).to(device) * slot_len
        pick = slot_offset + torch.minimum(draw.long(), slot_len - 1)  # (B,) into the pools
        targets = all_targets[pick]
        logits = model.logits(*cache.take(all_positions[pick])).reshape(-1)
        if fused:  # sum_k w_k mean_k(BCE) as one weighted sum over the batch
            bce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
            loss = (bce * slot_weight).sum()
        else:
            batch = {
                p.name: (lg, tg)
                for p, lg, tg in zip(pools, logits.split(sizes), targets.split(sizes))
            }
            loss, _ = loss_fn(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        step += 1
        bar.update(1)
        if step % settings.eval_every == 0 or step == settings.steps:
            loss_value = float(loss.detach())
            evaluate(loss_value)
            bar.set_postfix(
                loss=f"{loss_value:.3f}",
                **{
                    settings.metric: f"{history[-1].get(settings.metric, math.nan):.3f}",
                    "best": f"{best_value:.3f}",
                },
            )
            if settings.patience and since_best >= settings.patience:
                stopped_early = True
                break
    bar.close()
    model.load_state_dict(best_state)
    model.eval()
    result = TrainResult(best_step, best_value, settings.metric, step, stopped_early, history)
    log.info(
        "%s: best %s %.4f at step %d of %d%s", settings.desc, settings.metric, best_value,
        best_step, step, " (stopped early)" if stopped_early else "",
    )  # fmt: skip
    return result
