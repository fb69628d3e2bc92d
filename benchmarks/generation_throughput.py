"""Generation steps/s with 2 workers against the 2-worker env benchmark, in one run.

Both sides use the same task, pixels, 2 spawned ``MultiSyncCollector`` workers with one
llvmpipe thread each: the baseline collects random actions from plain ``make_env`` and
drops them (``env_throughput.collector_steps_per_second``); ``srl-generate``'s path runs
the expert and the behaviour mix and writes the dataset (episode reassembly, shards).
Both are timed from their first batch on, so worker start-up is left out on both sides;
the whole generation call (start-up and finalising with its content hash included) is
reported beside it. Rounds alternate generation and baseline so that the load of a
shared machine falls on both; the medians are compared. Target: >= 0.85.
Writes ``benchmarks/results/generation_throughput.json``.

    python benchmarks/generation_throughput.py [--task lift] [--episodes 8] [--rounds 3]
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import write_result  # noqa: E402
from env_throughput import collector_steps_per_second  # noqa: E402

from srl.data.generate import GenerateConfig, generate  # noqa: E402


def generation_round(task: str, episodes: int, seed: int) -> dict:
    work = Path(tempfile.mkdtemp(prefix="srl-genbench-"))
    try:
        cfg = GenerateConfig(task=task, obs="pixels", episodes=episodes, workers=2, seed=seed)
        stats: dict = {}
        start = time.perf_counter()
        manifest = generate(cfg, work / "ds", progress=False, stats=stats)
        whole = time.perf_counter() - start
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return {
        "steps": manifest.steps,
        "steady_steps_per_s": stats["steps"] / stats["seconds"],
        "whole_call_steps_per_s": manifest.steps / whole,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="lift")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", default="benchmarks/results/generation_throughput.json")
    args = parser.parse_args()
    rounds = []
    for r in range(args.rounds):
        gen = generation_round(args.task, args.episodes, seed=r)
        base = collector_steps_per_second(args.task, gen["steps"] // 2)
        rounds.append({**gen, "env_two_workers_steps_per_s": base})
        print(
            f"round {r}: generation {gen['steady_steps_per_s']:.1f} steps/s "
            f"(whole call {gen['whole_call_steps_per_s']:.1f}), env collector {base:.1f}"
        )
    generation = statistics.median(x["steady_steps_per_s"] for x in rounds)
    baseline = statistics.median(x["env_two_workers_steps_per_s"] for x in rounds)
    result = {
        "benchmark": "generation_throughput",
        "task": args.task,
        "obs": "pixels",
        "episodes": args.episodes,
        "rounds": rounds,
        "generation_steps_per_s": generation,
        "env_two_workers_steps_per_s": baseline,
        "ratio": generation / baseline,
    }
    print(
        f"{args.task}, pixels, 2 workers, median of {args.rounds} alternating rounds, start-up "
        f"excluded on both sides: generation {generation:.1f} steps/s vs env collector "
        f"{baseline:.1f} steps/s: ratio {result['ratio']:.2f} (target >= 0.85)"
    )
    write_result(result, args.out)


if __name__ == "__main__":
    main()
