"""Where trained policies fail, per episode: the capacity study's question of why CRR-GT and
BC stop short of the scripted expert (issue 18).

    python studies/failure_modes.py runs/capacity/box/crr_gt-512x3-s0 [RUN_DIR ...]
    python studies/failure_modes.py runs/capacity --nets 512x3 --seeds 0   # every such run
    srl-report --capacity runs/capacity                                  # the table

Each run's final weights act on ``--episodes`` (20) episodes of the report env seed (1000:
the first episodes of the reported evaluation, so the outcomes are the same episodes'; this
chooses nothing), while the simulator is read after every step. Per episode:

- ``moved``: how far the task's first prop ever got from where it started (m);
- ``closest``: the smallest distance from that prop's root body to the task's first goal
  point (its first ``features`` target: the box's inside, the base brick's top, the disc,
  lift's height; stack_banana, whose features have none: the top of the banana's box) (m);
- ``touched``: whether the arm or hand ever touched the prop (the paper tasks);
- ``stud_to_hole``: insertion's smallest stud-to-hole distance (m; 1 mm clicks);
- ``stage``: ``solved``; else ``near`` (closest within ``NEAR`` = 3 cm); else ``moved``
  (more than 1 cm); else ``untouched``.

Written beside the run as ``failure_modes_<episodes>ep_seed<seed>.json``; a run that has
one for these settings is skipped. The script reads the env's simulator state only: what it
reports is what the policy did, not what the dataset holds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from srl.envs.tasks.base import body_frame
from srl.evaluation import evaluate
from srl.jobs.evaluate import load_agent
from srl.jobs.train import make_policy_env
from srl.report.capacity import (
    FAILURE_MODES,
    FAILURE_STAGES,
    collect_capacity_runs,
    failure_modes_name,
)
from srl.report.results import ResultError

NEAR = 0.03  # m: within this of the goal point, an unsolved episode was close
MOVED = 0.01  # m: a prop displaced less than this was never moved


def base_top(task, physics) -> np.ndarray:
    """stack_banana's goal point: the top centre of the box the banana must rest on (its
    ``features`` have no target point: the box is a prop)."""
    position, rotation = body_frame(physics, task.base)
    return position + rotation[:, 2] * task.BASE_HALF[2]


#: A task whose goal point is not its first ``features`` target.
GOALS = {"stack_banana": base_top}


class Probe:
    """Reads the prop, the goal and the contacts of a JacoEnv after every step."""

    def __init__(self, base_env) -> None:
        self.env = base_env
        self.episodes: list[dict] = []

    def __call__(self, episode: int, _env) -> None:
        physics, task, spec = self.env.physics, self.env.task, self.env.spec_
        prop = spec.props(task)[0]
        position = body_frame(physics, prop)[0]
        goal = (
            GOALS[spec.name](task, physics)
            if spec.name in GOALS
            else spec.targets(task, physics)[0]
        )
        if episode == len(self.episodes):  # the first step of a new episode
            self.episodes.append(
                {"start": position, "moved": 0.0, "closest": np.inf, "touched": False,
                 "stud_to_hole": None}
            )  # fmt: skip
        record = self.episodes[episode]
        record["moved"] = max(record["moved"], float(np.linalg.norm(position - record["start"])))
        record["closest"] = min(record["closest"], float(np.linalg.norm(position - goal)))
        if hasattr(task, "robot_touches"):
            record["touched"] |= bool(task.robot_touches(physics, prop))
        if hasattr(task, "stud_to_hole_distance"):
            distance = task.stud_to_hole_distance(physics)
            old = record["stud_to_hole"]
            record["stud_to_hole"] = distance if old is None else min(old, distance)


def stage(record: dict, solved: bool) -> str:
    if solved:
        return "solved"
    if record["closest"] <= NEAR:
        return "near"
    return "moved" if record["moved"] > MOVED else "untouched"


def diagnose(run_dir: Path, episodes: int, seed: int) -> dict:
    schemas, agent = load_agent(run_dir)
    env = make_policy_env(schemas["task"], schemas["obs"], schemas["agent"], seed=seed)
    probe = Probe(getattr(env, "base_env", env))
    try:
        result = evaluate(agent.policy, env, episodes, step_callback=probe)
    finally:
        env.close()
    rows = []
    for record, solved, length in zip(probe.episodes, result.successes, result.lengths):
        record.pop("start")
        rows.append({**record, "solved": solved, "length": length, "stage": stage(record, solved)})
    return {
        "run_dir": str(run_dir), "task": schemas["task"].name, "episodes": episodes,
        "seed": seed, "near_m": NEAR, "moved_m": MOVED,
        "stages": {name: sum(row["stage"] == name for row in rows) for name in FAILURE_STAGES},
        "touched": sum(row["touched"] for row in rows), "per_episode": rows,
    }  # fmt: skip


def runs_of(paths: list[Path], nets: list[str] | None, seeds: list[int] | None) -> list[Path]:
    """The run folders named, or under a study folder (:func:`collect_capacity_runs`) its
    trained runs of ``--nets`` and ``--seeds``."""
    runs = []
    for path in paths:
        if (path / "final.pt").is_file():
            runs.append(path)
            continue
        found, _ = collect_capacity_runs(path)
        runs += [
            Path(run.path) for run in found
            if (Path(run.path) / "final.pt").is_file()
            and (nets is None or run.net in nets) and (seeds is None or run.seed in seeds)
        ]  # fmt: skip
    return runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("paths", nargs="+", type=Path, help="run folders or a study folder")
    parser.add_argument("--nets", type=lambda s: s.split(","), default=None)
    parser.add_argument("--seeds", type=int, nargs="+", default=None)
    parser.add_argument("--episodes", type=int, default=FAILURE_MODES["episodes"])
    parser.add_argument("--seed", type=int, default=FAILURE_MODES["seed"])
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    torch.set_num_threads(1)
    try:
        runs = runs_of(args.paths, args.nets, args.seeds)
    except ResultError as error:
        parser.error(str(error))
    if not runs:
        parser.error(f"no finished run (final.pt) under {', '.join(map(str, args.paths))}")
    for run in runs:
        out = run / failure_modes_name(args.episodes, args.seed)
        if out.is_file():
            print(f"{run}: {out.name} exists, skipped")
            continue
        result = diagnose(run, args.episodes, args.seed)
        out.write_text(json.dumps(result, indent=1))
        print(f"{run}: {result['stages']}, touched {result['touched']}/{args.episodes}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
