"""Writes srl-report's capacity tables into docs/results/training.md between its markers.

    python scripts/fill_report_tables.py runs/capacity runs/precision

Runs ``srl-report --capacity`` on each root (into ``<root>/capacity.md``) and puts its
table, rule line and provenance into the page, so the page holds what the report wrote,
not numbers typed by hand.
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
    return "\n".join(lines[start:]).strip()


def fill(page: str, marker: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- {marker} -->\n).*?(<!-- /{marker} -->)", re.S)
    if not pattern.search(page):
        sys.exit(f"{PAGE}: no <!-- {marker} --> ... <!-- /{marker} --> block")
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), page)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("capacity", type=Path)
    parser.add_argument("precision", type=Path)
    args = parser.parse_args()
    page = PAGE.read_text()
    capacity = report_body(args.capacity)
    precision = report_body(args.precision)
    lift_bf16 = [line for line in capacity.splitlines() if line.startswith("| lift |")]
    table_head = [line for line in capacity.splitlines() if line.startswith("| task |")][:1]
    rule = "| --- " * (table_head[0].count("|") - 1) + "|" if table_head else ""
    precision_tables = "\n".join(
        ["**bf16** (the capacity study's lift runs, `runs/capacity`):", "", *table_head, rule,
         *lift_bf16, "", "**fp32** (`runs/precision`, `--override train.precision=fp32`):",
         "", *[line for line in precision.splitlines() if line.startswith("|")], "",
         *[line for line in precision.splitlines() if line.startswith("Provenance")]]
    )  # fmt: skip
    page = fill(page, "precision-tables", precision_tables)
    page = fill(page, "capacity-table", capacity)
    PAGE.write_text(page)
    print(f"wrote {PAGE}")


if __name__ == "__main__":
    main()
