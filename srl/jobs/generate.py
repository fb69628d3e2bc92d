"""The generate job: the logged dataset of a composed config's task, obs and scale."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

from omegaconf import DictConfig

from srl.config import env_kwargs, validate
from srl.data.generate import GenerateConfig, generate
from srl.data.schema import Manifest
from srl.jobs.paths import writable_problem

log = logging.getLogger(__name__)

__all__ = ["dataset_folder_problem", "dataset_path", "generate_config", "run_generate"]


def generate_config(cfg: DictConfig) -> GenerateConfig:
    """The :class:`~srl.data.generate.GenerateConfig` of the groups ``task``, ``obs``,
    ``scale``, ``generate``, ``behaviour`` and ``data.seed`` of ``cfg``."""
    groups = validate(cfg)
    task, obs, scale, run = groups["task"], groups["obs"], groups["scale"], groups["generate"]
    behaviour = groups["behaviour"]  # pairs as tuples, as the manifest records them
    pairs = {k: tuple(v) for k, v in vars(behaviour).items() if isinstance(v, list)}
    behaviour = dataclasses.replace(behaviour, **pairs)
    return GenerateConfig(
        task=task.name, episodes=scale.episodes, seed=groups["data"].seed, workers=scale.workers,
        **env_kwargs(task, obs), behaviour=behaviour, frames_per_batch=run.frames_per_batch,
        shard_steps=run.shard_steps, backend=str(run.backend), ray=dict(run.ray),
        portable=bool(run.portable),
    )  # fmt: skip


def dataset_path(cfg: DictConfig) -> Path:
    """``data.root / data.name``, where ``cfg``'s dataset lives (validated)."""
    data = validate(cfg)["data"]
    return Path(data.root) / data.name


def dataset_folder_problem(dest: Path) -> str | None:
    """Why generation cannot write the dataset folder ``dest``, with what to do (``None``: it
    can, or a finished dataset is there, which is only read: a read-only root is fine)."""
    if (dest / "manifest.json").exists():
        return None
    problem = writable_problem(dest)
    if problem is None:
        return None
    return (
        f"the dataset folder {dest} (data.root/data.name) cannot be written: {problem}. "
        "Give data.root=<a writable folder>."
    )


def run_generate(cfg: DictConfig) -> Manifest:
    """Generates (or resumes, or reuses) ``cfg``'s dataset; returns its manifest."""
    dest = dataset_path(cfg)
    manifest = generate(generate_config(cfg), dest)
    log.info(
        "%s: %d episodes, %d steps, %.0f%% solved (hash %s)", dest, manifest.episodes,
        manifest.steps, 100 * manifest.success_fraction, manifest.content_hash[:12],
    )  # fmt: skip
    return manifest
