"""``srl-reward``: annotate a dataset, learn a reward with one method, save it and score it on V.

    srl-reward task=box reward=tgr_i supervision=episode
    srl-reward task=lift obs=features reward=sup_and_flat supervision=timestep supervision.budget=8
    srl-reward task=lift obs=features reward=oril reward.regularizer=nnpu scale=tiny

Writes into ``<run dir>/reward=<method>,supervision=<kind>,budget=<b>/``:
``reward_model.pt`` (a :class:`~srl.rewards.RewardRelabel`, ``RewardRelabel.load``),
``metrics.json`` (V's scores, the annotation counts, training histories),
``annotations.json`` (every set's episode ids), ``checkpoints/`` and, with
``reward.relabel=true``, ``relabelled/``: the dataset with the model's rewards
(:func:`srl.jobs.reward.run_reward`).
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from srl.config import CONF_DIR
from srl.data.annotate import AnnotationError
from srl.envs.gl import RenderingUnavailableError
from srl.jobs.reward import reward_dir_name, run_reward

log = logging.getLogger(__name__)


@hydra.main(config_path=CONF_DIR, config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        metrics = run_reward(cfg, out_dir)
    except (AnnotationError, RenderingUnavailableError, ValueError) as error:
        log.error("%s", error)
        sys.exit(2)
    q = metrics["quality"]
    print(metrics["summary"])
    print(
        f"{metrics['method']} on {metrics['task']} ({metrics['supervision']}, {metrics['budget']}x): "
        f"V AUC-PR {q['auc_pr']:.3f}, precision {q['precision']:.3f}, F1 {q['f_score']:.3f}, "
        f"ROC-AUC {q['roc_auc']:.3f}"
    )
    print(f"reward model and metrics.json: {out_dir / reward_dir_name(cfg)}")


if __name__ == "__main__":
    main()
