"""A Hydra callback that reports a whole ``srl-pipeline`` multirun when its jobs are done."""

from __future__ import annotations

import logging
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

log = logging.getLogger(__name__)


class SweepReport(Callback):
    """``srl-report`` over the sweep folder after the last job (basic, joblib and
    submitit launchers all return here once their jobs finished)."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        from srl.report import ResultError, build_report

        root = Path(config.hydra.sweep.dir)
        try:
            report = build_report(root, root, skip_invalid=True)
        except (ResultError, FileNotFoundError) as error:
            log.warning("no sweep report for %s: %s", root, error)
            return
        log.info("sweep report: %d runs -> %s", report["n_runs"], report["report_md"])
