"""Composing the study's plan (:mod:`srl.report.plan` reads it): every job of an
experiment's whole sweep, named as Hydra names its folder."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path

from srl.config import CONF_DIR
from srl.pipeline.cache import PACKAGE_DIR, source_hash
from srl.report.plan import PLAN, PLAN_FORMAT, PlannedCell, plan_cells

__all__ = ["composing_hash", "experiment_cells", "write_plan"]


def composes(path: Path) -> bool:
    """Whether a package file (its path under ``srl/``) decides how a plan composes: the
    configs, their schemas and resolvers (``srl/config``) and this module."""
    return path.suffix == ".yaml" or (
        path.suffix == ".py"
        and (path.parts[0] == "config" or path.as_posix() == "pipeline/plan.py")
    )


def composing_hash(package_dir: Path = PACKAGE_DIR) -> str:
    """:func:`~srl.pipeline.cache.source_hash` over the files that :func:`composes` keeps."""
    return source_hash(package_dir, composes)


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
    and composing sources (:func:`composing_hash`) is kept: a change to a learner or a
    stage leaves the plan, and its file, as they were.
    """
    blob = json.dumps([list(experiments), list(overrides), composing_hash()])
    key = hashlib.sha256(blob.encode()).hexdigest()
    folder = Path(folder)
    try:
        data = json.loads((folder / PLAN).read_text())
        if data.get("key") == key:
            return plan_cells(data, folder / PLAN)
    except (OSError, ValueError, AttributeError):  # none yet, or damaged: written again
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
