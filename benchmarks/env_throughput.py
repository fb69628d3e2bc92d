"""Env steps/s: ``make_env(task, obs="pixels")`` against a raw dm_control loop, and 2 workers.

For each task, in one run:

* **raw**: the very composer environment inside ``make_env`` (same model, same two 64x64
  cameras, same render settings), reset and stepped in a plain Python loop;
* **torchrl**: ``env.rollout`` of the ``JacoEnv`` itself (which resets first), replaying
  the same action sequence; the two alternate in blocks, ABBA, so load drifts cancel;
* **2 workers**: a ``MultiSyncCollector`` with two spawned worker processes, each one
  ``make_env`` with a single llvmpipe render thread.

Targets: torchrl/raw >= 0.9 (TorchRL's wrapping costs at most 10%) and
2 workers / torchrl >= 1.7. Writes ``benchmarks/results/env_throughput.json``.

    python benchmarks/env_throughput.py [--tasks box lift] [--steps 400]
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import time

import numpy as np
import torch
from common import write_result

from srl.envs import TASKS, make_env


def raw_seconds(env, actions: np.ndarray) -> float:
    """Seconds for a plain dm_control loop: reset, then step through ``actions``."""
    denv = env.composer_env
    start = time.perf_counter()
    denv.reset()
    for action in actions:
        denv.step(action)
    return time.perf_counter() - start


def torchrl_seconds(env, actions: np.ndarray) -> float:
    """Seconds for ``env.rollout`` (which resets first) replaying the same ``actions``."""
    sequence = iter(torch.as_tensor(actions, dtype=torch.float32))

    def replay(td):
        return td.set("action", next(sequence))

    start = time.perf_counter()
    td = env.rollout(len(actions), replay, break_when_any_done=False)
    elapsed = time.perf_counter() - start
    assert td.shape[0] == len(actions)
    return elapsed


def compare(env, actions: np.ndarray, rounds: int) -> tuple[float, float]:
    """Steps/s of both loops, timed in alternating blocks (ABBA) so load drifts cancel."""
    raw = wrapped = 0.0
    for r in range(rounds):
        if r % 2 == 0:
            raw += raw_seconds(env, actions)
            wrapped += torchrl_seconds(env, actions)
        else:
            wrapped += torchrl_seconds(env, actions)
            raw += raw_seconds(env, actions)
    steps = rounds * len(actions)
    return steps / raw, steps / wrapped


def collector_steps_per_second(
    task: str, steps_per_worker: int, workers: int = 2, *, warm_up: bool = True
) -> float:
    """Random-action steps/s of ``workers`` spawned collector workers.

    With ``warm_up``, worker start-up and the first batch are not timed; without it the
    clock runs from the collector's creation (to compare with a whole generation run).
    """
    from torchrl.collectors import MultiSyncCollector

    fns = [
        functools.partial(make_env, task, obs="pixels", seed=i, render_threads=1)
        for i in range(workers)
    ]
    batch = 100 * workers
    start = time.perf_counter()
    collector = MultiSyncCollector(
        fns, None, frames_per_batch=batch, total_frames=batch * warm_up + workers * steps_per_worker
    )
    iterator = iter(collector)
    if warm_up:
        next(iterator)
        start = time.perf_counter()
    frames = 0
    for data in iterator:
        frames += data.numel()
    elapsed = time.perf_counter() - start
    collector.shutdown()
    return frames / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--steps", type=int, default=100, help="steps per timed block")
    parser.add_argument("--rounds", type=int, default=8, help="alternating blocks per loop")
    parser.add_argument("--out", default="benchmarks/results/env_throughput.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    for task in args.tasks:
        env = make_env(task, obs="pixels", seed=0)
        spec = env.composer_env.action_spec()
        rng = np.random.default_rng(0)
        actions = rng.uniform(spec.minimum, spec.maximum, (args.steps, spec.shape[0]))
        compare(env, actions[:20], 2)  # warm-up
        raw, wrapped = compare(env, actions, args.rounds)
        env.close()
        parallel = collector_steps_per_second(task, args.rounds * len(actions) // 2)
        row = {
            "task": task,
            "raw_steps_per_s": raw,
            "torchrl_steps_per_s": wrapped,
            "two_workers_steps_per_s": parallel,
        }
        row["torchrl_over_raw"] = row["torchrl_steps_per_s"] / row["raw_steps_per_s"]
        row["two_workers_over_one"] = parallel / row["torchrl_steps_per_s"]
        rows.append(row)
        print(
            f"{task:>13}: raw {row['raw_steps_per_s']:6.1f} steps/s | torchrl "
            f"{row['torchrl_steps_per_s']:6.1f} ({row['torchrl_over_raw']:.2f}x raw, target >= 0.9)"
            f" | 2 workers {parallel:6.1f} ({row['two_workers_over_one']:.2f}x one, target >= 1.7)",
            flush=True,
        )
    result = {
        "benchmark": "env_throughput",
        "obs": "pixels (2 x 64x64 cameras + proprio)",
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, MUJOCO_GL={os.environ.get('MUJOCO_GL')}",
        "steps_per_block": args.steps,
        "rounds": args.rounds,
        "rows": rows,
        "min_torchrl_over_raw": min(r["torchrl_over_raw"] for r in rows),
        "min_two_workers_over_one": min(r["two_workers_over_one"] for r in rows),
    }
    write_result(result, args.out)


if __name__ == "__main__":
    main()
