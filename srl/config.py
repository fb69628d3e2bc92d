"""Structured-config schemas of the Hydra groups, validated before any compute.

Each group's YAML files start from its ``schema`` (registered here in Hydra's
ConfigStore), so a wrong type fails at composition, and :func:`validate` runs the
``__post_init__`` checks, which name the key and the allowed values.
"""

from __future__ import annotations

from dataclasses import dataclass

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from srl.data.annotate import SupervisionConfig
from srl.envs.jaco_env import OBS_TYPES
from srl.envs.tasks import TASKS
from srl.rewards.config import RewardConfig

SCALES = ("tiny", "cpu", "paper")
NET_INPUTS = ("pixels", "features")


def _check_choice(key: str, value: str, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"{key}={value!r} is not allowed; choose one of: {', '.join(allowed)}.")


def _check_positive(key: str, value: int, low: int = 1) -> None:
    if value < low:
        raise ValueError(f"{key} must be >= {low}, got {value}.")


@dataclass
class TaskConfig:
    """``task``: which task, and when its episodes end (see :mod:`srl.envs.success`)."""

    name: str = "box"
    max_steps: int = 400
    steps_after_success: int = 20
    success_hold: int = 5

    def __post_init__(self) -> None:
        _check_choice("task.name", self.name, tuple(TASKS))
        _check_positive("task.max_steps", self.max_steps)
        _check_positive("task.steps_after_success", self.steps_after_success, 0)
        _check_positive("task.success_hold", self.success_hold)


@dataclass
class ObsConfig:
    """``obs``: what the env emits, and what the reward net and the policy read."""

    env: str = "pixels"
    reward: str = "pixels"
    policy: str = "pixels"
    image_size: int = 64

    def __post_init__(self) -> None:
        _check_choice("obs.env", self.env, OBS_TYPES)
        for key in ("reward", "policy"):
            value = getattr(self, key)
            _check_choice(f"obs.{key}", value, NET_INPUTS)
            if self.env not in (value, "both"):
                raise ValueError(
                    f"obs.{key}={value!r} needs the env to emit it, but obs.env={self.env!r}; "
                    "use obs.env=both."
                )
        _check_positive("obs.image_size", self.image_size)


@dataclass
class ScaleConfig:
    """``scale``: how big every stage is."""

    name: str = "cpu"
    demo_episodes: int = 10
    episodes: int = 1000  # dataset size
    workers: int = 2  # generation worker processes
    reward_steps: int = 3000  # srl-reward: gradient steps per reward model (at most)
    reward_batch: int = 256  # srl-reward: rows per step

    def __post_init__(self) -> None:
        _check_choice("scale.name", self.name, SCALES)
        _check_positive("scale.demo_episodes", self.demo_episodes)
        _check_positive("scale.episodes", self.episodes)
        _check_positive("scale.workers", self.workers)
        _check_positive("scale.reward_steps", self.reward_steps)
        _check_positive("scale.reward_batch", self.reward_batch)


SCHEMAS = {
    "task": TaskConfig,
    "obs": ObsConfig,
    "scale": ScaleConfig,
    "reward": RewardConfig,
    "supervision": SupervisionConfig,
}


def register_schemas() -> None:
    """Stores each group's schema as ``<group>/schema`` in Hydra's ConfigStore."""
    store = ConfigStore.instance()
    for group, node in SCHEMAS.items():
        store.store(group=group, name="schema", node=node)


def validate(cfg: DictConfig) -> dict:
    """Instantiates every group's schema, running its checks; returns the objects."""
    return {group: OmegaConf.to_object(cfg[group]) for group in SCHEMAS if group in cfg}


register_schemas()
