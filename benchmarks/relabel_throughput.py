"""Relabelling frames/s of a whole pixel dataset against the reward net's raw forward pass.

Builds a synthetic pixel dataset (the real schema and writer), then, in one run and in
alternating repetitions, times ``RewardRelabel(model).relabel(dataset)`` (memmap reads,
next-observation rebuild, no grad, batched) against the same ``NetReward`` head's forward
pass over the same next observations preloaded as tensors, in the same chunks.
Target: ratio >= 0.8. It also times ``relabel`` at its default chunk (the model's
``chunk_rows()``: 128 rows for a pixel head on a CPU) against 4096-row chunks (the default
before), in the same alternation. Writes ``benchmarks/results/relabel_throughput.json``.

    python benchmarks/relabel_throughput.py [--episodes 12] [--repeats 2] [--batch-size 1024]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import torch
from common import write_result
from reward_training import LENGTH, synthetic_episode

from srl.data import ShardWriter, TrajectoryDataset
from srl.rewards import NetReward, RewardRelabel, RowCache


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--out", default="benchmarks/results/relabel_throughput.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    work = Path(tempfile.mkdtemp(prefix="srl-bench-"))
    try:
        writer = ShardWriter(work / "ds", shard_steps=10 * LENGTH)
        g = torch.Generator().manual_seed(0)
        for i in range(args.episodes):
            writer.add(i, synthetic_episode(g, "pixels"))
        writer.finalise(task="synthetic", obs="both", generator={})
        ds = TrajectoryDataset(work / "ds")
        n = len(ds)
        model = NetReward("pixels").eval()
        transform = RewardRelabel(model)
        cache = RowCache(ds, torch.arange(n), ("pixels_front", "pixels_hand", "proprio"))
        inputs = cache.tensors  # every row's next observation, in RAM

        @torch.no_grad()
        def raw() -> torch.Tensor:
            return torch.cat([
                torch.sigmoid(model.head(*(t[i : i + args.batch_size] for t in inputs)))
                for i in range(0, n, args.batch_size)
            ])  # fmt: skip

        check = transform.relabel(ds, batch_size=args.batch_size)
        assert torch.allclose(check, raw(), atol=1e-6)
        chunks = {"default": None, "4096": 4096}  # relabel's default chunk, and the old one
        t_relabel = t_raw = 0.0
        t_chunks = dict.fromkeys(chunks, 0.0)
        for _ in range(args.repeats):
            start = time.perf_counter()
            transform.relabel(ds, batch_size=args.batch_size)
            t_relabel += time.perf_counter() - start
            start = time.perf_counter()
            raw()
            t_raw += time.perf_counter() - start
            for name, size in chunks.items():
                start = time.perf_counter()
                transform.relabel(ds, batch_size=size)
                t_chunks[name] += time.perf_counter() - start
        frames = args.repeats * n
        relabel_rate, raw_rate = frames / t_relabel, frames / t_raw
        chunk_rates = {name: frames / t for name, t in t_chunks.items()}
        result = {
            "benchmark": "relabel_throughput", "frames": n, "batch_size": args.batch_size,
            "repeats": args.repeats, "relabel_frames_per_s": relabel_rate,
            "raw_forward_frames_per_s": raw_rate, "ratio": relabel_rate / raw_rate,
            "target": 0.8, "threads": 1, "net": "NetReward(pixels), default PixelEncoder",
            "default_chunk_rows": model.chunk_rows(),
            "default_chunk_frames_per_s": chunk_rates["default"],
            "chunk_4096_frames_per_s": chunk_rates["4096"],
            "default_chunk_speedup": chunk_rates["default"] / chunk_rates["4096"],
        }  # fmt: skip
        print(
            f"relabelling a {n}-frame pixel dataset (batch {args.batch_size}): RewardRelabel."
            f"relabel {relabel_rate:,.0f} frames/s, raw forward on preloaded tensors "
            f"{raw_rate:,.0f} frames/s, ratio {result['ratio']:.3f} (target >= 0.8); "
            f"relabel's default chunk ({model.chunk_rows()} rows) {chunk_rates['default']:,.0f} "
            f"frames/s against {chunk_rates['4096']:,.0f} in 4096-row chunks: "
            f"{result['default_chunk_speedup']:.2f}x"
        )
        write_result(result, args.out)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
