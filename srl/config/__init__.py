"""Structured-config schemas of the Hydra groups, validated before any compute.

Each group's YAML files start from its ``schema`` (registered here in Hydra's
ConfigStore), so a wrong type fails at composition, and :func:`validate` runs the
``__post_init__`` checks, which name the key and the allowed values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, get_args

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from srl.data.annotate import SupervisionConfig
from srl.data.generate import BACKENDS
from srl.envs.jaco_env import OBS_TYPES
from srl.envs.tasks import TASKS
from srl.nets.encoders import ConvPrecision
from srl.pipeline.config import PipelineConfig
from srl.rewards.config import RewardConfig

SCALES = ("tiny", "quick", "cpu", "paper")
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

    name: str = "box"  # box | insertion | slide | stack_banana | lift | place_cradle
    max_steps: int = 400  # episode cap (truncation)
    steps_after_success: int = 20  # steps kept after the episode is solved, then terminated
    success_hold: int = 5  # consecutive success steps that make the episode solved
    tgr_t0: int = 150  # this task's default reward.t0 for tgr and tgr_i (step mode)

    def __post_init__(self) -> None:
        _check_choice("task.name", self.name, tuple(TASKS))
        _check_positive("task.max_steps", self.max_steps)
        _check_positive("task.steps_after_success", self.steps_after_success, 0)
        _check_positive("task.success_hold", self.success_hold)
        _check_positive("task.tgr_t0", self.tgr_t0, 0)


@dataclass
class ObsConfig:
    """``obs``: what the env emits, and what the reward net and the policy read."""

    env: str = "pixels"  # what the env emits: pixels | features | both
    reward: str = "pixels"  # what the reward net reads: pixels | features
    policy: str = "pixels"  # what the policy and critic read: pixels | features
    image_size: int = 64  # camera height and width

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

    name: str = "cpu"  # tiny | quick | cpu | paper
    demo_episodes: int = 10  # srl-demo: expert episodes
    episodes: int = 1000  # dataset size
    workers: int = 2  # generation worker processes
    train_steps: int = 20000  # srl-train: gradient updates
    train_batch: int = 256  # srl-train: transitions per update
    train_eval_every: int = 5000  # srl-train: updates between evaluations (0: final only)
    train_eval_episodes: int = 20  # srl-train: env episodes per evaluation
    train_checkpoint_every: int = 1000  # srl-train: updates between checkpoints
    train_compile: bool = False  # srl-train: torch.compile the loss (train.compile's default)
    reward_steps: int = 3000  # srl-reward: gradient steps per reward model (at most)
    reward_batch: int = 256  # srl-reward: rows per step
    # srl-reward with pixel reward nets (null: reward_steps / reward_batch): a conv net
    # costs ~100x a feature MLP per row, so CPU scales train it on less.
    reward_pixel_steps: Optional[int] = None  # noqa: UP045
    reward_pixel_batch: Optional[int] = None  # noqa: UP045

    def __post_init__(self) -> None:
        _check_choice("scale.name", self.name, SCALES)
        for key in ("train_steps", "train_batch", "train_eval_episodes", "train_checkpoint_every"):
            _check_positive(f"scale.{key}", getattr(self, key))
        _check_positive("scale.train_eval_every", self.train_eval_every, 0)
        _check_positive("scale.demo_episodes", self.demo_episodes)
        _check_positive("scale.episodes", self.episodes)
        _check_positive("scale.workers", self.workers)
        _check_positive("scale.reward_steps", self.reward_steps)
        _check_positive("scale.reward_batch", self.reward_batch)
        for key in ("reward_pixel_steps", "reward_pixel_batch"):
            if getattr(self, key) is not None:
                _check_positive(f"scale.{key}", getattr(self, key))

    def reward_budget(self, obs: str) -> tuple[int, int]:
        """``(steps, batch)`` of srl-reward's training for a reward net reading ``obs``."""
        if obs == "pixels":
            return (
                self.reward_steps if self.reward_pixel_steps is None else self.reward_pixel_steps,
                self.reward_batch if self.reward_pixel_batch is None else self.reward_pixel_batch,
            )
        return self.reward_steps, self.reward_batch


@dataclass
class GenerateRunConfig:
    """``generate``: how ``srl-generate`` runs its workers and writes (never what they log)."""

    backend: str = "local"  # local (worker processes here) | ray (TorchRL's RayCollector)
    frames_per_batch: int = 200  # steps per collector batch
    shard_steps: int = 20000  # steps per shard file on disk
    ray: dict = field(default_factory=dict)  # backend=ray: ray.init and actor options

    def __post_init__(self) -> None:
        _check_choice("generate.backend", self.backend, BACKENDS)
        _check_positive("generate.frames_per_batch", self.frames_per_batch)
        _check_positive("generate.shard_steps", self.shard_steps)


AGENTS = ("crr", "bc", "d4pg")
LR_SCHEDULES = ("constant", "cosine")


@dataclass
class AgentConfig:
    """``agent``: the offline learner (:mod:`srl.objectives`), its nets, optimiser and policy.

    CRR's options (``weight`` .. ``encoder_update``) are :class:`srl.objectives.CRRConfig`'s;
    D4PG reads the critic and ensemble ones; BC only the actor's and the optimiser's.
    """

    name: str = "crr"  # crr | bc | d4pg
    weight: str = "exp"  # CRR's f: exp | binary | bc
    advantage: str = "mean"  # mean | max
    advantage_q: str = "critic"  # A's first term: critic (Q(s, a)) | return (logged return-to-go)
    beta: float = 1.0
    max_weight: float = 20.0
    num_action_samples: int = 4
    num_qvalue_nets: int = 1
    target_ensemble: str = "min"  # min | mean
    encoder_update: str = "critic"  # critic | actor | both
    return_weight: float = 0.0  # share of the logged return-to-go in the critic target (0: TD)
    critic: str = "scalar"  # scalar (MSE) | categorical (C51)
    num_atoms: int = 51  # categorical critic: atoms of the support
    v_min: float = 0.0  # categorical critic: lowest atom
    v_max: float = 25.0  # categorical critic: highest atom
    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])  # actor and critic MLPs
    # None: tanh-Gaussian with learned σ; a float: fixed-σ Gaussian (BC with it is MSE)
    actor_std: Optional[float] = None  # noqa: UP045
    hand_frame: bool = True  # features: append the object terms in the hand's frame
    pixel_precision: str = "fp32"  # pixels: the conv trunk's arithmetic, fp32 | bf16 (autocast)
    lr: float = 3e-4  # Adam's learning rate
    lr_schedule: str = "constant"  # constant | cosine (to 0 over train.steps)
    clip_norm: Optional[float] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    target_update: str = "soft"  # soft | hard
    tau: float = 0.005  # soft target update rate
    hard_interval: int = 100  # hard updates: copy every hard_interval + 1 updates
    policy: str = "actor"  # what acts in evaluation: actor (its mode) | cwp
    cwp_samples: int = 4  # policy=cwp: actor samples ranked by Q

    @property
    def reads_reward(self) -> bool:
        """Whether training reads ``("next", "reward")`` (BC does not: it needs no relabelling)."""
        return self.name != "bc"

    def __post_init__(self) -> None:
        choices = {
            "name": AGENTS,
            "weight": ("exp", "binary", "bc"),
            "advantage": ("mean", "max"),
            "advantage_q": ("critic", "return"),
            "target_ensemble": ("min", "mean"),
            "encoder_update": ("critic", "actor", "both"),
            "critic": ("scalar", "categorical"),
            "target_update": ("soft", "hard"),
            "policy": ("actor", "cwp"),
            "lr_schedule": LR_SCHEDULES,
            "pixel_precision": get_args(ConvPrecision),
        }
        for key, allowed in choices.items():
            _check_choice(f"agent.{key}", getattr(self, key), allowed)
        for key in ("num_action_samples", "num_qvalue_nets", "num_atoms", "hard_interval"):
            _check_positive(f"agent.{key}", getattr(self, key))
        _check_positive("agent.cwp_samples", self.cwp_samples)
        if not 0.0 <= self.return_weight <= 1.0:
            raise ValueError(f"agent.return_weight must be in [0, 1], got {self.return_weight}.")
        if self.actor_std is not None and not self.actor_std > 0:
            raise ValueError(f"agent.actor_std must be > 0 or null, got {self.actor_std}.")
        for key in ("beta", "max_weight", "lr", "tau"):
            if not getattr(self, key) > 0:
                raise ValueError(f"agent.{key} must be > 0, got {getattr(self, key)}.")
        if not self.v_min < self.v_max:
            raise ValueError(f"agent.v_min must be < agent.v_max, got {self.v_min}, {self.v_max}.")
        if self.policy == "cwp" and self.name != "crr":
            raise ValueError(f"agent.policy='cwp' needs agent.name='crr', got {self.name!r}.")


SCHEMAS = {
    "agent": AgentConfig,
    "generate": GenerateRunConfig,
    "task": TaskConfig,
    "obs": ObsConfig,
    "scale": ScaleConfig,
    "reward": RewardConfig,
    "supervision": SupervisionConfig,
    "pipeline": PipelineConfig,
}


def register_schemas() -> None:
    """Stores each group's schema as ``<group>/schema`` in Hydra's ConfigStore."""
    store = ConfigStore.instance()
    for group, node in SCHEMAS.items():
        store.store(group=group, name="schema", node=node)


def validate(cfg: DictConfig) -> dict:
    """Instantiates every group's schema, running its checks; returns the objects."""
    return {group: OmegaConf.to_object(cfg[group]) for group in SCHEMAS if group in cfg}


def env_kwargs(task: TaskConfig, obs: ObsConfig) -> dict:
    """The keyword arguments of :func:`srl.envs.make_env` (after the task's name) that the
    ``task`` and ``obs`` groups fix: what the env emits and when its episodes end."""
    return dict(
        obs=obs.env, image_size=obs.image_size, max_steps=task.max_steps,
        steps_after_success=task.steps_after_success, success_hold=task.success_hold,
    )  # fmt: skip


register_schemas()
