"""Synthetic ``result.json`` trees shaped like an srl-pipeline multirun, for tests and docs.

The numbers are made up (a per-method level plus seeded noise), not results.
Regenerate the docs' example figures with:

    python -m tests.report.synthetic /tmp/synthetic-multirun
    srl-report /tmp/synthetic-multirun --out /tmp/synthetic-report
"""

from __future__ import annotations

import json
import math
import random
import sys
from pathlib import Path

# Success levels loosely in the paper's order (Figs. 3-4), not measured.
LEVELS = {
    "gt": 0.85,
    "bc": 0.40,
    "sqil": 0.45,
    "oril": 0.60,
    "tgr": 0.65,
    "tgr_i": 0.78,
    "sup_demo": 0.50,
    "sup_and_flat": 0.80,
}
EPISODE_METHODS = ("gt", "bc", "sqil", "oril", "tgr", "tgr_i")
TIMESTEP_METHODS = ("gt", "bc", "sup_demo", "sup_and_flat")
MAX_RETURN = 20.0


def result(
    *,
    task: str = "box",
    method: str = "tgr_i",
    seed: int = 0,
    supervision: str = "episode",
    budget: int = 1,
    final_success: float | None = None,
    final_return: float | None = None,
    steps: tuple[int, ...] = (0, 5000, 10000, 15000, 20000),
    quality: dict | None = None,
    iterations: int = 3,
) -> dict:
    """One schema-1 result; ``final_*`` pin the final scores, else they follow LEVELS."""
    rng = random.Random(f"{task}-{method}-{seed}-{supervision}-{budget}")
    level = LEVELS[method] * (0.7 if task == "insertion" else 1.0)
    if method in ("sup_demo", "bc"):  # more annotation helps these most (supplementary study)
        level = min(0.95, level * (1.0 + 0.12 * math.log2(budget)))
    success = (
        final_success
        if final_success is not None
        else min(1.0, max(0.0, level + rng.gauss(0, 0.06)))
    )
    ret = final_return if final_return is not None else success * MAX_RETURN + rng.gauss(0, 0.8)
    evaluations = []
    for step in steps:
        frac = 1.0 - math.exp(-3.0 * step / max(steps[-1], 1))
        s = min(1.0, max(0.0, success * frac + rng.gauss(0, 0.03)))
        evaluations.append({"step": step, "success_rate": s, "return": s * MAX_RETURN})
    evaluations[-1] = {"step": steps[-1], "success_rate": success, "return": ret}
    learned = method not in ("gt", "bc")
    if quality is None and learned:
        auc = min(0.99, max(0.05, 0.25 + 0.8 * (level - 0.4) + rng.gauss(0, 0.05)))
        quality = {
            "auc_pr": auc,
            "precision": min(1.0, auc + 0.05),
            "recall": min(1.0, auc * 0.9),
            "f_score": auc * 0.92,
            "roc_auc": min(1.0, auc + 0.1),
        }
    reward_iterations = None
    if method == "tgr_i":
        base = quality["auc_pr"] if quality else 0.5
        reward_iterations = [
            {
                "iteration": i,
                "auc_pr": min(1.0, base - 0.08 * (iterations - 1 - i) + rng.gauss(0, 0.015)),
            }
            for i in range(iterations)
        ]
    job = f"{task}_{supervision}_b{budget}_s{seed}"
    return {
        "schema": 1,
        "task": task,
        "obs_reward": "pixels",
        "obs_policy": "pixels",
        "method": method,
        "agent": "bc" if method == "bc" else "crr",
        "supervision": supervision,
        "budget": budget,
        "seed": seed,
        "scale": "cpu",
        "reward_quality": quality if learned else None,
        "reward_iterations": reward_iterations,
        "evaluations": evaluations,
        "final": {"success_rate": success, "return": ret},
        "train_dir": f"/runs/{job}/{method}/train",
        "reward_dir": f"/runs/{job}/{method}/reward" if learned else None,
    }


def write(root: Path, job: str, data: dict) -> Path:
    """Writes ``data`` as ``root/job/<method>/result.json`` (the pipeline's layout)."""
    path = Path(root) / job / data["method"] / "result.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1))
    return path


def reward_metrics(
    *,
    task: str = "lift",
    obs: str = "pixels",
    method: str = "tgr",
    seed: int = 0,
    supervision: str = "episode",
    budget: int = 1,
    auc_pr: float = 0.5,
    config: dict | None = None,
    chosen_regularizer: str | None = None,
) -> dict:
    """The keys of an ``srl-reward`` ``metrics.json`` that the reward-quality table reads."""
    defaults = {
        "tgr": {"t0_mode": "step", "t0": 150},
        "tgr_i": {"t0_mode": "step", "t0": 150, "combine": "distill"},
        "oril": {"regularizer": "nnpu"},
    }
    quality = {m: auc_pr for m in ("precision", "recall", "f_score", "roc_auc")}
    return {
        "task": task,
        "dataset": f"data/{task}-{obs}",
        "method": method,
        "obs": obs,
        "supervision": supervision,
        "budget": budget,
        "seed": seed,
        "quality": {**quality, "auc_pr": auc_pr, "precision": auc_pr / 2},
        "chosen_regularizer": chosen_regularizer,
        "config": {"method": method, **defaults.get(method, {}), **(config or {})},
    }


def write_reward(root: Path, name: str, data: dict) -> Path:
    """Writes ``data`` as ``root/name/<srl-reward's run dir>/metrics.json``."""
    run = f"reward={data['method']},supervision={data['supervision']},budget={data['budget']}"
    path = Path(root) / name / run / "metrics.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1))
    return path


def write_multirun(
    root: Path,
    *,
    tasks: tuple[str, ...] = ("box", "insertion", "slide", "stack_banana"),
    seeds: tuple[int, ...] = (0, 1, 2),
    budgets: tuple[int, ...] = (1,),
) -> list[Path]:
    """A Fig. 3 + Fig. 4 shaped multirun: a job per task x supervision x budget x seed,
    each running every method of its supervision."""
    paths, job = [], 0
    for task in tasks:
        for supervision, methods in (("episode", EPISODE_METHODS), ("timestep", TIMESTEP_METHODS)):
            for budget in budgets:
                for seed in seeds:
                    for method in methods:
                        data = result(
                            task=task,
                            method=method,
                            seed=seed,
                            supervision=supervision,
                            budget=budget,
                        )
                        paths.append(write(root, str(job), data))
                    job += 1
    return paths


if __name__ == "__main__":
    print(len(write_multirun(Path(sys.argv[1]))), "synthetic result.json files under", sys.argv[1])
