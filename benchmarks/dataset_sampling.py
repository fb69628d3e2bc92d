"""Pixel transition batches/s from a TrajectoryDataset against raw numpy-memmap indexing.

Builds a synthetic pixel dataset (random contents, the real schema and writer), then, in
one run, times ``TrajectoryDataset.sample()`` at batch 1024 (rows plus rebuilt next
observations) against plain ``numpy.memmap`` fancy indexing of the same files (the rows
and row + 1 for the observations). Also reports bytes on disk per step against the raw
size of one step's observations and action. Targets: ratio >= 0.8; bytes <= 1.1x.
Writes ``benchmarks/results/dataset_sampling.json``.

    python benchmarks/dataset_sampling.py [--episodes 60] [--batches 30]
    python benchmarks/dataset_sampling.py --dataset data/lift-both-cpu-seed0   # a real one
"""

from __future__ import annotations

import argparse
import math
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from common import write_result
from tensordict import TensorDict

from srl.data import Manifest, ShardWriter, TrajectoryDataset
from srl.data.schema import observation_keys

STEPS_PER_EPISODE = 400


def synthetic_episode(rng: torch.Generator, length: int) -> dict:
    pix = lambda n: torch.randint(0, 256, (n, 64, 64, 3), dtype=torch.uint8, generator=rng)
    rows = TensorDict(
        {
            "pixels_front": pix(length), "pixels_hand": pix(length),
            "proprio": torch.randn(length, 36, generator=rng),
            "action": torch.rand(length, 9, generator=rng), "expert_action": torch.rand(length, 9, generator=rng),
            "step_count": torch.arange(length), "gt_success": torch.zeros(length, 1, dtype=torch.bool),
            "next": {"reward": torch.zeros(length, 1), "done": torch.zeros(length, 1, dtype=torch.bool),
                     "terminated": torch.zeros(length, 1, dtype=torch.bool),
                     "truncated": torch.zeros(length, 1, dtype=torch.bool)},
        },
        batch_size=[length],
    )  # fmt: skip
    rows.get(("next", "done"))[-1] = True
    rows.get(("next", "truncated"))[-1] = True
    final = TensorDict(
        {"pixels_front": pix(1), "pixels_hand": pix(1), "proprio": torch.randn(1, 36)}, [1]
    )
    info = TensorDict(
        {"length": torch.tensor([length]), "gt_solved": torch.zeros(1, dtype=torch.bool)}, [1]
    )
    return {"steps": rows, "final": final, "episodes": info}


def raw_sampler(root: Path, n: int):
    def open_(name, shape, dtype):
        return np.memmap(root / "steps" / name, dtype=dtype, mode="r", shape=(n, *shape))

    arrays = {
        "pixels_front": open_("pixels_front.memmap", (64, 64, 3), np.uint8),
        "pixels_hand": open_("pixels_hand.memmap", (64, 64, 3), np.uint8),
        "proprio": open_("proprio.memmap", (36,), np.float32),
    }
    others = {
        "action": open_("action.memmap", (9,), np.float32),
        "reward": np.memmap(
            root / "steps/next/reward.memmap", dtype=np.float32, mode="r", shape=(n, 1)
        ),
        "done": np.memmap(root / "steps/next/done.memmap", dtype=np.bool_, mode="r", shape=(n, 1)),
    }

    def sample(idx: np.ndarray):
        nxt = np.minimum(idx + 1, n - 1)
        out = {k: torch.from_numpy(a[idx]) for k, a in {**arrays, **others}.items()}
        out.update({f"next_{k}": torch.from_numpy(a[nxt]) for k, a in arrays.items()})
        return out

    sample.arrays = [*arrays.values(), *others.values()]
    return sample


def prefault(td: TensorDict, arrays, chunk: int = 4096) -> None:
    """Reads every row of every memmap leaf of ``td`` and every numpy memmap in ``arrays``."""
    leaves = list(td.values(include_nested=True, leaves_only=True))
    for values in [*leaves, *(torch.from_numpy(np.asarray(a)) for a in arrays)]:
        for begin in range(0, values.shape[0], chunk):
            values[begin : begin + chunk].reshape(-1)[::1024].sum()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--batches", type=int, default=30)
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--dataset", default=None, help="a finished pixel dataset instead")
    parser.add_argument("--out", default="benchmarks/results/dataset_sampling.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    work = Path(tempfile.mkdtemp(prefix="srl-bench-"))
    try:
        if args.dataset:
            dest = Path(args.dataset)
            manifest = Manifest.read(dest)
        else:
            dest = work / "synthetic"
            writer = ShardWriter(dest, shard_steps=10 * STEPS_PER_EPISODE)
            rng = torch.Generator().manual_seed(0)
            for i in range(args.episodes):
                writer.add(i, synthetic_episode(rng, STEPS_PER_EPISODE))
            manifest = writer.finalise(
                task="synthetic", obs="pixels", generator={"synthetic": True}
            )
        ds = TrajectoryDataset(dest, batch_size=args.batch_size)
        raw = raw_sampler(dest, manifest.steps)
        gen = np.random.default_rng(0)
        indices = [
            gen.integers(0, manifest.steps, args.batch_size) for _ in range(2 * args.batches)
        ]
        if args.dataset:
            # A real dataset's pages may be cold, or cached from an earlier run for one side
            # only; touch every page through both mappings, the steady state of training.
            start = time.perf_counter()
            prefault(ds.storage._storage, raw.arrays)
            print(f"pre-faulted both mappings in {time.perf_counter() - start:.1f} s")
        for idx in indices[:3]:  # warm the page cache for both
            ds.sample()
            raw(idx)
        t_ds, t_raw = 0.0, 0.0
        for b in range(args.batches):  # interleaved, so load drifts hit both alike
            start = time.perf_counter()
            batch = ds.sample()
            t_ds += time.perf_counter() - start
            start = time.perf_counter()
            raw(indices[b])
            t_raw += time.perf_counter() - start
        assert batch.get(("next", "pixels_front")).shape == (args.batch_size, 64, 64, 3)
        ds_rate, raw_rate = args.batches / t_ds, args.batches / t_raw
        disk = sum(p.stat().st_size for p in (dest).rglob("*") if p.is_file())
        specs = manifest.keys["steps"]
        step_bytes = sum(  # one step's observations and action, as the manifest stores them
            math.prod(specs[k].shape) * np.dtype(specs[k].dtype).itemsize
            for k in (*observation_keys(manifest.obs), "action")
        )
        per_step = disk / manifest.steps
        result = {
            "benchmark": "dataset_sampling",
            "dataset": str(args.dataset) if args.dataset else "synthetic",
            "steps": manifest.steps,
            "batch_size": args.batch_size,
            "dataset_batches_per_s": ds_rate,
            "raw_memmap_batches_per_s": raw_rate,
            "ratio": ds_rate / raw_rate,
            "bytes_on_disk_per_step": per_step,
            "raw_bytes_per_step": step_bytes,
            "bytes_ratio": per_step / step_bytes,
            "keys": sorted(observation_keys(manifest.obs)),
        }
        print(
            f"pixel batches of {args.batch_size}: TrajectoryDataset {ds_rate:.1f}/s, raw numpy memmap "
            f"{raw_rate:.1f}/s, ratio {result['ratio']:.2f} (target >= 0.8)"
        )
        print(
            f"bytes on disk per step {per_step:,.0f} vs raw obs+action {step_bytes:,} "
            f"= {result['bytes_ratio']:.3f}x (target <= 1.1)"
        )
        write_result(result, args.out)
        assert math.isfinite(result["ratio"])
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
