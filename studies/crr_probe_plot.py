"""Plots evaluation curves (success rate vs updates) of srl-train run directories.

    python studies/crr_probe_plot.py --out docs/_static/training/lift_gt.png \
        runs/srl-train/lift-gt-crr_binary_hard-s0 runs/srl-train/lift-gt-bc_success-s0

Each run directory's ``eval.jsonl`` gives one line, labelled by the directory name.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("--out", required=True)
    p.add_argument("--title", default="lift, features, ground-truth reward (cpu dataset)")
    p.add_argument("--labels", nargs="+", help="one per run (default: the directory names)")
    p.add_argument("--episodes", type=int, default=20, help="episodes per evaluation (y label)")
    args = p.parse_args()
    many = len(args.runs) > 5  # then the legend goes beside the axes
    fig, ax = plt.subplots(figsize=(8.4 if many else 6, 3.6), dpi=120)
    labels = args.labels or [Path(run).name for run in args.runs]
    if len(labels) != len(args.runs):
        p.error(f"--labels needs one label per run ({len(args.runs)}), got {len(labels)}")
    for run, label in zip(args.runs, labels):
        path = Path(run) / "eval.jsonl"
        if not path.exists():
            continue
        rows = [json.loads(line) for line in path.read_text().splitlines() if line]
        ax.plot([r["step"] for r in rows], [r["success_rate"] for r in rows], "o-",
                label=label)  # fmt: skip
    ax.set_xlabel("gradient updates")
    ax.set_ylabel(f"success rate ({args.episodes} episodes, seed 1000)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(args.title, fontsize=9)
    ax.grid(alpha=0.3)
    if many:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    else:
        ax.legend(fontsize=7)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
