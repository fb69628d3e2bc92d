"""``srl-demo``: the scripted expert on the composed task, with a PNG strip of both cameras.

srl-demo                          # box, pixels, 10 episodes
srl-demo task=insertion scale=tiny demo.noise=0.2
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
from srl.jobs.demo import run_demo

log = logging.getLogger(__name__)


@hydra.main(config_path=CONF_DIR, config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        result = run_demo(cfg, out_dir)
    except (RenderingUnavailableError, ValueError) as error:
        log.error("%s", error)
        sys.exit(2)
    (out_dir / "demo.json").write_text(json.dumps(result.as_dict(), indent=2))
    print(
        f"expert on {result.task} (noise {result.noise}): solved {result.solved}/"
        f"{result.episodes} = {result.success_rate:.0%}, mean solve step "
        f"{result.mean_solve_step}"
    )
    print(f"camera strip (front over in-hand) and demo.json: {out_dir}")


if __name__ == "__main__":
    main()
