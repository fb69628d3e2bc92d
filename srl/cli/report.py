"""``srl-report MULTIRUN_DIR``: aggregate pipeline runs into report.md, report.csv and figures.

srl-report multirun/2026-12-12/10-00-00            # writes report.md, report.csv, figures/ there
srl-report runs/pipeline/box --out reports/box --metric precision
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from srl.report import ResultError, build_report
from srl.report.results import QUALITY_METRICS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="srl-report", description=__doc__.split("\n")[0])
    parser.add_argument(
        "root",
        type=Path,
        metavar="MULTIRUN_DIR",
        help="directory searched recursively for result.json",
    )
    parser.add_argument("--out", type=Path, help="output directory (default: MULTIRUN_DIR)")
    parser.add_argument(
        "--metric",
        default="auc_pr",
        choices=QUALITY_METRICS,
        help="reward-model metric for the table and the scatter (default: auc_pr)",
    )
    parser.add_argument(
        "--skip-invalid",
        action="store_true",
        help="report the valid runs and list invalid result.json files as skipped",
    )
    parser.add_argument(
        "--note", help='a line put first in report.md and every figure title, e.g. "SYNTHETIC DATA"'
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="srl-report: %(levelname)s: %(message)s")
    try:
        report = build_report(
            args.root, args.out, metric=args.metric, skip_invalid=args.skip_invalid, note=args.note
        )
    except (ResultError, FileNotFoundError) as error:
        print(f"srl-report: {error}", file=sys.stderr)
        return 2
    print(f"{report['n_runs']} runs, {len(report['rows'])} rows")
    print(f"table:   {report['report_md']}")
    print(f"csv:     {report['report_csv']}")
    for path in report["figures"]:
        print(f"figure:  {path}")
    for note in report["notes"]:
        print(f"note:    {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
