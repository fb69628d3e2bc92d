"""Regenerates the docs' task frames and the experts' success table.

    python scripts/make_env_docs.py [--episodes 50] [--seed 0]

Writes ``docs/_static/tasks/<task>.png`` (start and solved frames, front | in-hand) and
``docs/_static/expert_table.json``, and prints the markdown table for ``docs/envs.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from srl.envs import PIXEL_KEYS, TASKS, ExpertPolicy, make_env
from srl.envs.expert_eval import evaluate_expert

STATIC = Path("docs/_static")


def task_frames(task: str, seed: int, zoom: int = 3) -> np.ndarray:
    """First and last frame of a solved expert episode: front | hand, start | end."""
    env = make_env(task, obs="pixels", seed=seed, expert=True)
    policy = ExpertPolicy(env.action_spec)
    with torch.no_grad():
        for _ in range(5):
            td = env.rollout(400, policy)
            if env.tracker.solved:
                break
    env.close()
    first = [td[key][0].numpy() for key in PIXEL_KEYS]
    last = [td["next", key][-1].numpy() for key in PIXEL_KEYS]
    row = np.concatenate(first + last, axis=1)
    return row.repeat(zoom, axis=0).repeat(zoom, axis=1)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    args = parser.parse_args()
    (STATIC / "tasks").mkdir(parents=True, exist_ok=True)
    rows = []
    for task in args.tasks:
        Image.fromarray(task_frames(task, args.seed)).save(STATIC / "tasks" / f"{task}.png")
        result = evaluate_expert(task, episodes=args.episodes, seed=args.seed)
        rows.append(result.as_dict())
        print(
            f"| `{task}` | {TASKS[task].description} | {result.solved}/{result.episodes} "
            f"({result.success_rate:.0%}) | {result.mean_solve_step:.0f} | "
            f"{result.steps_per_second:.0f} |",
            flush=True,
        )
    table = STATIC / "expert_table.json"
    previous = json.loads(table.read_text()) if table.exists() else {}
    previous.update({row["task"]: row for row in rows})
    table.write_text(json.dumps(previous, indent=2))


if __name__ == "__main__":
    main()
