"""Schemas of the groups that say where and how big: ``task``, ``obs``, ``scale``,
``generate`` and ``data``, and the top-level keys every stage shares."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Optional

from srl.config.choices import check_choice, check_positive, choice
from srl.envs.jaco_env import OBS_TYPES
from srl.envs.tasks import TASKS
from srl.nets.precision import PRECISION_CHOICES

__all__ = [
    "Backend",
    "DataConfig",
    "EnvObs",
    "GenerateRunConfig",
    "NetInput",
    "ObsConfig",
    "PolicyInput",
    "Precision",
    "RootConfig",
    "ScaleConfig",
    "ScaleName",
    "TaskConfig",
]

#: What the env emits.
EnvObs = choice("EnvObs", OBS_TYPES)
#: What a reward net or a policy reads.
NetInput = choice("NetInput", ("pixels", "features"))
#: What a policy reads: a net input, or ``embedding``: a frozen pixel encoder's cached
#: embedding of the cameras (``obs.encoder``), with ``proprio``.
PolicyInput = choice("PolicyInput", ("pixels", "features", "embedding"))
ScaleName = choice("ScaleName", ("tiny", "quick", "cpu", "paper"))
#: The arithmetic of the agent's nets (:mod:`srl.nets.precision`); ``auto``: bfloat16 where
#: the device runs it natively, else float32 (:func:`~srl.nets.precision.resolve_precision`).
Precision = choice("Precision", PRECISION_CHOICES)
#: Where ``srl-generate``'s workers run: processes here, or TorchRL's Ray collector.
Backend = choice("Backend", ("local", "ray"))

_DATASET_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._=+-]*")


@dataclass
class TaskConfig:
    """``task``: which task, and when its episodes end (see :mod:`srl.envs.success`).

    ``name`` is checked against :data:`srl.envs.tasks.TASKS` when validated (not an enum:
    a project may register tasks of its own, ``docs/envs.md``).
    """

    name: str = "box"  # box | insertion | slide | stack_banana | lift | place_cradle
    max_steps: int = 400  # episode cap (truncation)
    steps_after_success: int = 20  # steps kept after the episode is solved, then terminated
    success_hold: int = 5  # consecutive success steps that make the episode solved
    tgr_t0: int = 150  # this task's TGR t0: the default of reward.t0 for tgr and tgr_i

    def __post_init__(self) -> None:
        check_choice("task.name", self.name, tuple(TASKS))
        check_positive("task.max_steps", self.max_steps)
        check_positive("task.steps_after_success", self.steps_after_success, 0)
        check_positive("task.success_hold", self.success_hold)
        check_positive("task.tgr_t0", self.tgr_t0, 0)


@dataclass
class ObsConfig:
    """``obs``: what the env emits, and what the reward net and the policy read."""

    env: EnvObs = EnvObs.pixels  # what the env emits: pixels | features | both
    reward: NetInput = NetInput.pixels  # what the reward net reads
    policy: PolicyInput = PolicyInput.pixels  # what the policy and critic read
    image_size: int = 64  # camera height and width
    # policy=embedding: the frozen pixel encoder, an srl-reward run's reward_model.pt
    # (obs.reward=pixels), an srl-encoder run's encoder.pt, or the folder of either; its
    # embeddings are cached beside the dataset
    encoder: Optional[str] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    # how many steps the policy and critic read: the current observation and the
    # policy_frames - 1 before it in the episode, concatenated (CatFrames; features or
    # embedding policies)
    policy_frames: int = 1

    def __post_init__(self) -> None:
        for key in ("reward", "policy"):
            value = getattr(self, key)
            needs = "pixels" if value == "embedding" else value
            if self.env not in (needs, "both"):
                shown = "" if needs == value else f" ({needs})"
                raise ValueError(
                    f"obs.{key}={str(value)!r} needs the env to emit it{shown}, but "
                    f"obs.env={str(self.env)!r}; use obs.env=both."
                )
        if self.policy == "embedding" and not self.encoder:
            raise ValueError(
                "obs.policy='embedding' needs obs.encoder: the reward_model.pt of an "
                "srl-reward run with obs.reward=pixels, e.g. obs.encoder=runs/srl-reward/"
                "<run>/reward=tgr_i,supervision=episode,budget=1/reward_model.pt, or the "
                "encoder.pt of an srl-encoder run (label-free keypoints)."
            )
        check_positive("obs.image_size", self.image_size)
        check_positive("obs.policy_frames", self.policy_frames)
        if self.policy_frames > 1 and self.policy == "pixels":
            raise ValueError(
                f"obs.policy_frames={self.policy_frames} reads earlier steps of a vector "
                "input: obs.policy=features or embedding (a pixel policy reads one frame)."
            )


@dataclass
class ScaleConfig:
    """``scale``: how big every stage is."""

    name: ScaleName = ScaleName.cpu
    demo_episodes: int = 10  # srl-demo: expert episodes
    episodes: int = 1000  # dataset size
    workers: int = 2  # generation worker processes
    train_steps: int = 20000  # srl-train: gradient updates
    train_batch: int = 256  # srl-train: transitions per update
    train_eval_every: int = 5000  # srl-train: updates between evaluations (0: final only)
    train_eval_episodes: int = 20  # srl-train: env episodes per evaluation
    train_checkpoint_every: int = 1000  # srl-train: updates between checkpoints
    train_compile: bool = False  # srl-train: torch.compile the whole update (train.compile)
    train_precision: Precision = Precision.fp32  # srl-train: fp32 | bf16 | auto (train.precision)
    reward_steps: int = 3000  # srl-reward: gradient steps per reward model (at most)
    reward_batch: int = 256  # srl-reward: rows per step
    # srl-reward with pixel reward nets (null: reward_steps / reward_batch): a conv net
    # costs ~100x a feature MLP per row, so CPU scales train it on less.
    reward_pixel_steps: Optional[int] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    reward_pixel_batch: Optional[int] = None  # noqa: UP045
    # the pixel reward nets' conv arithmetic (reward.pixel_precision): fp32 | bf16 | auto
    reward_pixel_precision: Precision = Precision.fp32
    # How much the simulated annotators give (the supervision group reads these; the
    # paper's from a 4000-episode D; a smaller D needs more to approach its counts).
    episode_probability: float = (
        0.0625  # D_E: draw probability of a successful episode (paper: 1/16)
    )
    timestep_probability: float = 0.0078125  # D_0: the same at timestep level (paper: 1/128)
    validation_fraction: float = 0.025  # V: the share of D annotated per step (paper: about 2.5%)
    # srl-pipeline: each policy's reported figure, its final weights on this many episodes
    # of pipeline.report_seed (0: the last training evaluation is the figure).
    report_episodes: int = 0

    def __post_init__(self) -> None:
        for key in ("episode_probability", "timestep_probability"):
            if not 0.0 < getattr(self, key) <= 1.0:
                raise ValueError(f"scale.{key} must lie in (0, 1], got {getattr(self, key)}.")
        if not 0.0 < self.validation_fraction < 1.0:
            raise ValueError(
                f"scale.validation_fraction must lie in (0, 1), got {self.validation_fraction}."
            )
        for key in ("train_steps", "train_batch", "train_eval_episodes", "train_checkpoint_every"):
            check_positive(f"scale.{key}", getattr(self, key))
        check_positive("scale.train_eval_every", self.train_eval_every, 0)
        check_positive("scale.report_episodes", self.report_episodes, 0)
        for key in ("demo_episodes", "episodes", "workers", "reward_steps", "reward_batch"):
            check_positive(f"scale.{key}", getattr(self, key))
        for key in ("reward_pixel_steps", "reward_pixel_batch"):
            if getattr(self, key) is not None:
                check_positive(f"scale.{key}", getattr(self, key))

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

    backend: Backend = Backend.local  # local (worker processes here) | ray (TorchRL's RayCollector)
    frames_per_batch: int = 200  # steps per collector batch
    shard_steps: int = 20000  # steps per shard file on disk
    ray: dict = field(default_factory=dict)  # backend=ray: ray.init and actor options
    # workers pinned to portable arithmetic (srl.data.portable): the same bytes on any
    # x86-64 CPU with AVX2; false: this CPU's own kernels
    portable: bool = True

    def __post_init__(self) -> None:
        check_positive("generate.frames_per_batch", self.frames_per_batch)
        check_positive("generate.shard_steps", self.shard_steps)


@dataclass
class DataConfig:
    """``data``: where datasets live and which one a run reads or writes.

    Attributes:
        root: the folder of datasets.
        seed: the generator's seed (``${seed}`` by default; pin it, ``data.seed=0``, to
            share one dataset across seeds).
        name: the dataset's folder under ``root``: one path component, no ``..``.
        verify: srl-train and srl-reward check every file of the dataset they read
            against the manifest's sha256 (about a second per GB per core); ``false``
            skips it (file sizes and entries are checked regardless).
    """

    root: str = "data"
    seed: int = 0
    name: str = "dataset"
    verify: bool = True  # check the dataset's files against their sha256 when a job opens it

    def __post_init__(self) -> None:
        check_positive("data.seed", self.seed, 0)
        if not _DATASET_NAME.fullmatch(self.name) or ".." in self.name:
            raise ValueError(
                f"data.name={self.name!r} must be one folder name (letters, digits and "
                "'._=+-', no path separator, no '..'); data.root says where it lives."
            )


@dataclass
class RootConfig:
    """The top-level keys every stage shares."""

    seed: int = 0  # every random draw: data, annotations, training, evaluation
    device: str = "cpu"  # torch device for training and relabelling
    gamma: float = 0.99  # discount of the critic and of returns-to-go
    resume: bool = False  # srl-train: continue from the run directory's last checkpoint

    def __post_init__(self) -> None:
        check_positive("seed", self.seed, 0)
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma}.")
