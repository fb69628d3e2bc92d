"""The rows a reward head trains on, their inputs, and how batches are drawn from them.

A :class:`Pool` is one expectation of a paper loss (rows and their synthetic labels);
:class:`RowCache` holds the next-observation inputs of the rows; :class:`PoolSampler`
draws each batch equally from every pool.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from srl.data import TrajectoryDataset
from srl.rewards.losses import Batch, row_weights

__all__ = ["Pool", "PoolSampler", "RowCache", "split_by_label"]


@dataclass
class Pool:
    """Rows of the dataset with their synthetic labels: one expectation of a loss.

    Attributes:
        name: the term's name (the loss looks pools up by it).
        rows: ``(n,)`` int64 storage rows; the input is each row's next observation.
        targets: ``(n,)`` float labels in [0, 1] (soft for TGR-i's refinement).
        weight: the term's weight ``w_k`` in :func:`~srl.rewards.losses.pooled_bce`.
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

    Departure from the paper: the two halves are sampled as two expectations of equal
    weight, where the paper's term is one expectation over the set (``reward.balance``).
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
        # what the storage rebuilds under "next": the stored observations, or an
        # EmbeddedDataset's pixel_embedding, which its manifest does not list
        missing = [k for k in keys if k not in dataset.storage.obs_keys]
        if missing:
            raise ValueError(
                f"{dataset.root}: the reward net reads {list(keys)}, but the dataset has no "
                f"{missing} (it was generated with obs={dataset.manifest.obs}); set obs.reward "
                "to what the dataset holds."
            )
        first = dataset.storage.get(slice(0, 1))  # memmap views: no copy
        row_bytes = sum(math.prod(first.get(k).shape[1:]) * first.get(k).element_size()
                        for k in keys)  # fmt: skip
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


class PoolSampler:
    """Draws training batches: each holds ``batch_size / len(pools)`` rows of every pool.

    Rows are drawn uniformly with replacement within each pool, so a pool's part of the
    batch estimates its own expectation whatever its size. Each slot of a batch belongs to
    one pool (its pool's length, offset and loss weight), so one uniform draw per slot
    samples every pool at once.

    Args:
        pools: the loss terms, none empty.
        batch_size: rows per batch, at least one per pool (the first
            ``batch_size % len(pools)`` pools get one more).
        cache: holds the inputs of every pool row.
        seed: seeds :attr:`generator`, the batches' only randomness.

    Attributes:
        sizes: each pool's rows per batch.
        rows: ``(N,)`` the pools' rows, concatenated in order; :meth:`draw` indexes them.
        targets: ``(N,)`` their labels, on the cache's device.
        weights: ``(batch_size,)`` each slot's loss weight, ``w_k / sizes[k]``
            (:func:`~srl.rewards.losses.row_weights`).
        generator: the draws' CPU generator (checkpointed by the trainer).
    """

    def __init__(self, pools: list[Pool], batch_size: int, cache: RowCache, seed: int) -> None:
        empty = [p.name for p in pools if len(p.rows) == 0]
        if not pools or empty:
            raise ValueError(f"every pool needs rows; empty: {empty or 'no pools given'}.")
        k = len(pools)
        self.pools, self.cache = pools, cache
        self.sizes = [batch_size // k + (i < batch_size % k) for i in range(k)]
        if min(self.sizes) < 1:
            raise ValueError(f"batch_size={batch_size} is smaller than the {k} pools.")
        slot_pool = torch.repeat_interleave(torch.arange(k), torch.tensor(self.sizes))
        lengths = torch.tensor([len(p.rows) for p in pools])
        device = cache.device
        self.slot_len = lengths[slot_pool].to(device)
        self.slot_offset = (torch.cumsum(lengths, 0) - lengths)[slot_pool].to(device)
        self.weights = row_weights([p.weight for p in pools], self.sizes).to(device)
        self.rows = torch.cat([p.rows for p in pools])
        self.positions = cache.positions(self.rows.to(device))
        self.targets = torch.cat([p.targets for p in pools]).to(device)
        self.generator = torch.Generator().manual_seed(seed)

    @property
    def batch_size(self) -> int:
        return len(self.weights)

    def draw(self) -> Tensor:
        """``(batch_size,)`` indices into :attr:`rows`: slots ``sizes[0]`` of pool 0, then pool 1, ..."""
        draw = torch.rand(self.batch_size, generator=self.generator).to(self.cache.device)
        return self.slot_offset + torch.minimum((draw * self.slot_len).long(), self.slot_len - 1)

    def inputs(self, pick: Tensor) -> list[Tensor]:
        """The cached inputs of the rows ``pick`` indexes, one tensor per key."""
        return self.cache.take(self.positions[pick])

    def by_pool(self, logits: Tensor, targets: Tensor) -> Batch:
        """A batch's ``(B,)`` logits and targets split into ``{pool name: (logits, targets)}``."""
        return {
            p.name: (lg, tg)
            for p, lg, tg in zip(self.pools, logits.split(self.sizes), targets.split(self.sizes))
        }
