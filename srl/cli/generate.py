"""``srl-generate``: write the logged dataset of the composed task and scale.

    srl-generate task=box scale=cpu            # -> data/box-pixels-cpu-seed0
    srl-generate task=lift obs=features scale=tiny

Killed midway, the same command resumes where it stopped; a finished dataset is reused.
"""

from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from srl.config import env_kwargs, validate
from srl.data.behaviour import BehaviourConfig
from srl.data.generate import GenerateConfig, generate


def generate_config(cfg: DictConfig) -> GenerateConfig:
    groups = validate(cfg)
    task, obs, scale, run = groups["task"], groups["obs"], groups["scale"], groups["generate"]
    behaviour = {
        k: tuple(v) if isinstance(v, list) else v
        for k, v in OmegaConf.to_container(cfg.behaviour).items()
    }
    return GenerateConfig(
        task=task.name, episodes=scale.episodes, seed=cfg.data.seed, workers=scale.workers,
        **env_kwargs(task, obs), behaviour=BehaviourConfig(**behaviour), frames_per_batch=run.frames_per_batch,
        shard_steps=run.shard_steps, backend=run.backend, ray=run.ray,
    )  # fmt: skip


def dataset_path(cfg: DictConfig) -> Path:
    return Path(cfg.data.root) / cfg.data.name


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    dest = dataset_path(cfg)
    manifest = generate(generate_config(cfg), dest)
    print(
        f"{dest}: {manifest.episodes} episodes, {manifest.steps} steps, "
        f"{manifest.success_fraction:.0%} solved (hash {manifest.content_hash[:12]})"
    )


if __name__ == "__main__":
    main()
