"""Experiment helper: a copy of a dataset with ``("next", "reward")`` = the hidden ``gt_success``.

It made the copies of the CRR-GT experiments in docs/training.md. ``srl-train reward=gt``
makes the same copy itself (``srl.rewards.relabel.ground_truth_relabelled``, which this
script now calls: the same content hash); this script stays for ``--solved-episodes`` (the
ids of the solved episodes, for BC on successes).

    python studies/relabel_gt.py data/lift-features-cpu-seed0 runs/relabelled/lift-features-cpu-seed0-gt
    python studies/relabel_gt.py data/exp/lift-features-cpu-seed0 runs/relabelled/exp-lift-gt \
        --solved-episodes runs/relabelled/exp-lift-solved.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from srl.data import TrajectoryDataset
from srl.rewards.relabel import ground_truth_relabelled


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("source")
    p.add_argument("dest")
    p.add_argument(
        "--solved-episodes",
        help="also write the ids of the gt_solved episodes "
        "(JSON), for BC on successes via srl-train train.episodes=...",
    )
    args = p.parse_args()
    # The source itself when its rewards already are the ground truth; else a copy at dest.
    relabelled = ground_truth_relabelled(
        TrajectoryDataset(args.source, check_values=False), args.dest
    )
    ds = TrajectoryDataset(relabelled.root, verify_hash=True, with_ground_truth=True)
    if args.solved_episodes:
        solved = ds.episodes.get("gt_solved").reshape(-1).nonzero().squeeze(-1).tolist()
        Path(args.solved_episodes).write_text(json.dumps(solved))
        print(f"{args.solved_episodes}: {len(solved)} solved episodes")
    # The column alone, from its memmap (docs/datasets.md's layout): no observation is read.
    reward = np.fromfile(ds.root / "steps" / "next" / "reward.memmap", dtype=np.float32)
    print(f"{ds.root}: reward mean {float(reward.mean()):.4f} over {len(ds)} steps")


if __name__ == "__main__":
    main()
