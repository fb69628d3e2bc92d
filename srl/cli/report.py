"""``srl-report MULTIRUN_DIR``: aggregate pipeline runs into report.md, report.csv and figures.

srl-report multirun/2026-12-12/10-00-00            # writes report.md, report.csv, figures/ there
srl-report runs/pipeline/box --out reports/box --metric precision
srl-report --rewards runs/quality/pixels runs/quality/features   # srl-reward runs: V table
srl-report --capacity runs/capacity   # studies/capacity.py's runs: capacity.md, .csv, .json
srl-report --annotations data/box-features-cpu-seed0 --scale cpu --seeds 0 1 2   # D_E, D_0, V
srl-report --claims results/study/fig3 results/study/fig4 --out docs/results/study/claims.md
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from srl.jobs.annotations import annotation_counts, annotation_table
from srl.report import (
    ResultError,
    build_report,
    claims_page,
    reward_table,
    write_capacity_report,
)
from srl.report.build import may_write_over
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
        "--claims",
        type=Path,
        nargs="+",
        metavar="ROOT",
        help="instead: the paper's five claims per task from the runs under these record "
        "folders together (e.g. the study's fig3 and fig4), as markdown",
    )
    parser.add_argument(
        "--annotations",
        type=Path,
        nargs="+",
        metavar="DATASET",
        help="instead: a markdown table of what the simulated annotators draw on these "
        "datasets (D, D_E, D_0, V, D_U) with --scale's supervision settings, per --seeds, "
        "beside the paper's counts",
    )
    parser.add_argument(
        "--scale", default="cpu", help="with --annotations: the scale whose settings (default: cpu)"
    )
    parser.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=[0, 1, 2],
        help="with --annotations (default: 0 1 2)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="output directory (default: MULTIRUN_DIR or STUDY_DIR); with --rewards, "
        "--claims and --annotations, a markdown file (default: print it)",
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
    modes = (args.root, args.rewards, args.capacity, args.claims, args.annotations)
    if sum(x is not None for x in modes) != 1:
        parser.error(
            "give one of MULTIRUN_DIR, --rewards ROOT..., --capacity STUDY_DIR, --claims "
            "ROOT... and --annotations DATASET..., not two"
        )
    if (args.rewards or args.capacity or args.annotations) and args.skip_invalid:
        parser.error("--skip-invalid reads result.json files, not the other modes'")
    if args.claims and args.skip_invalid:
        parser.error("--claims always skips invalid result.json files and names them")
    logging.basicConfig(level=logging.WARNING, format="srl-report: %(levelname)s: %(message)s")
    if args.rewards:
        return _rewards(args)
    if args.capacity:
        return _capacity(args)
    if args.annotations:
        return _annotations(args)
    if args.claims:
        return _claims(args)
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


#: The first line of every markdown file srl-report writes with ``--out`` (``--rewards``,
#: ``--claims``, ``--annotations``): a file that has it is one srl-report wrote, and only
#: such a file is written over.
WRITTEN_BY = "<!-- written by srl-report: it writes this file again; edits here are lost -->"


def _markdown(make, args: argparse.Namespace, errors=(ResultError,), note: bool = True) -> int:
    """The ``--out FILE`` modes: the markdown ``make()`` returns (``--note`` first, unless
    ``make`` places it), written or printed; a refused input exits 2 with its message."""
    try:
        text = make()
    except errors as error:
        print(f"srl-report: {error}", file=sys.stderr)
        return 2
    if note and args.note:
        text = f"**{args.note}**\n\n{text}"
    return _write_or_print(text, args.out)


def _rewards(args: argparse.Namespace) -> int:
    return _markdown(lambda: reward_table(args.rewards, metric=args.metric), args)


def _claims(args: argparse.Namespace) -> int:  # the page puts the note under its title
    return _markdown(lambda: claims_page(args.claims, note=args.note), args, note=False)


def _annotations(args: argparse.Namespace) -> int:
    def make() -> str:
        rows = annotation_counts(args.annotations, scale=args.scale, seeds=tuple(args.seeds))
        return annotation_table(rows, scale=args.scale)

    return _markdown(make, args, errors=(ValueError,))  # DatasetError is one


def _write_or_print(table: str, out: Path | None) -> int:
    """Writes ``table`` to ``out`` (0), refusing (2) an existing file srl-report did not
    write (no :data:`WRITTEN_BY` line first), or prints it."""
    if not out:
        print(table, end="")
        return 0
    if not may_write_over(out, WRITTEN_BY):
        print(f"srl-report: refusing to write over {out}: srl-report did not write it "
              f"(its first line is not {WRITTEN_BY!r}); choose another --out or move "
              "that file away", file=sys.stderr)  # fmt: skip
        return 2
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"{WRITTEN_BY}\n\n{table}")
    print(f"table:   {out}")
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
