"""``srl-dataset-info PATH``: a dataset's statistics, and a PNG montage of its episodes.

srl-dataset-info data/box-cpu              # prints stats, writes data/box-cpu/montage.png
srl-dataset-info data/box-cpu --out m.png --json stats.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from srl.data import DatasetError, TrajectoryDataset
from srl.data.info import montage, statistics


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="srl-dataset-info", description=__doc__.split("\n")[0])
    parser.add_argument("path", type=Path)
    parser.add_argument("--out", type=Path, help="montage PNG (default: PATH/montage.png)")
    parser.add_argument("--json", type=Path, help="also write the statistics here")
    parser.add_argument("--verify", action="store_true", help="recompute the content hash")
    args = parser.parse_args(argv)
    try:
        ds = TrajectoryDataset(args.path, with_ground_truth=True, verify_hash=args.verify)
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
    out = args.out or args.path / "montage.png"
    montage(ds, out)
    print(f"{'montage':>{width}}: {out}")
    if args.json:
        args.json.write_text(json.dumps(stats, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
