"""``srl-reward``: annotate a dataset, learn a reward with one method, save it and score it on V.

    srl-reward task=box reward=tgr_i supervision=episode
    srl-reward task=lift obs=features reward=sup_and_flat supervision=timestep supervision.budget=8
    srl-reward task=lift obs=features reward=oril reward.regularizer=nnpu scale=tiny

Writes into ``<run dir>/reward=<method>,supervision=<kind>,budget=<b>/``:
``reward_model.pt`` (a :class:`~srl.rewards.RewardRelabel`, ``RewardRelabel.load``),
``metrics.json`` (V's scores, the annotation counts, training histories),
``annotations.json`` (every set's episode ids), ``checkpoints/`` and, with
``reward.relabel=true``, ``relabelled/``: the dataset with the model's rewards.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from srl.config import validate
from srl.data import TrajectoryDataset, annotate
from srl.rewards import RewardRelabel, make_reward_method
from srl.rewards.methods import validation_quality
from srl.rewards.relabel import relabel_dataset

log = logging.getLogger(__name__)


def run_dir_name(cfg: DictConfig) -> str:
    return f"reward={cfg.reward.method},supervision={cfg.supervision.kind},budget={cfg.supervision.budget}"


def run_reward(cfg: DictConfig, out_dir: Path) -> dict:
    """Annotates, fits, saves and scores; returns what ``metrics.json`` holds."""
    groups = validate(cfg)
    reward, supervision, scale = groups["reward"], groups["supervision"], groups["scale"]
    torch.set_num_threads(reward.threads)
    out = out_dir / run_dir_name(cfg)
    out.mkdir(parents=True, exist_ok=True)
    dataset = TrajectoryDataset(Path(cfg.data.root) / cfg.data.name)
    annotations = annotate(dataset, seed=cfg.seed, **supervision.kwargs())
    annotations.save(out / "annotations.json")
    steps, batch = scale.reward_budget(groups["obs"].reward)
    method = make_reward_method(
        reward, obs=groups["obs"].reward, steps=steps, batch_size=batch,
        seed=cfg.seed, progress=reward.progress, out_dir=out, device=cfg.device,
    )  # fmt: skip
    model = method.fit(annotations)
    transform = RewardRelabel(model, threshold=reward.threshold)
    transform.save(out / "reward_model.pt")
    quality = validation_quality(transform, annotations)
    metrics = {
        "task": cfg.task.name, "dataset": str(dataset.root), "method": reward.method,
        "obs": groups["obs"].reward, "supervision": supervision.kind, "budget": supervision.budget,
        "seed": cfg.seed, "quality": dataclasses.asdict(quality), "counts": annotations.counts,
        "summary": annotations.summary(),
        "chosen_regularizer": getattr(method, "chosen", None),
        "models": [
            {"name": r.name, "labeller": r.labeller, "train_episodes": len(r.train_episodes),
             **({"best_step": r.result.best_step, "best_value": r.result.best_value,
                 "steps_done": r.result.steps_done, "stopped_early": r.result.stopped_early,
                 "history": r.result.history} if r.result else {})}
            for r in method.reports
        ],
        "iterations": method.iterations,
        "config": OmegaConf.to_container(cfg.reward, resolve=True),
    }  # fmt: skip
    if reward.relabel:
        relabelled = relabel_dataset(transform, dataset, out / "relabelled", note=run_dir_name(cfg))
        metrics["relabelled"] = str(relabelled.root)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    return metrics


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    metrics = run_reward(cfg, out_dir)
    q = metrics["quality"]
    print(metrics["summary"])
    print(
        f"{metrics['method']} on {metrics['task']} ({metrics['supervision']}, {metrics['budget']}x): "
        f"V AUC-PR {q['auc_pr']:.3f}, precision {q['precision']:.3f}, F1 {q['f_score']:.3f}, "
        f"ROC-AUC {q['roc_auc']:.3f}"
    )
    print(f"reward model and metrics.json: {out_dir / run_dir_name(cfg)}")


if __name__ == "__main__":
    main()
