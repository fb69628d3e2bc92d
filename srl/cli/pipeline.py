"""``srl-pipeline``: generate, annotate, learn the reward, relabel, train, evaluate, report.

    srl-pipeline                                   # the built-in default (experiment=quickstart)
    srl-pipeline -m reward=gt,sqil,oril,tgr,tgr_i agent=crr seed=0,1,2
    srl-pipeline -m agent=bc seed=0,1,2            # the BC baseline
    srl-pipeline -m experiment=fig3_episode_level  # a paper figure's sweep
    srl-pipeline pipeline.stages=[train,evaluate,report]   # some stages, given earlier outputs

Each finished stage leaves a ``done.json`` holding the hash of the configuration that
made it, so running the same command again skips it. See docs/pipeline.md.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from srl.config import CONF_DIR
from srl.envs.gl import RenderingUnavailableError
from srl.pipeline import PipelineError, run_pipeline
from srl.report.table import markdown_table

log = logging.getLogger(__name__)


def print_report(report: dict | None, job_dir: Path) -> None:
    if report is None:
        return
    print(markdown_table(report["rows"]))
    print(f"report:  {report['report_md']}")
    for path in report["figures"]:
        print(f"figure:  {path}")


@hydra.main(config_path=CONF_DIR, config_name="pipeline", version_base="1.3")
def main(cfg: DictConfig) -> None:
    hydra_cfg = HydraConfig.get()
    job_dir = Path(hydra_cfg.runtime.output_dir)
    start = time.perf_counter()
    try:
        out = run_pipeline(
            cfg, job_dir, overrides=list(hydra_cfg.overrides.task),
            config_name=hydra_cfg.job.config_name,
        )  # fmt: skip
    except (PipelineError, RenderingUnavailableError, ValueError) as error:
        log.error("%s", error)
        result = getattr(error, "result", None)
        if result:
            print_report(result["report"], job_dir)
        if hydra_cfg.mode == RunMode.MULTIRUN:
            raise  # Hydra runs the sweep's other jobs, then reports this one's error
        sys.exit(2)
    print_report(out["report"], job_dir)
    print(
        f"{job_dir}: {', '.join(out['methods'])} in {time.perf_counter() - start:.0f} s "
        f"(ran {len(out['ran'])} stages, {len(out['skipped'])} already done)"
    )


if __name__ == "__main__":
    main()
