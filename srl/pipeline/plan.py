"""Composing the study's plan (:mod:`srl.report.plan` reads it): every job of an
experiment's whole sweep, named as Hydra names its folder."""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Sequence
from pathlib import Path

from srl.config import CONF_DIR
from srl.pipeline.cache import PACKAGE_DIR, source_hash
from srl.report.plan import PLAN, PLAN_FORMAT, PlannedCell, plan_cells

__all__ = ["KEYING_MODULES", "composing_hash", "experiment_cells", "planned_keys", "write_plan"]

log = logging.getLogger(__name__)


#: The modules, besides ``srl/config``, whose code decides a planned method's record key
#: (:func:`srl.pipeline.records.cell_key`: the stages' configs and what they read).
KEYING_MODULES = (
    "pipeline/plan.py", "pipeline/records.py", "pipeline/stages.py", "pipeline/run.py",
    "jobs/generate.py", "jobs/reward.py", "jobs/train.py", "rewards/config.py",
)  # fmt: skip


def composes(path: Path) -> bool:
    """Whether a package file (its path under ``srl/``) decides how a plan composes or what
    its record keys are: the configs, their schemas and resolvers (``srl/config``), this
    module and :data:`KEYING_MODULES`."""
    return path.suffix == ".yaml" or (
        path.suffix == ".py" and (path.parts[0] == "config" or path.as_posix() in KEYING_MODULES)
    )


def planned_keys(cfg, overrides: Sequence[str]) -> dict[str, str]:
    """The record key (:func:`~srl.pipeline.records.cell_key`) of each method of the job
    ``cfg`` composes (``overrides``: its command line), as the configs give it now, by the
    method's folder in the job (``"gt"``, or a selection's picks: ``"tgr/best-auc_pr"``):
    a record made with other settings than these is run again, and its new record replaces
    it. A method whose key only a run can compute (one that reads a file not made yet), or
    whose run would fail (a selection candidate its configs refuse: the run says so as a
    failed cell), is left out, said in the log; the other methods keep theirs."""
    from srl.config import job_methods, validate
    from srl.jobs.generate import dataset_path
    from srl.pipeline.records import cell_key
    from srl.pipeline.run import PipelineError, compose_method, selection_runs
    from srl.pipeline.stages import Job, MethodRun

    groups = validate(cfg)
    select = groups["pipeline"].select
    methods = job_methods(groups["pipeline"].methods, groups["reward"].method, groups["agent"].name)
    job = Job(cfg=cfg, dir=Path("job"), dataset=dataset_path(cfg))  # labels: under job.dir
    keys = {}
    for method in methods:
        try:
            method_cfg = compose_method(cfg, list(overrides), method, config_name="pipeline")
            run = MethodRun(method, method_cfg, job.dir / method, job)
            targets = selection_runs(run, select)[1] if select.selects(method) else [run]
            keys.update({target.label: cell_key(target)[0] for target in targets})
        except (OSError, ValueError, PipelineError) as error:
            log.info("%s: no planned key for %s (%s)", overrides, method, error)
    return keys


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
                                tuple(str(job.run_methods).split("+")),
                                planned_keys(job, [*base, *point]))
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
                   "methods": list(c.methods), "keys": dict(c.keys)} for c in cells],
    }  # fmt: skip
    tmp = folder / f".{PLAN}.tmp"
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(folder / PLAN)
    return cells
