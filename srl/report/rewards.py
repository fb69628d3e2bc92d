"""Reward quality on V from ``srl-reward`` runs (their ``metrics.json``), as a markdown table.

Rows: method (with TGR's t0 and ORIL's regulariser), supervision and budget; columns: task
and obs. Each cell: mean ± standard deviation over the seeds found, the count in brackets.
"""

from __future__ import annotations

import json
import statistics
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from srl.report.results import QUALITY_METRICS, ResultError

__all__ = ["RewardTable", "collect_reward_runs", "reward_label", "reward_table"]

RowKey = tuple[str, str, int]  # (method label, supervision, budget)
ColumnKey = tuple[str, str]  # (task, obs)


def reward_label(metrics: Mapping[str, Any]) -> str:
    """The method as a table row names it: ``"tgr (step, t0=150)"``, ``"oril [nnpu]"``, ...

    Options that change what the method learns join its name (TGR's t0 and its mode, TGR-i's
    combine rule unless ``mean``, ORIL's regulariser, a non-default flat weight, a learned GT),
    so that runs with different settings never share a cell.

    Examples:
        >>> reward_label({"method": "tgr", "config": {"t0_mode": "step", "t0": 150}})
        'tgr (step, t0=150)'
        >>> reward_label({"method": "oril", "config": {"regularizer": "nnpu"}})
        'oril [nnpu]'
        >>> reward_label({"method": "ot", "config": {"ot_input": "embedding"}})
        'ot (embedding)'
    """
    cfg, method = metrics["config"], metrics["method"]
    label = method
    if method in ("tgr", "tgr_i", "tgr_and_sup"):
        label += f" ({cfg['t0_mode']}, t0={cfg['t0']})"
    if method in ("oril", "oril_i"):
        label += f" [{cfg['regularizer']}]"
    if method in ("tgr_i", "oril_i") and cfg.get("combine", "mean") != "mean":
        label += f" [{cfg['combine']}]"
    if method == "sup_and_flat" and cfg.get("flat_weight", 1.0) != 1.0:
        label += f" (flat weight {cfg['flat_weight']})"
    if method == "gt" and cfg.get("learned"):
        label += " (learned)"
    if method == "ot" and cfg.get("ot_input", "features") != "features":
        label += f" ({cfg['ot_input']})"
    return label


@dataclass
class RewardTable:
    """Scores of one metric by row, column and seed, and the regularisers ORIL ``best`` chose."""

    metric: str
    cells: dict[RowKey, dict[ColumnKey, dict[int, float]]] = field(
        default_factory=lambda: defaultdict(lambda: defaultdict(dict))
    )
    chosen: dict[RowKey, list[str]] = field(default_factory=lambda: defaultdict(list))

    def add(self, metrics: Mapping[str, Any], path: Path) -> None:
        """Adds one run's score.

        Raises:
            ResultError: a key the table reads is missing, or a run with the same row,
                column and seed is already in (the table would hide one of them).
        """
        try:
            row = (reward_label(metrics), metrics["supervision"], metrics["budget"])
            column = (metrics["task"], metrics["obs"])
            seed, value = metrics["seed"], metrics["quality"][self.metric]
        except KeyError as error:
            raise ResultError(f"{path}: key {error.args[0]!r} is missing") from None
        except TypeError:
            raise ResultError(f"{path}: not an srl-reward metrics.json") from None
        if seed in self.cells[row][column]:
            raise ResultError(
                f"{path}: a second run of {row[0]} ({row[1]}, {row[2]}x) on {column[0]} "
                f"({column[1]}) with seed {seed}"
            )
        self.cells[row][column][seed] = float(value)
        if metrics.get("chosen_regularizer") and metrics["config"].get("regularizer") == "best":
            self.chosen[row].append(metrics["chosen_regularizer"])

    @property
    def columns(self) -> list[ColumnKey]:
        return sorted({column for by_column in self.cells.values() for column in by_column})

    def markdown(self) -> str:
        """The table, rows ordered by supervision, budget and label; ``–`` where no run is."""
        columns = self.columns
        lines = [
            "| method | supervision, budget | "
            + " | ".join(f"{task} ({obs})" for task, obs in columns)
            + " |",
            "| --- | --- | " + " | ".join("---" for _ in columns) + " |",
        ]
        for row in sorted(self.cells, key=lambda r: (r[1], r[2], r[0])):
            out = [_cell(list(self.cells[row][column].values())) for column in columns]
            label, supervision, budget = row
            chosen = (
                f" picked {', '.join(sorted(set(self.chosen[row])))}" if self.chosen[row] else ""
            )
            lines.append(
                f"| {label}{chosen} | {supervision}, {budget}x | " + " | ".join(out) + " |"
            )
        return "\n".join(lines) + "\n"


def _cell(values: list[float]) -> str:
    if not values:
        return "–"
    if len(values) == 1:
        return f"{values[0]:.2f} (1)"
    return f"{statistics.mean(values):.2f} ± {statistics.stdev(values):.2f} ({len(values)})"


def _metrics_files(roots: Iterable[str | Path]) -> list[Path]:
    paths = []
    for root in map(Path, roots):
        if not root.is_dir():
            raise ResultError(f"{root} is not a directory")
        found = sorted(root.rglob("metrics.json"))
        if not found:
            raise ResultError(f"{root}: no srl-reward run (no metrics.json) below it")
        paths += found
    return paths


def collect_reward_runs(roots: Sequence[str | Path], *, metric: str = "auc_pr") -> RewardTable:
    """Reads every ``metrics.json`` under ``roots`` into a :class:`RewardTable` of ``metric``.

    Raises:
        ResultError: an unknown metric, a root that is not a directory or holds no
            ``metrics.json``, an unreadable file, a missing key, or two runs in one cell
            with the same seed; the message names the file.
    """
    if metric not in QUALITY_METRICS:
        raise ResultError(f"metric {metric!r} is not one of {', '.join(QUALITY_METRICS)}")
    table = RewardTable(metric)
    for path in _metrics_files(roots):
        try:
            metrics = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise ResultError(f"{path}: unreadable ({error})") from None
        table.add(metrics, path)
    return table


def reward_table(roots: Sequence[str | Path], *, metric: str = "auc_pr") -> str:
    """The markdown table of ``metric`` on V over every ``srl-reward`` run under ``roots``.

    Examples::

        print(reward_table(["runs/quality/pixels", "runs/quality/features"]))
    """
    return collect_reward_runs(roots, metric=metric).markdown()
