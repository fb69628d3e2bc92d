"""Generation steps/s with 2 workers against the 2-worker env benchmark, in one run.

Both sides use the same task, pixels, 2 spawned ``MultiSyncCollector`` workers with one
llvmpipe thread each: the baseline collects random actions from plain ``make_env`` and
drops them; ``srl-generate``'s path runs the behaviour mix and writes the dataset
(episode reassembly, shards, finalisation with its content hash). Target: >= 0.85.
Writes ``benchmarks/results/generation_throughput.json``.

    python benchmarks/generation_throughput.py [--task lift] [--episodes 8]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import write_result  # noqa: E402
from env_throughput import collector_steps_per_second  # noqa: E402

from srl.data.generate import GenerateConfig, generate  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="lift")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--out", default="benchmarks/results/generation_throughput.json")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="srl-genbench-"))
    try:
        cfg = GenerateConfig(task=args.task, obs="pixels", episodes=args.episodes, workers=2)
        start = time.perf_counter()
        manifest = generate(cfg, work / "ds", progress=False)
        elapsed = time.perf_counter() - start  # includes worker start-up and finalising
        generation = manifest.steps / elapsed
        baseline = collector_steps_per_second(args.task, manifest.steps // 2, warm_up=False)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    result = {
        "benchmark": "generation_throughput",
        "task": args.task,
        "obs": "pixels",
        "episodes": args.episodes,
        "steps": manifest.steps,
        "generation_steps_per_s": generation,
        "env_two_workers_steps_per_s": baseline,
        "ratio": generation / baseline,
    }
    print(
        f"{args.task}, pixels, 2 workers, start-up included on both sides: generation "
        f"{generation:.1f} steps/s vs env collector {baseline:.1f} steps/s: ratio "
        f"{result['ratio']:.2f} (target >= 0.85)"
    )
    write_result(result, args.out)


if __name__ == "__main__":
    main()
