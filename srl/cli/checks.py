"""Checks every console script makes before its job runs, as a Hydra callback: an output
folder that cannot be written stops it with exit code 2 and what to do, not a traceback."""

from __future__ import annotations

import sys

from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from srl.jobs.paths import writable_problem


def refuse(message: str) -> None:
    """Prints ``message`` as the console script's error and exits with code 2."""
    print(f"{sys.argv[0].rsplit('/', 1)[-1]}: error: {message}", file=sys.stderr)
    sys.exit(2)


def check_output_dir(path: str, key: str) -> None:
    """Exits with code 2 if ``path`` (the value of ``key``) cannot be made or written."""
    problem = writable_problem(path)
    if problem is not None:
        refuse(
            f"the output folder {path} ({key}) cannot be written: {problem}. Give "
            f"{key}=<a writable folder>."
        )


class OutputDirCheck(Callback):
    """``hydra.run.dir`` (or ``hydra.sweep.dir``) must be a writable folder or makeable,
    checked before Hydra makes it and writes its ``.hydra/`` there."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        HydraConfig.instance().set_config(config)  # run.dir reads ${hydra:...}
        check_output_dir(str(config.hydra.run.dir), "hydra.run.dir")

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        HydraConfig.instance().set_config(config)
        check_output_dir(str(config.hydra.sweep.dir), "hydra.sweep.dir")
