"""Which episodes to annotate (issue 20.5): TGR's AUC-PR on V after an annotator is shown a
budget of episodes chosen at random or by a reward ensemble's disagreement.

    OMP_NUM_THREADS=1 nice python studies/active.py                      # the table's run
    python studies/active.py --budgets 16 32 --seeds 0 --out runs/active-try
    python studies/active.py --table                                     # the table only

For each seed, budget (episodes shown) and chooser, :func:`srl.rewards.active.make_annotations`
with ``supervision=active`` as ``conf/supervision/active.yaml`` composes it at ``scale=cpu``
(V 10% of D, 4 rounds, an ensemble of 3 TGR models of 300 steps, t0 the task's), then a TGR
reward (``reward=tgr``, the task's t0, ``scale=cpu``'s 3000 steps at batch 256, selected on V
as srl-reward does) on the annotations, scored on V (:func:`srl.rewards.validation_quality`).
Reward models only: policy success needs the pipeline (``experiment=beyond_active``).

Each cell is one JSON file, ``<out>/<task>-s<seed>-e<episodes>-<chooser>.json`` (the V
scores, the D_E size, each round's choice and its seconds), written when it ends; a cell whose
file exists is skipped, so an interrupted run continues where it stopped. ``<out>/table.md``
is rewritten after every cell: per budget and chooser, the mean ± standard deviation over
seeds of AUC-PR and of the successes found.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import statistics
import time
from pathlib import Path

import torch

from srl.config import compose, validate
from srl.data import TrajectoryDataset
from srl.rewards import RewardRelabel, make_reward_method
from srl.rewards.active import make_annotations
from srl.rewards.methods import validation_quality

CHOOSERS = ("random", "disagreement")


def cell_path(out: Path, task: str, seed: int, episodes: int, chooser: str) -> Path:
    return out / f"{task}-s{seed}-e{episodes}-{chooser}.json"


def run_cell(dataset: TrajectoryDataset, task: str, seed: int, episodes: int, chooser: str) -> dict:
    cfg = compose(
        [f"task={task}", "obs=features", "scale=cpu", "supervision=active", "reward=tgr",
         f"supervision.episodes={episodes}", f"supervision.chooser={chooser}", f"seed={seed}"]
    )  # fmt: skip
    groups = validate(cfg)
    supervision, reward = groups["supervision"], groups["reward"]
    steps, batch = groups["scale"].reward_budget("features")
    start = time.time()
    result = make_annotations(dataset, supervision, seed=seed)
    chosen_s = time.time() - start
    method = make_reward_method(
        reward, obs="features", steps=steps, batch_size=batch, seed=seed, progress=False
    )
    quality = validation_quality(RewardRelabel(method.fit(result.annotations)), result.annotations)
    counts = result.annotations.counts
    return {
        "task": task, "seed": seed, "episodes": episodes, "chooser": chooser,
        "dataset": str(dataset.root), "content_hash": dataset.manifest.content_hash,
        "supervision": supervision.record(), "reward": {"method": "tgr", "t0": reward.t0,
                                                        "steps": steps, "batch": batch},
        "quality": dataclasses.asdict(quality), "demos": counts["demos"],
        "demos_expected": counts["demos_expected"], "validation": counts["validation"],
        "rounds": result.history, "choose_seconds": chosen_s,
        "seconds": time.time() - start,
    }  # fmt: skip


def _mean_sd(values: list[float], digits: int) -> str:
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.mean(values):.{digits}f} ± {sd:.{digits}f}"


def table(out: Path) -> str:
    cells = [json.loads(p.read_text()) for p in sorted(out.glob("*-s*-e*-*.json"))]
    groups: dict[tuple, list[dict]] = {}
    for c in cells:
        groups.setdefault((c["task"], c["episodes"], c["chooser"]), []).append(c)
    lines = [
        "| task | episodes shown | chooser | seeds | D_E (successes shown) | AUC-PR on V | "
        "F1 on V | minutes per cell |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (task, episodes, chooser), mine in sorted(
        groups.items(), key=lambda kv: (kv[0][0], kv[0][1], CHOOSERS.index(kv[0][2]))
    ):
        lines.append(
            f"| {task} | {episodes} | {chooser} | {len(mine)} | "
            f"{_mean_sd([c['demos'] for c in mine], 1)} | "
            f"{_mean_sd([c['quality']['auc_pr'] for c in mine], 3)} | "
            f"{_mean_sd([c['quality']['f_score'] for c in mine], 3)} | "
            f"{statistics.mean(c['seconds'] for c in mine) / 60:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", type=Path, default=Path("data/box-features-cpu-seed0"))
    parser.add_argument("--budgets", type=int, nargs="+", default=[8, 16, 32])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--choosers", nargs="+", default=list(CHOOSERS), choices=CHOOSERS)
    parser.add_argument("--out", type=Path, default=Path("runs/active"))
    parser.add_argument("--table", action="store_true", help="only write the table")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", force=True)
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.table:
        dataset = TrajectoryDataset(args.dataset)
        task = dataset.manifest.task
        for seed in args.seeds:
            for episodes in args.budgets:
                for chooser in args.choosers:
                    path = cell_path(args.out, task, seed, episodes, chooser)
                    if path.exists():
                        continue
                    cell = run_cell(dataset, task, seed, episodes, chooser)
                    tmp = path.with_suffix(".tmp")
                    tmp.write_text(json.dumps(cell, indent=1))
                    tmp.replace(path)
                    logging.info(
                        "%s: AUC-PR %.3f, D_E %d, %.0f s", path.name,
                        cell["quality"]["auc_pr"], cell["demos"], cell["seconds"],
                    )  # fmt: skip
                    (args.out / "table.md").write_text(table(args.out))
    text = table(args.out)
    (args.out / "table.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
