"""``srl-report MULTIRUN_DIR``: aggregate pipeline runs into report.md, report.csv and figures.

srl-report multirun/2026-12-12/10-00-00            # writes report.md, report.csv, figures/ there
srl-report runs/pipeline/box --out reports/box --metric precision
srl-report --rewards runs/quality/pixels runs/quality/features   # srl-reward runs: V table
srl-report --capacity runs/capacity   # studies/capacity.py's runs: capacity.md, .csv, .json
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from srl.report import ResultError, build_report, reward_table, write_capacity_report
from srl.report.results import QUALITY_METRICS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="srl-report", description=__doc__.split("\n")[0])
    parser.add_argument(
        "root",
        type=Path,
        nargs="?",
        metavar="MULTIRUN_DIR",
        help="directory searched recursively for result.json",
    )
    parser.add_argument(
        "--rewards",
        type=Path,
        nargs="+",
        metavar="ROOT",
        help="instead: print a markdown table of reward quality on V from the srl-reward "
        "runs (metrics.json) under these directories",
    )
    parser.add_argument(
        "--capacity",
        type=Path,
        metavar="STUDY_DIR",
        help="instead: the capacity study's table (capacity.md, .csv, .json) from the run "
        "folders of studies/capacity.py under this directory",
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="output directory (default: MULTIRUN_DIR or STUDY_DIR); with --rewards, a "
        "markdown file (default: print the table)",
    )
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
    if sum(x is not None for x in (args.root, args.rewards, args.capacity)) != 1:
        parser.error(
            "give one of MULTIRUN_DIR, --rewards ROOT... and --capacity STUDY_DIR, not two"
        )
    if (args.rewards or args.capacity) and args.skip_invalid:
        parser.error("--skip-invalid reads result.json files, not --rewards' or --capacity's")
    logging.basicConfig(level=logging.WARNING, format="srl-report: %(levelname)s: %(message)s")
    if args.rewards:
        return _rewards(args)
    if args.capacity:
        return _capacity(args)
    try:
        report = build_report(
            args.root, args.out, metric=args.metric, skip_invalid=args.skip_invalid, note=args.note
        )
    except (ResultError, FileNotFoundError) as error:
        print(f"srl-report: {error}", file=sys.stderr)
        return 2
    incomplete = report["incomplete"]
    failed = sum(item.status == "failed" for item in incomplete)
    print(
        f"{report['n_runs']} runs, {len(report['rows'])} rows"
        + (f"; {failed} failed, {len(incomplete) - failed} missing" if incomplete else "")
    )
    for item in incomplete:
        print(f"{item.status + ':':<8} {item.path}: {item.reason}")
    print(f"table:   {report['report_md']}")
    print(f"csv:     {report['report_csv']}")
    for path in report["figures"]:
        print(f"figure:  {path}")
    for note in report["notes"]:
        print(f"note:    {note}")
    return 0


def _rewards(args: argparse.Namespace) -> int:
    try:
        table = reward_table(args.rewards, metric=args.metric)
    except ResultError as error:
        print(f"srl-report: {error}", file=sys.stderr)
        return 2
    if args.note:
        table = f"**{args.note}**\n\n{table}"
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(table)
        print(f"table:   {args.out}")
    else:
        print(table, end="")
    return 0


def _capacity(args: argparse.Namespace) -> int:
    try:
        report = write_capacity_report(args.capacity, args.out, note=args.note)
    except ResultError as error:
        print(f"srl-report: {error}", file=sys.stderr)
        return 2
    table = report["table"]
    failed = sum(run.status == "failed" for run in table.runs)
    done = sum(run.status == "done" for run in table.runs)
    print(f"{len(table.runs)} runs, {done} done, {failed} failed; chosen net: {table.chosen}")
    for key in ("capacity_md", "capacity_csv", "capacity_json"):
        print(f"{key.split('_')[1] + ':':<8} {report[key]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
