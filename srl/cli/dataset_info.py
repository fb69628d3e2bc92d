"""``srl-dataset-info PATH``: a dataset's statistics, and a PNG montage of its episodes.

srl-dataset-info data/box-pixels-cpu-seed0   # prints stats, writes ./box-pixels-cpu-seed0-montage.png
srl-dataset-info data/box-pixels-cpu-seed0 --out m.png --json stats.json
srl-dataset-info data/lift-features-cpu-seed0   # stats only: a features dataset has no frames
srl-dataset-info --behaviour data/lift-features-cpu-seed0 data/box-features-cpu-seed0

Nothing is written into the dataset's folder (it may be shared or read-only).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from srl.data import DatasetError, TrajectoryDataset
from srl.data.info import behaviour_table, montage, statistics
from srl.envs import PIXEL_KEYS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="srl-dataset-info", description=__doc__.split("\n")[0])
    parser.add_argument("path", type=Path, nargs="?")
    parser.add_argument(
        "--behaviour",
        type=Path,
        nargs="+",
        metavar="PATH",
        help="instead: print a markdown table of each behaviour variant's solved/episodes "
        "in these datasets",
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="montage PNG (default: ./<dataset name>-montage.png; none for a dataset without "
        "camera frames)",
    )
    parser.add_argument("--json", type=Path, help="also write the statistics here")
    parser.add_argument("--verify", action="store_true", help="recompute the content hash")
    args = parser.parse_args(argv)
    if (args.path is None) == (args.behaviour is None):
        parser.error("give PATH or --behaviour PATH..., one of the two, not both")
    if args.behaviour and (args.out or args.json):
        parser.error("--out and --json go with PATH, not --behaviour")
    try:
        if args.behaviour:
            # The table reads no observation: skip the scan of (maybe gigabytes of) pixels.
            datasets = [_open(path, args.verify, check_values=False) for path in args.behaviour]
            print(behaviour_table(datasets), end="")
            return 0
        ds = _open(args.path, args.verify)
    except DatasetError as error:
        print(f"srl-dataset-info: {error}", file=sys.stderr)
        return 2
    stats = statistics(ds)
    width = max(len(k) for k in stats)
    for key, value in stats.items():
        shown = f"{value:.3f}" if isinstance(value, float) else value
        if key == "success_by_quarter":
            shown = ", ".join(f"{v:.2f}" for v in value)
        print(f"{key:>{width}}: {shown}")
    if all(key in ds.obs_keys for key in PIXEL_KEYS):
        out = args.out or Path.cwd() / f"{args.path.resolve().name}-montage.png"
        montage(ds, out)
        print(f"{'montage':>{width}}: {out}")
    else:
        print(f"{'montage':>{width}}: none (a {ds.manifest.obs} dataset has no camera frames)")
    if args.json:
        args.json.write_text(json.dumps(stats, indent=2))
    return 0


def _open(path: Path, verify: bool, *, check_values: bool = True) -> TrajectoryDataset:
    return TrajectoryDataset(
        path, with_ground_truth=True, verify_hash=verify, check_values=check_values
    )


if __name__ == "__main__":
    sys.exit(main())
