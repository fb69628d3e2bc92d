"""``srl-generate``: write the logged dataset of the composed task and scale.

    srl-generate task=box scale=cpu            # -> data/box-pixels-cpu-seed0
    srl-generate task=lift obs=features scale=tiny

Killed midway, the same command resumes where it stopped; a finished dataset is reused
(:func:`srl.jobs.generate.run_generate`).
"""

from __future__ import annotations

import logging
import sys

import hydra
from omegaconf import DictConfig

from srl.config import CONF_DIR
from srl.envs.gl import RenderingUnavailableError
from srl.jobs.generate import dataset_folder_problem, dataset_path, run_generate

log = logging.getLogger(__name__)


@hydra.main(config_path=CONF_DIR, config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    try:
        problem = dataset_folder_problem(dataset_path(cfg))
        if problem is not None:
            raise ValueError(problem)
        manifest = run_generate(cfg)
    except (RenderingUnavailableError, ValueError) as error:
        log.error("%s", error)
        sys.exit(2)
    print(
        f"{dataset_path(cfg)}: {manifest.episodes} episodes, {manifest.steps} steps, "
        f"{manifest.success_fraction:.0%} solved (hash {manifest.content_hash[:12]})"
    )


if __name__ == "__main__":
    main()
