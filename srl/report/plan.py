"""The study's plan: every cell its figures' sweeps launch, and where each stands.

``srl-study`` writes ``<records>/<figure>/plan.json`` before a figure's multiruns
(:func:`srl.pipeline.plan.write_plan`): the job folder name (Hydra's ``run_name``, the
records' job folder) and the methods of every job of every experiment's whole sweep,
whatever subset a sitting runs (``-- task=box seed=0`` narrows the commands, not the
plan). ``srl-report`` reads it beside the records and lists each planned cell as done,
in part (a selection with some of its picks recorded), failed or not run, so that a page
of a study that has not finished says which cells it lacks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from srl.records import COMPLETE, read_json_object
from srl.report.results import ResultError

PLAN = "plan.json"
PLAN_FORMAT = "srl.study_plan/1"

__all__ = [
    "PLAN",
    "PLAN_FORMAT",
    "PlannedCell",
    "cell_status",
    "method_hours",
    "plan_cells",
    "read_plan",
    "recorded_picks",
]


@dataclass(frozen=True)
class PlannedCell:
    """One job of a sweep: its experiment, the sweep's values for it (``key=value``), its
    folder name, the methods it runs and, by method folder (``"gt"``,
    ``"tgr/best-auc_pr"``), the record key each has as the configs give it now (empty in
    a plan written before srl kept them)."""

    experiment: str
    overrides: tuple[str, ...]
    job: str
    methods: tuple[str, ...]
    keys: dict[str, str] = field(default_factory=dict, compare=False, hash=False)

    def value(self, key: str) -> str | None:
        """The sweep's value of ``key`` for this cell (``None``: not swept)."""
        for override in self.overrides:
            name, _, value = override.partition("=")
            if name == key:
                return value
        return None


def read_plan(folder: Path) -> list[PlannedCell] | None:
    """The cells of ``folder/plan.json``; ``None`` without one.

    Raises:
        ResultError: a plan.json that is not one (named, with what to do).
    """
    path = Path(folder) / PLAN
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except ValueError as error:
        raise _not_a_plan(path, error) from None
    return plan_cells(data, path)


def plan_cells(data: Any, path: Path) -> list[PlannedCell]:
    """The cells of a decoded ``plan.json`` (read from ``path``, which errors name).

    Raises:
        ResultError: ``data`` is not a plan of :data:`PLAN_FORMAT`.
    """
    try:
        if data.get("format") != PLAN_FORMAT:
            raise ValueError(f"format {data.get('format')!r}, not {PLAN_FORMAT!r}")
        cells = [
            PlannedCell(c["experiment"], tuple(c["overrides"]), c["job"], tuple(c["methods"]),
                        dict(c.get("keys") or {}))
            for c in data["cells"]
        ]  # fmt: skip
        for cell in cells:
            if not all(isinstance(v, str) for v in [*cell.keys, *cell.keys.values()]):
                raise ValueError(f"{cell.job}: its keys are not strings")
        return cells
    except (ValueError, KeyError, TypeError, AttributeError) as error:
        raise _not_a_plan(path, error) from None


def _not_a_plan(path: Path, error: Exception) -> ResultError:
    return ResultError(
        f"{path} is not a study plan ({error}); srl-study writes it: run "
        "`srl-study --report-only` with the study's figures to write it again."
    )


def _all_picks(folder: Path) -> set[str] | None:
    """The metrics a selection picks by, from any recorded pick's ``selection.json``
    (``None`` when none can be read)."""
    for path in sorted(folder.glob("best-*/selection.json")):
        try:
            picks = json.loads(path.read_text()).get("picks")
        except (OSError, ValueError, AttributeError):
            continue
        if isinstance(picks, dict) and picks:
            return set(picks)
    return None


def _other_settings(records: Path, cell: PlannedCell, target: str) -> bool:
    """Whether ``target``'s record (``"gt"``, ``"tgr/best-auc_pr"``) holds another key than
    the plan's: made with settings the configs no longer give (``False`` where the plan
    has no key for it, or the record cannot be read)."""
    planned = cell.keys.get(target)
    record = read_json_object(Path(records) / cell.job / target / COMPLETE)
    return planned is not None and record is not None and record.get("key") != planned


def cell_status(records: Path, cell: PlannedCell) -> dict[str, tuple[str, Path | None]]:
    """Each method of ``cell``: ``("done", its result.json)`` when recorded (a selection:
    every pick, and the path is its AUC-PR pick's), ``("in part", a recorded pick's
    result.json)`` for a selection some of whose picks are recorded (the AUC-PR pick's where
    it is one of them), ``("other settings", result.json)`` when a record's key is not the
    plan's (the configs changed since: the pipeline runs it again and its new record
    replaces this one), ``("failed", error.txt)``, or ``("not run", None)``."""
    out = {}
    for method in cell.methods:
        folder = Path(records) / cell.job / method
        if (folder / COMPLETE).is_file():
            stale = _other_settings(records, cell, method)
            out[method] = ("other settings" if stale else "done", folder / "result.json")
        elif recorded := recorded_picks(folder):
            wanted = _all_picks(folder)
            status = "done" if wanted is None or wanted <= set(recorded) else "in part"
            shown = "auc_pr" if "auc_pr" in recorded else recorded[0]
            if any(_other_settings(records, cell, f"{method}/best-{m}") for m in recorded):
                status = "other settings"
            out[method] = (status, folder / f"best-{shown}" / "result.json")
        elif errors := sorted(folder.rglob("error.txt")):
            out[method] = ("failed", errors[0])
        else:
            out[method] = ("not run", None)
    return out


def recorded_picks(folder: Path) -> list[str]:
    """The metrics whose picks are recorded in a selection's method ``folder``
    (``best-<metric>/record.json``), sorted."""
    return sorted(p.parent.name.removeprefix("best-") for p in folder.glob("best-*/record.json"))


def method_hours(records: Path, cell: PlannedCell, method: str) -> float | None:
    """The wall hours ``cell``'s ``method`` took, from its records' ``stage_seconds``
    (``record.json``; a selection: summed over its picks' records, the candidates' reward
    stage being in the first pick's); ``None`` without a readable record."""
    folder = Path(records) / cell.job / method
    seconds = None
    for path in [folder / COMPLETE, *sorted(folder.glob(f"best-*/{COMPLETE}"))]:
        record = read_json_object(path)
        stages = record.get("stage_seconds") if record else None
        if isinstance(stages, dict):
            values = [float(v) for v in stages.values() if isinstance(v, (int, float))]
            seconds = (seconds or 0.0) + sum(values)
    return None if seconds is None else seconds / 3600
