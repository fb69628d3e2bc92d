"""``make_offline_trainer``: TorchRL's ``Trainer`` on a dataset, with srl's hooks.

One shim batch per update (:class:`~srl.trainers.collector.OfflineCollector`); the hooks
sample the dataset, step the targets, evaluate, checkpoint and refuse NaN losses
(:mod:`srl.trainers.hooks`). ``resume=True`` restores the last checkpoint, after which a
CPU run with a fixed seed ends with the same weights as one never interrupted.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import pickle
import sys
from collections import defaultdict, deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional, get_args

import torch
from torchrl.envs import EnvBase
from torchrl.trainers import Trainer
from tqdm import tqdm

from srl.data import TrajectoryDataset
from srl.nets.precision import PRECISION_CHOICES, PrecisionChoice
from srl.optim import adam
from srl.trainers.agents import Agent
from srl.trainers.collector import OfflineCollector
from srl.trainers.hooks import (
    Checkpoint,
    Evaluation,
    LRSchedule,
    RNGState,
    SampleBatch,
    TargetUpdate,
    UpdateStepper,
)
from srl.trainers.update import UpdateStep

log = logging.getLogger(__name__)

Logger = Literal["csv", "tensorboard", "wandb", "none"]
LOGGERS: tuple[str, ...] = get_args(Logger)
WANDB_MODES = ("offline", "online", "disabled")
#: the pip extra and the module each optional logger needs
LOGGER_EXTRAS = {"tensorboard": "tensorboard", "wandb": "wandb"}
#: seconds between redraws of the progress bar when stderr is not a terminal (a log file)
BAR_INTERVAL_NOT_A_TTY = 60.0
#: logged values the trainer keeps per key (TorchRL keeps them all; see make_offline_trainer)
LOG_HISTORY = 100


class DatasetNotReadyError(ValueError):
    """The dataset cannot train this agent: no rewards yet, actions of the wrong size, or
    made for another task or observation set."""


class ResumeError(ValueError):
    """``resume=true`` cannot continue this run: its checkpoint is unreadable or was made
    by another configuration."""


class RefusedCheckpointError(ResumeError, pickle.UnpicklingError):
    """A checkpoint that holds more than tensors, plain types and RNG states: not loaded."""


@dataclass
class TrainConfig:
    """``train``: what ``srl-train`` runs (the ``agent`` group says what learns).

    Attributes:
        dataset: a dataset directory whose ``("next", "reward")`` is relabelled.
        episodes: optional JSON file with a list of episode ids to train on (BC on D_E).
        steps: gradient updates.
        batch: transitions per update.
        eval_every: updates between evaluations; 0 evaluates only at the end.
        eval_episodes: env episodes per evaluation.
        eval_seed: the evaluation env's seed (the same start states every time).
        checkpoint_every: updates between checkpoints (and one at the end).
        gt_dir: with ``reward=gt``, where the ground-truth copy of ``dataset`` is written
            (default ``None``: ``<dataset's parent>/relabelled/<name>-gt``; set it when the
            dataset's folder is read-only).
        logger: ``csv`` | ``tensorboard`` (``pip install -e ".[tensorboard]"``) | ``wandb``
            (``pip install -e ".[wandb]"``) | ``none``.
        wandb_project: the W&B project (``None``: W&B's default, ``uncategorized``).
        wandb_mode: ``offline`` (written under the run directory, ``wandb sync`` later) |
            ``online`` | ``disabled``.
        log_every: updates between logged losses.
        progress: show a tqdm bar (redrawn once a minute when stderr is not a terminal).
        threads: ``torch.set_num_threads``.
        compile: ``torch.compile`` the whole update (:class:`~srl.trainers.update.UpdateStep`:
            losses and backward as one compiled region, the optimiser and target step as
            another).
        precision: the arithmetic of every net of the agent (encoder, actor, critic):
            ``fp32``, or ``bf16`` autocast with float32 weights, optimiser and losses
            (:mod:`srl.nets.precision`), or ``auto``: ``bf16`` where the device runs it
            natively (AMX, AVX512-BF16, a CUDA GPU), else ``fp32``
            (:func:`~srl.nets.precision.resolve_precision`); the policy acts in it too.
    """

    dataset: str = ""
    episodes: Optional[str] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    steps: int = 20000
    batch: int = 256
    eval_every: int = 5000
    eval_episodes: int = 20
    eval_seed: int = 1000
    checkpoint_every: int = 1000
    # reward=gt: the ground-truth copy's folder (null: beside the dataset, in relabelled/)
    gt_dir: Optional[str] = None  # noqa: UP045
    logger: Logger = "csv"
    wandb_project: Optional[str] = None  # noqa: UP045  (train.logger=wandb: the W&B project)
    wandb_mode: str = "offline"  # train.logger=wandb: offline | online | disabled
    log_every: int = 100
    progress: bool = True
    threads: int = 1
    compile: bool = False
    precision: PrecisionChoice = "fp32"

    def __post_init__(self) -> None:
        if self.logger not in LOGGERS:
            raise ValueError(
                f"train.logger={self.logger!r} is not allowed; choose one of: {', '.join(LOGGERS)}."
            )
        if self.wandb_mode not in WANDB_MODES:
            raise ValueError(
                f"train.wandb_mode={self.wandb_mode!r} is not allowed; choose one of: "
                f"{', '.join(WANDB_MODES)}."
            )
        for key in ("steps", "batch", "eval_episodes", "checkpoint_every", "log_every", "threads"):
            if getattr(self, key) < 1:
                raise ValueError(f"train.{key} must be >= 1, got {getattr(self, key)}.")
        if self.eval_every < 0:
            raise ValueError(f"train.eval_every must be >= 0, got {self.eval_every}.")
        if self.precision not in PRECISION_CHOICES:
            raise ValueError(
                f"train.precision must be one of {PRECISION_CHOICES}, got {self.precision!r}."
            )


def check_dataset(
    dataset: TrajectoryDataset,
    *,
    action_dim: int,
    observation_shapes: dict | None = None,
    needs_reward: bool = True,
    task: str | None = None,
    obs: str | None = None,
) -> None:
    """Fails before training if the dataset was made for another ``task`` or ``obs`` (what
    the env emits) than the run's, has no usable reward (when ``needs_reward``: BC reads
    none), or actions or observations of other sizes than the env's (``observation_shapes``:
    key -> shape). Tasks of one feature size (lift, slide, place_cradle) differ only there.

    Raises:
        DatasetNotReadyError: naming the dataset and what to do.
    """
    manifest = dataset.manifest
    made = {"task": manifest.task, "obs": manifest.obs}
    run = {"task": task, "obs": obs}
    differ = [key for key in made if run[key] is not None and run[key] != made[key]]
    if differ:
        raise DatasetNotReadyError(
            f"{dataset.root} was made with "
            + ", ".join(f"{key}={made[key]}" for key in differ)
            + " but this run has "
            + ", ".join(f"{key}={run[key]}" for key in differ)
            + ": pass "
            + " ".join(f"{key}={made[key]}" for key in differ)
            + f", or a dataset made with {' '.join(f'{key}={run[key]}' for key in differ)}."
        )
    keys = manifest.keys["steps"]
    if needs_reward and "next.reward" not in keys:
        raise DatasetNotReadyError(
            f"{dataset.root}: no ('next', 'reward') key: dataset not relabelled; relabel it "
            "(srl-reward, or reward=gt) and pass the relabelled copy as train.dataset."
        )
    if needs_reward and not bool(dataset.storage[:].get(("next", "reward")).any()):
        raise DatasetNotReadyError(
            f"{dataset.root}: ('next', 'reward') is all zeros: dataset not relabelled; relabel "
            "it (srl-reward, or reward=gt) and pass the relabelled copy as train.dataset."
        )
    data_dim = keys["action"].shape[-1]
    if data_dim != action_dim:
        raise DatasetNotReadyError(
            f"{dataset.root}: actions have {data_dim} dimensions but the env's have "
            f"{action_dim}: was the dataset made for another task?"
        )
    for key, shape in (observation_shapes or {}).items():
        if key in keys and tuple(keys[key].shape) != tuple(shape):
            raise DatasetNotReadyError(
                f"{dataset.root}: {key!r} has shape {tuple(keys[key].shape)} but the env emits "
                f"{tuple(shape)}: the dataset was made by another version of the env."
            )


def make_logger(kind: str, run_dir: Path, *, project: str | None = None, mode: str = "offline"):
    """A TorchRL logger writing under ``run_dir``; ``None`` for ``"none"``.

    Args:
        kind: one of :data:`LOGGERS`.
        run_dir: the run's folder.
        project: ``wandb``'s project.
        mode: ``wandb``'s mode, one of :data:`WANDB_MODES`.

    Raises:
        ValueError: ``tensorboard`` or ``wandb`` without its package, naming the extra.
    """
    if kind == "none":
        return None
    if kind == "csv":
        from torchrl.record.loggers import CSVLogger

        return CSVLogger(exp_name="logs", log_dir=str(run_dir))
    module = LOGGER_EXTRAS[kind]
    if importlib.util.find_spec(module) is None:
        raise ValueError(
            f"train.logger={kind} needs the {module} package, which is not installed: "
            f'pip install -e ".[{kind}]" (or pip install {module}), or use train.logger=csv.'
        )
    if kind == "tensorboard":
        from torchrl.record.loggers import TensorboardLogger

        return TensorboardLogger(exp_name="logs", log_dir=str(run_dir))
    from torchrl.record.loggers import WandbLogger

    return WandbLogger(
        exp_name="srl", save_dir=str(run_dir), project=project, offline=mode == "offline",
        mode=mode,
    )  # fmt: skip


class ProgressBar:
    """A tqdm bar over the updates (``setup`` to ``shutdown``), with the last evaluation's
    success rate. On a terminal it redraws as tqdm does; otherwise (a cluster's log file)
    once every :data:`BAR_INTERVAL_NOT_A_TTY` seconds, not on every update.

    Args:
        total: the run's updates.
        file: where the bar goes (default ``sys.stderr``).
    """

    def __init__(self, total: int, *, file=None) -> None:
        self.total, self.file = total, file
        self.bar: tqdm | None = None
        self._trainer: Trainer | None = None

    def setup(self) -> None:
        file = self.file if self.file is not None else sys.stderr
        terminal = bool(getattr(file, "isatty", lambda: False)())
        self.bar = tqdm(
            total=self.total, initial=self._trainer._optim_count, file=file, unit="update",
            mininterval=0.1 if terminal else BAR_INTERVAL_NOT_A_TTY, dynamic_ncols=terminal,
        )  # fmt: skip

    def __call__(self) -> None:
        trainer = self._trainer
        self.bar.update(trainer._optim_count - self.bar.n)
        evaluation = getattr(trainer, "evaluation", None)
        if evaluation is not None and evaluation.history:
            self.bar.set_postfix(success=evaluation.history[-1]["success_rate"], refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

    def register(self, trainer: Trainer) -> None:
        self._trainer = trainer
        trainer.register_op("setup", self.setup)
        trainer.register_op("post_steps", self)
        trainer.register_op("shutdown", self.close)


def make_offline_trainer(
    cfg: TrainConfig,
    *,
    agent: Agent,
    dataset: TrajectoryDataset,
    make_eval_env: Callable[[], EnvBase] | None,
    run_dir: str | Path,
    lr: float,
    lr_schedule: str = "constant",
    clip_norm: float | None = None,
    resume: bool = False,
    batch_transform: Callable | None = None,
    device: str | torch.device = "cpu",
) -> Trainer:
    """A TorchRL ``Trainer`` that trains ``agent`` on ``dataset`` for ``cfg.steps`` updates.

    Hooks, in the order they run each update: dataset sample (``process_optim_batch``),
    the whole update (:class:`~srl.trainers.update.UpdateStep`: losses, backward, the
    NaN check, clip, optimiser and target step; compiled with ``cfg.compile``), the lr
    schedule (``post_optim``), evaluation every
    ``cfg.eval_every`` updates and at the end (``post_steps``), checkpoint every
    ``cfg.checkpoint_every`` updates and at the end (``post_steps``, after evaluation,
    so the checkpoint holds its history). Losses are logged every ``cfg.log_every``
    updates through the TorchRL logger ``cfg.logger``; evaluation to
    ``<run_dir>/eval.jsonl`` too.

    Args:
        cfg: the ``train`` config.
        agent: from :func:`~srl.trainers.agents.make_agent`.
        dataset: its ``batch_size`` is the batch; rewards already relabelled.
        make_eval_env: builds the evaluation env; ``None`` skips evaluation.
        run_dir: where logs and ``checkpoints/last.pt`` go.
        lr: Adam's learning rate, shared by all parameters.
        lr_schedule: ``constant`` or ``cosine`` (to 0 over ``cfg.steps``;
            :class:`~srl.trainers.hooks.LRSchedule`).
        clip_norm: optional global gradient-norm clip.
        resume: restore ``<run_dir>/checkpoints/last.pt`` if it exists.
        batch_transform: optional ``batch -> batch`` applied to every sample after its
            ``"index"`` is set (e.g. :class:`~srl.trainers.hooks.ReturnToGo`).
        device: where batches go; the agent's loss module must already be there. The
            evaluation env stays on the CPU (its rollouts cast to the policy's device).

    Returns:
        The trainer; call ``.train()``. ``trainer.evaluation`` (or ``None``) holds the
        evaluation history, ``trainer.checkpoint`` the checkpoint hook, ``trainer.dataset``
        the dataset it samples.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    optimizer = adam(agent.loss.parameters(), lr=lr)
    update = UpdateStep(
        agent.loss, optimizer, updater=agent.updater, clip_norm=clip_norm, compile=cfg.compile
    )
    trainer = Trainer(
        collector=OfflineCollector(cfg.steps),
        total_frames=cfg.steps,
        frame_skip=1,
        optim_steps_per_batch=1,
        loss_module=agent.loss,
        optimizer=optimizer,
        optimization_stepper=UpdateStepper(update),
        logger=make_logger(cfg.logger, run_dir, project=cfg.wandb_project, mode=cfg.wandb_mode),
        progress_bar=False,  # TorchRL's bar redraws on every update: ProgressBar throttles
        log_interval=cfg.log_every - 1,
    )
    # TorchRL 0.14's Trainer appends every logged value (0-d tensors, ~8 per update) to
    # an unbounded ``_log_dict``; over tens of thousands of updates the heap grows by
    # ~270 kB per CRR update (7 GB after 26k updates here), far beyond the tensors' own
    # size. Keeping the recent values only (what its hooks read) holds memory flat.
    trainer._log_dict = defaultdict(lambda: deque(maxlen=LOG_HISTORY))
    SampleBatch(dataset, transform=batch_transform, device=device).register(trainer)
    if agent.updater is not None:  # stepped by the update; its counter checkpointed here
        TargetUpdate(agent.updater).register(trainer, step=False)
    schedule = LRSchedule.make(lr_schedule, optimizer, cfg.steps)
    if schedule is not None:
        schedule.register(trainer)
    RNGState().register(trainer)
    trainer.dataset = dataset
    trainer.evaluation = None
    if make_eval_env is not None:
        every = cfg.eval_every if cfg.eval_every > 0 else cfg.steps
        trainer.evaluation = Evaluation(
            agent.policy,
            make_eval_env,
            every=every,
            episodes=cfg.eval_episodes,
            path=run_dir / "eval.jsonl",
            on_result=lambda step, _: torch.save(
                agent.loss.state_dict(), run_dir / "checkpoints" / f"eval_step_{step}.pt"
            ),
        )
        trainer.evaluation.register(trainer)
    trainer.checkpoint = Checkpoint(run_dir / "checkpoints", every=cfg.checkpoint_every)
    trainer.checkpoint.register(trainer)
    (run_dir / "checkpoints").mkdir(exist_ok=True)
    if resume:
        if trainer.checkpoint.path.exists():
            step = resume_from(trainer, trainer.checkpoint.path)
            log.info("resumed from %s at step %d", trainer.checkpoint.path, step)
        else:
            log.warning(
                "resume=true but %s does not exist: starting afresh", trainer.checkpoint.path
            )
    if cfg.progress:
        ProgressBar(cfg.steps).register(trainer)
    return trainer


def resume_from(trainer: Trainer, path: Path) -> int:
    """:meth:`Checkpoint.load` with its failures as :class:`ResumeError` naming the file.

    Raises:
        ResumeError: the file is damaged (e.g. truncated by a full disk or a kill during a
            copy) or refused, or its tensors do not fit this run's model.
    """
    try:
        return Checkpoint.load(trainer, path)
    except pickle.UnpicklingError as error:
        raise RefusedCheckpointError(str(error)) from None
    except (RuntimeError, ValueError, EOFError, KeyError, OSError) as error:
        text = str(error).strip()
        reason = text.splitlines()[0] if text else type(error).__name__
        unreadable = isinstance(error, EOFError | OSError | KeyError) or any(
            marker in text for marker in ("PytorchStreamReader", "zip archive", "EOF")
        )
        if unreadable:
            raise ResumeError(
                f"{path} cannot be read as a checkpoint ({type(error).__name__}: {reason}); "
                "it may be truncated or damaged: delete it (the run starts afresh) or "
                "restore it from a copy, then run again."
            ) from None
        raise ResumeError(
            f"{path} was saved by a model of another shape than this run's ({reason[:200]}): "
            "resume with the run's own config (its config.yaml), or run without "
            "resume=true in a new run directory."
        ) from None


def write_summary(trainer: Trainer, path: str | Path, **extra) -> dict:
    """Writes the run's evaluation history and final result as JSON; returns it."""
    history = trainer.evaluation.history if trainer.evaluation is not None else []
    summary = {"steps": trainer._optim_count, "evaluations": history, **extra}
    if history:
        summary["final_success_rate"] = history[-1]["success_rate"]
        summary["best_success_rate"] = max(h["success_rate"] for h in history)
    Path(path).write_text(json.dumps(summary, indent=1))
    return summary
