"""Same state, opposite labels: what the box data does with the open hand over the brick.

    python studies/box_label_conflict.py data/box-features-cpu-seed0

Takes the steps of the ``gt_solved`` episodes where the brick rests on the table, the
fingers are open (mean joint position < 0.9), the grip point is within 1 cm of the brick
horizontally and the pinch site is 3-12 cm above the brick, and bins them by that height.
For each bin it counts what the executed step did to the pinch site's height: rose
(> 2 mm), sank (< -2 mm) or held. A memoryless policy sees these states as one; if the
data both rises and sinks there, it must average (hover) or pick one at random.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from srl.data import TrajectoryDataset

# proprio: finger joint positions, pinch-site position; features: brick minus grip point.
_FINGERS, _TCP, _BRICK_MINUS_GRIP, _BRICK_POS = slice(18, 21), slice(24, 27), slice(13, 16), 2
_BINS = (0.03, 0.05, 0.07, 0.09, 0.12)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataset")
    args = p.parse_args()
    ds = TrajectoryDataset(args.dataset, with_ground_truth=True)
    solved = ds.episodes["gt_solved"].reshape(-1).bool()
    data = ds.storage.get(ds.episode_rows(torch.arange(ds.num_episodes)[solved]))
    proprio, features = data["proprio"].numpy(), data["features"].numpy()
    rel = features[:, _BRICK_MINUS_GRIP]
    height = -rel[:, 2]
    dz = data["next", "proprio"].numpy()[:, _TCP][:, 2] - proprio[:, _TCP][:, 2]
    near = (
        (features[:, _BRICK_POS] < 0.02)
        & (proprio[:, _FINGERS].mean(1) < 0.9)
        & (np.linalg.norm(rel[:, :2], axis=1) < 0.01)
        & ~data["next", "done"].numpy().reshape(-1)
    )
    print(f"{args.dataset}: {near.sum()} steps open-handed within 1 cm of the brick")
    print("height (cm) | steps | rose | held | sank")
    for lo, hi in zip(_BINS[:-1], _BINS[1:]):
        m = near & (height >= lo) & (height < hi)
        n = int(m.sum())
        if n == 0:
            continue
        up, down = int((dz[m] > 0.002).sum()), int((dz[m] < -0.002).sum())
        print(
            f"{100 * lo:.0f}-{100 * hi:.0f} | {n} | {up / n:.0%} | {(n - up - down) / n:.0%} | {down / n:.0%}"
        )


if __name__ == "__main__":
    main()
