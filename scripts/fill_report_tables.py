"""Writes srl-report's capacity tables into docs/results/training.md between its markers.

    python scripts/fill_report_tables.py runs/capacity --precision runs/precision
    python scripts/fill_report_tables.py results/capacity --marker capacity-records-table

Runs ``srl-report --capacity`` on each root (into ``<root>/capacity.md``) and puts its
table, rule line and provenance into the page between ``<!-- MARKER -->`` and
``<!-- /MARKER -->`` (``--marker``, default ``capacity-table``; the precision study's into
``precision-tables``, when ``--precision`` is given), so the page holds what the report
wrote, not numbers typed by hand.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

PAGE = Path("docs/results/training.md")


def report_body(root: Path) -> str:
    command = [sys.executable, "-m", "srl.cli.report", "--capacity", str(root)]
    subprocess.run(command, check=True, capture_output=True)
    text = (root / "capacity.md").read_text()
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Width/depth rule"))
    # the report's sections sit under the page's own "## Capacity study": one level down
    body = ["#" + line if line.startswith("#") else line for line in lines[start:]]
    return "\n".join(body).strip()


def net_of(row: str) -> str:
    """A capacity table row's net size: ``| lift | **256x2** (chosen) | ...`` -> ``256x2``."""
    return row.split("|")[2].replace("*", "").split()[0]


def first_table(body: str) -> list[str]:
    """The rows of the first markdown table in ``body`` (header and rule included)."""
    rows = []
    for line in body.splitlines():
        if line.startswith("|"):
            rows.append(line)
        elif rows:
            break
    return rows


def fill(page: str, marker: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- {marker} -->\n).*?(<!-- /{marker} -->)", re.S)
    if not pattern.search(page):
        sys.exit(f"{PAGE}: no <!-- {marker} --> ... <!-- /{marker} --> block")
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), page)


def precision_tables(capacity: str, precision_root: Path) -> str:
    """The bf16 rows (the capacity study's lift runs at the precision study's net sizes)
    above the precision study's fp32 table."""
    precision = report_body(precision_root)
    table = first_table(capacity)
    nets = {net_of(line) for line in first_table(precision)[2:]}
    lift_bf16 = [line for line in table[2:] if line.startswith("| lift |") and net_of(line) in nets]
    table_head = table[:1]
    rule = "| --- " * (table_head[0].count("|") - 1) + "|" if table_head else ""
    return "\n".join(
        ["**bf16** (the capacity study's lift runs, `runs/capacity`):", "", *table_head, rule,
         *lift_bf16, "", "**fp32** (`runs/precision`, `--override train.precision=fp32`):",
         "", *first_table(precision), "",
         *[line for line in precision.splitlines() if line.startswith("Provenance")]]
    )  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("capacity", type=Path, help="a capacity study's runs or records")
    parser.add_argument("--precision", type=Path, help="the precision study's runs")
    parser.add_argument("--marker", default="capacity-table")
    args = parser.parse_args()
    page = PAGE.read_text()
    capacity = report_body(args.capacity)
    if args.precision is not None:
        page = fill(page, "precision-tables", precision_tables(capacity, args.precision))
    page = fill(page, args.marker, capacity)
    PAGE.write_text(page)
    print(f"wrote {PAGE}")


if __name__ == "__main__":
    main()
