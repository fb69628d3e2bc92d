"""The study's plan: every cell its figures' sweeps launch, and where each stands.

``srl-study`` writes ``<records>/<figure>/plan.json`` before a figure's multiruns: the job
folder name (Hydra's ``run_name``, the records' job folder) and the methods of every job
of every experiment's whole sweep, whatever subset a sitting runs (``-- task=box seed=0``
narrows the commands, not the plan). ``srl-report`` reads it beside the records and lists
each planned cell as done, failed or not run, so that a page of a study that has not
finished says which cells it lacks.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from srl.report.results import ResultError

PLAN = "plan.json"
PLAN_FORMAT = "srl.study_plan/1"

__all__ = ["PLAN", "PLAN_FORMAT", "PlannedCell", "cell_status", "experiment_cells", "read_plan"]


@dataclass(frozen=True)
class PlannedCell:
    """One job of a sweep: its experiment, the sweep's values for it (``key=value``), its
    folder name and the methods it runs."""

    experiment: str
    overrides: tuple[str, ...]
    job: str
    methods: tuple[str, ...]

    def value(self, key: str) -> str | None:
        """The sweep's value of ``key`` for this cell (``None``: not swept)."""
        for override in self.overrides:
            name, _, value = override.partition("=")
            if name == key:
                return value
        return None


def _key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def experiment_cells(experiment: str, overrides: Sequence[str] = ()) -> list[PlannedCell]:
    """Every job of ``srl-pipeline -m experiment=<experiment> <overrides>``'s whole sweep.

    ``overrides`` on a key the experiment sweeps (``task=box``, ``seed=0``) are left out:
    the plan is the sweep's, not one sitting's; the others (``scale=cpu``, ``obs=both``)
    apply, as they name the folders.
    """
    from hydra import compose, initialize_config_dir
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    from srl.config import CONF_DIR

    base = [f"experiment={experiment}", *overrides]
    cells = []
    saved = GlobalHydra.instance().hydra if GlobalHydra.instance().is_initialized() else None
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            cfg = compose("pipeline", overrides=base, return_hydra_config=True)
            params = OmegaConf.to_container(cfg.hydra.sweeper.params or {})
            base = [o for o in base if _key(o) not in params]
            sweep = OverridesParser.create().parse_overrides(
                [f"{key}={value}" for key, value in params.items()]
            )
            points = BasicSweeper.split_arguments(sweep, None)
            for point in points[0] if points else [[]]:
                job = compose("pipeline", overrides=[*base, *point], return_hydra_config=True)
                HydraConfig.instance().set_config(job)
                cells.append(
                    PlannedCell(experiment, tuple(point), str(job.run_name),
                                tuple(str(job.run_methods).split("+")))
                )  # fmt: skip
    finally:
        HydraConfig.instance().cfg = None
        GlobalHydra.instance().clear()
        if saved is not None:  # a caller's own initialize() context goes on as it was
            GlobalHydra.instance().initialize(saved)
    return cells


def write_plan(
    folder: Path, figure: str, experiments: Sequence[str], overrides: Sequence[str]
) -> list[PlannedCell]:
    """Writes ``folder/plan.json``: every cell of ``experiments``' sweeps; returns them.

    Composing each cell takes about a second, so a plan of the same experiments, overrides
    and sources (srl's :func:`~srl.pipeline.cache.source_hash`, configs included) is kept.
    """
    from srl.pipeline.cache import source_hash

    blob = json.dumps([list(experiments), list(overrides), source_hash()])
    key = hashlib.sha256(blob.encode()).hexdigest()
    folder = Path(folder)
    try:
        if json.loads((folder / PLAN).read_text()).get("key") == key:
            return read_plan(folder)
    except (OSError, ValueError):  # none yet, or damaged: written again
        pass
    cells = [cell for e in experiments for cell in experiment_cells(e, overrides)]
    folder.mkdir(parents=True, exist_ok=True)
    data = {
        "format": PLAN_FORMAT, "key": key, "figure": figure, "experiments": list(experiments),
        "overrides": list(overrides),
        "cells": [{"experiment": c.experiment, "overrides": list(c.overrides), "job": c.job,
                   "methods": list(c.methods)} for c in cells],
    }  # fmt: skip
    tmp = folder / f".{PLAN}.tmp"
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(folder / PLAN)
    return cells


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
        if data.get("format") != PLAN_FORMAT:
            raise ValueError(f"format {data.get('format')!r}, not {PLAN_FORMAT!r}")
        return [
            PlannedCell(c["experiment"], tuple(c["overrides"]), c["job"], tuple(c["methods"]))
            for c in data["cells"]
        ]
    except (ValueError, KeyError, TypeError) as error:
        raise ResultError(
            f"{path} is not a study plan ({error}); srl-study writes it: run "
            "`srl-study --report-only` with the study's figures to write it again."
        ) from None


def cell_status(records: Path, cell: PlannedCell) -> dict[str, tuple[str, Path | None]]:
    """Each method of ``cell``: ``("done", its result.json)`` when recorded (a selection:
    its AUC-PR pick, else its first), ``("failed", error.txt)``, or ``("not run", None)``."""
    out = {}
    for method in cell.methods:
        folder = Path(records) / cell.job / method
        picks = sorted(
            folder.glob("best-*/record.json"), key=lambda p: p.parent.name != "best-auc_pr"
        )
        if (folder / "record.json").is_file():
            out[method] = ("done", folder / "result.json")
        elif picks:
            out[method] = ("done", picks[0].parent / "result.json")
        elif errors := sorted(folder.rglob("error.txt")):
            out[method] = ("failed", errors[0])
        else:
            out[method] = ("not run", None)
    return out
