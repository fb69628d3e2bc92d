"""Experiment helper: a copy of a dataset with ``("next", "reward")`` = the hidden ``gt_success``.

It made the copies of the CRR-GT experiments in docs/training.md. ``srl-train reward=gt``
now makes the same copy itself (``srl.rewards.relabel.ground_truth_relabelled``, the same
content hash); this script stays for ``--solved-episodes`` (the ids of the solved episodes,
for BC on successes).

    python scripts/relabel_gt.py data/lift-features-cpu-seed0 runs/relabelled/lift-features-cpu-seed0-gt
    python scripts/relabel_gt.py data/exp/lift-features-cpu-seed0 runs/relabelled/exp-lift-gt \
        --solved-episodes runs/relabelled/exp-lift-solved.json
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np

from srl.data import TrajectoryDataset
from srl.data.schema import Manifest
from srl.data.storage import content_hash, load_part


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
    src, dest = Path(args.source), Path(args.dest)
    TrajectoryDataset(src, check_values=False)  # validates the source first
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(src, dest)
    manifest = Manifest.read(dest)
    n = manifest.steps
    success = np.memmap(
        dest / "steps" / "gt_success.memmap", dtype=np.bool_, mode="r", shape=(n, 1)
    )
    reward = np.memmap(
        dest / "steps" / "next" / "reward.memmap", dtype=np.float32, mode="r+", shape=(n, 1)
    )
    reward[:] = success.astype(np.float32)
    reward.flush()
    keys = manifest.keys
    parts = [
        (
            part,
            load_part(
                dest, part, keys[part], manifest.steps if part == "steps" else manifest.episodes
            ),
        )
        for part in ("steps", "final", "episodes")
    ]
    manifest.content_hash = content_hash(parts)
    manifest.generator = {**manifest.generator, "relabelled": "gt (next-state gt_success)"}
    manifest.write(dest)
    ds = TrajectoryDataset(dest, verify_hash=True, with_ground_truth=True)
    if args.solved_episodes:
        solved = ds.episodes.get("gt_solved").reshape(-1).nonzero().squeeze(-1).tolist()
        Path(args.solved_episodes).write_text(json.dumps(solved))
        print(f"{args.solved_episodes}: {len(solved)} solved episodes")
    print(f"{dest}: reward mean {float(reward.mean()):.4f} over {len(ds)} steps")


if __name__ == "__main__":
    main()
