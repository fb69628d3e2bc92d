"""``srl-train``: offline RL (CRR, BC or D4PG) on a relabelled dataset, evaluated in the env.

    srl-train task=lift obs=features agent=crr_mc train.dataset=runs/relabelled/lift-gt
    srl-train task=lift obs=features agent=bc train.episodes=<srl-reward run>/annotations.json
    srl-train task=lift obs=features reward=gt     # CRR-GT: the ground truth relabels it first
    srl-train ... resume=true          # continue from the run directory's last checkpoint

The run directory gets ``logs/``, ``eval.jsonl``, ``checkpoints/last.pt``, ``final.pt``
and ``summary.json`` (:func:`srl.jobs.train.run_train`).
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from srl.config import CONF_DIR
from srl.envs.gl import RenderingUnavailableError
from srl.jobs.train import run_train
from srl.trainers import DatasetNotReadyError, NonFiniteLossError

log = logging.getLogger(__name__)


@hydra.main(config_path=CONF_DIR, config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        summary = run_train(cfg, run_dir)
    except (
        DatasetNotReadyError,
        NonFiniteLossError,
        RenderingUnavailableError,
        ValueError,
    ) as error:
        log.error("%s", error)
        sys.exit(2)
    log.info("done: %s", json.dumps({k: v for k, v in summary.items() if k != "evaluations"}))


if __name__ == "__main__":
    main()
