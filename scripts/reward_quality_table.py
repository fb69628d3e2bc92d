"""A markdown table of reward quality on V from srl-reward runs (their metrics.json).

    python scripts/reward_quality_table.py runs/quality/pixels [more roots...] [--metric auc_pr]

Rows: method (with TGR's t0 and ORIL's regulariser), supervision and budget; columns:
task and obs. Each cell: mean ± standard deviation over the seeds found, the count in
brackets. Runs with the same row, column and seed are refused (the table would hide one).
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import defaultdict
from pathlib import Path


def row_key(m: dict) -> tuple:
    cfg, method = m["config"], m["method"]
    label = method
    if method in ("tgr", "tgr_i"):
        label += f" ({cfg['t0_mode']}, t0={cfg['t0']})"
    if method == "tgr_i" and cfg.get("combine", "mean") != "mean":
        label += f" [{cfg['combine']}]"
    if method == "oril":
        label += f" [{cfg['regularizer']}]"
    if method == "sup_and_flat" and cfg.get("flat_weight", 1.0) != 1.0:
        label += f" (flat weight {cfg['flat_weight']})"
    if method == "gt" and cfg.get("learned"):
        label += " (learned)"
    return (label, m["supervision"], m["budget"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("roots", nargs="+")
    p.add_argument("--metric", default="auc_pr")
    args = p.parse_args()
    cells: dict[tuple, dict[tuple, dict[int, float]]] = defaultdict(lambda: defaultdict(dict))
    regs: dict[tuple, list[str]] = defaultdict(list)
    columns = set()
    for root in args.roots:
        for path in sorted(Path(root).rglob("metrics.json")):
            m = json.loads(path.read_text())
            row, col = row_key(m), (m["task"], m["obs"])
            if m["seed"] in cells[row][col]:
                raise SystemExit(f"{path}: a second run of {row} {col} seed {m['seed']}")
            cells[row][col][m["seed"]] = m["quality"][args.metric]
            columns.add(col)
            if m.get("chosen_regularizer") and m["config"]["regularizer"] == "best":
                regs[row].append(m["chosen_regularizer"])
    cols = sorted(columns)
    print("| method | supervision, budget | " + " | ".join(f"{t} ({o})" for t, o in cols) + " |")
    print("| --- | --- | " + " | ".join("---" for _ in cols) + " |")
    for row in sorted(cells, key=lambda r: (r[1], r[2], r[0])):
        out = []
        for col in cols:
            values = list(cells[row][col].values())
            if not values:
                out.append("–")
            elif len(values) == 1:
                out.append(f"{values[0]:.2f} (1)")
            else:
                sd = statistics.stdev(values)
                out.append(f"{statistics.mean(values):.2f} ± {sd:.2f} ({len(values)})")
        label, supervision, budget = row
        chosen = f" picked {', '.join(sorted(set(regs[row])))}" if regs[row] else ""
        print(f"| {label}{chosen} | {supervision}, {budget}x | " + " | ".join(out) + " |")


if __name__ == "__main__":
    main()
