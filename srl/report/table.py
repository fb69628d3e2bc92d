"""Runs grouped over seeds into table rows, written as markdown and CSV.

A row is one (task, obs_policy, supervision, budget, agent, method) cell of the paper's
figures (and relabelling: R or ``[R >= threshold]``, shown where it varies), with the final success rate, return and reward metrics averaged over its seeds;
under model selection (``pipeline.select``) each metric's pick is a row of its own
(``selected_by``), and the markdown shows metrics that picked the same policies on every
seed as one row (:func:`merge_shared_picks`).
"""

from __future__ import annotations

import csv
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from srl.report.results import METHODS, QUALITY_METRICS, RunResult
from srl.report.stats import Interval, mean_ci

__all__ = ["GROUP_KEYS", "Row", "group_runs", "markdown_table", "merge_shared_picks", "write_csv"]

# The spec's grouping; obs_reward and scale join it so that different set-ups never share
# a mean, and the markdown shows them only where they vary.
GROUP_KEYS: tuple[str, ...] = (
    "task",
    "obs_policy",
    "supervision",
    "budget",
    "agent",
    "method",
    "relabel",
    "obs_reward",
    "scale",
    "selected_by",
)
SHOWN_KEYS: tuple[str, ...] = ("task", "obs_policy", "supervision", "budget", "agent", "method")
OPTIONAL_KEYS: tuple[str, ...] = ("relabel", "obs_reward", "scale", "selected_by")


@dataclass(frozen=True)
class Row:
    """One table row: a group of runs that differ only by seed."""

    key: dict[str, object]
    runs: tuple[RunResult, ...]
    success: Interval
    ret: Interval
    quality: dict[str, Interval] = field(default_factory=dict)

    @property
    def seeds(self) -> list[int]:
        return sorted(r.seed for r in self.runs)

    @property
    def repeated_seeds(self) -> list[int]:
        seeds = self.seeds
        return sorted({s for s in seeds if seeds.count(s) > 1})


def _order(row_key: dict[str, object]) -> tuple:
    method = str(row_key["method"])
    rank = METHODS.index(method) if method in METHODS else len(METHODS)
    return (
        row_key["task"],
        row_key["obs_policy"],
        row_key["supervision"],
        row_key["budget"],
        row_key["obs_reward"],
        row_key["scale"],
        rank,
        row_key["agent"],
        row_key["relabel"],
        str(row_key["selected_by"] or ""),
    )


def group_runs(runs: Sequence[RunResult]) -> list[Row]:
    """Groups runs by :data:`GROUP_KEYS`; within each set-up, GT and BC come first."""
    groups: dict[tuple, list[RunResult]] = defaultdict(list)
    for run in runs:
        groups[tuple(getattr(run, k) for k in GROUP_KEYS)].append(run)
    rows = []
    for values, members in groups.items():
        members.sort(key=lambda r: (r.seed, str(r.path)))
        quality = {}
        for metric in QUALITY_METRICS:
            scored = [r.reward_quality[metric] for r in members if r.reward_quality is not None]
            if scored:
                quality[metric] = mean_ci(scored)
        rows.append(
            Row(
                key=dict(zip(GROUP_KEYS, values)),
                runs=tuple(members),
                success=mean_ci([r.final["success_rate"] for r in members]),
                ret=mean_ci([r.final["return"] for r in members]),
                quality=quality,
            )
        )
    rows.sort(key=lambda row: _order(row.key))
    return rows


def merge_shared_picks(rows: Sequence[Row]) -> list[Row]:
    """``rows`` with the picks of one cell that trained the same policies (the same
    ``train_dir`` on every seed: one candidate picked by several metrics) as one row whose
    ``selected_by`` lists the metrics, ``"f_score, precision"``; other rows as they are.

    Examples:
        >>> merge_shared_picks([])
        []
    """
    out: list[Row] = []
    index: dict[tuple, int] = {}
    for row in rows:
        policies = tuple(r.train_dir for r in row.runs)
        if row.key["selected_by"] is None or not all(policies):
            out.append(row)
            continue
        cell = tuple((k, v) for k, v in row.key.items() if k != "selected_by") + (policies,)
        if cell not in index:
            index[cell] = len(out)
            out.append(row)
            continue
        first = out[index[cell]]
        picks = f"{first.key['selected_by']}, {row.key['selected_by']}"
        out[index[cell]] = replace(first, key={**first.key, "selected_by": picks})
    return out


def format_interval(ci: Interval | None, digits: int = 3) -> str:
    """``mean ± half-width``, or ``value (n=1)`` for a single seed; ``-`` when absent."""
    if ci is None:
        return "-"
    if ci.half_width is None:
        return f"{ci.mean:.{digits}f} (n=1)"
    return f"{ci.mean:.{digits}f} ± {ci.half_width:.{digits}f}"


def _varying(rows: Sequence[Row], key: str) -> bool:
    return len({row.key[key] for row in rows}) > 1


def markdown_table(rows: Sequence[Row], *, metric: str = "auc_pr") -> str:
    """The report's table: set-up columns, n, then mean ± 95% CI of each score; the picks
    that share their policies are one row (:func:`merge_shared_picks`)."""
    rows = merge_shared_picks(rows)
    keys = list(SHOWN_KEYS) + [k for k in OPTIONAL_KEYS if _varying(rows, k)]
    header = keys + ["n", "success rate", "return", metric]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    for row in rows:
        method = str(row.key["method"])
        shown_method = f"**{method}** (ref.)" if method in ("gt", "bc") else method
        cells = [shown_method if k == "method" else str(row.key[k] or "-") for k in keys]
        cells += [
            str(len(row.runs)),
            format_interval(row.success),
            format_interval(row.ret, digits=2),
            format_interval(row.quality.get(metric)),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _ci_fields(prefix: str, ci: Interval | None) -> dict[str, object]:
    if ci is None:
        return {f"{prefix}_mean": "", f"{prefix}_ci_low": "", f"{prefix}_ci_high": ""}
    return {
        f"{prefix}_mean": ci.mean,
        f"{prefix}_ci_low": "" if ci.low is None else ci.low,
        f"{prefix}_ci_high": "" if ci.high is None else ci.high,
    }


def csv_rows(rows: Sequence[Row]) -> list[dict[str, object]]:
    """Flat records of every row: all keys, seeds, and every interval's mean, low, high."""
    records = []
    for row in rows:
        record: dict[str, object] = dict(row.key)
        record["n"] = len(row.runs)
        record["seeds"] = " ".join(str(s) for s in row.seeds)
        record.update(_ci_fields("success_rate", row.success))
        record.update(_ci_fields("return", row.ret))
        for metric in QUALITY_METRICS:
            record.update(_ci_fields(metric, row.quality.get(metric)))
        records.append(record)
    return records


def write_csv(rows: Sequence[Row], path: Path) -> None:
    """``report.csv``: one line per row, empty cells where a value does not exist."""
    records = csv_rows(rows)
    fields = list(records[0]) if records else list(GROUP_KEYS)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(records)
