"""The train job: offline RL (CRR, BC or D4PG) on a relabelled dataset, evaluated in the env.

:func:`build` turns a composed config into the dataset, the agent and TorchRL's
``Trainer`` (nothing trained); :func:`run_train` trains and writes the run directory:
``logs/``, ``eval.jsonl``, ``checkpoints/last.pt``, ``final.pt`` and ``summary.json``.
With ``reward=gt`` (and an agent that reads rewards) the dataset is relabelled with the
ground truth first, once, into ``<dataset's parent>/relabelled/<name>-gt`` or
``train.gt_dir`` (CRR-GT, the paper's upper bound). With ``obs.policy=embedding`` the batches
read the training dataset's cache of ``obs.encoder``'s embeddings, computed once when it is
missing (:func:`srl.jobs.embeddings.embedding_cache`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import time
from collections.abc import Sequence
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict.utils import unravel_key
from torchrl.envs import CatFrames, Compose, EnvBase, Transform, TransformedEnv
from tqdm.contrib.logging import logging_redirect_tqdm

from srl.config import SCHEMAS, differences, env_kwargs, flatten, resolve_defaults, validate
from srl.data import TrajectoryDataset
from srl.data.embeddings import EmbeddedDataset
from srl.envs import (
    FEATURES_KEY,
    HAND_FRAME_KEY,
    PIXEL_EMBEDDING_KEY,
    PROPRIO_KEY,
    FrozenEmbedding,
    HandFrame,
    make_env,
)
from srl.jobs.embeddings import embedding_cache, frozen_encoder
from srl.jobs.paths import writable_problem
from srl.nets.precision import native_bf16, resolve_precision
from srl.rewards.relabel import ground_truth_relabelled
from srl.trainers import (
    BatchTransforms,
    DatasetNotReadyError,
    FrameHistory,
    ResumeError,
    ReturnToGo,
    check_dataset,
    make_agent,
    make_offline_trainer,
    write_summary,
)

__all__ = [
    "batch_history",
    "build",
    "check_resumable",
    "episode_ids",
    "feature_normalization",
    "make_policy_env",
    "policy_keys",
    "policy_transform",
    "run_train",
    "training_dataset",
    "training_device",
]

log = logging.getLogger(__name__)

NORMALIZATION_ROWS = 50_000


def policy_transform(
    agent_cfg, obs: str, num_props: int, *, encoder: str | None = None
) -> Transform | None:
    """What turns observations into the policy encoder's inputs, on the env and the batches:
    :class:`~srl.envs.HandFrame` for a ``features`` policy with ``hand_frame``;
    :class:`~srl.envs.FrozenEmbedding` of ``encoder`` (``obs.encoder``) for an ``embedding``
    policy (whose batches read the same embedding from the dataset's cache instead); else
    ``None``."""
    if obs == "features" and agent_cfg.model.hand_frame:
        return HandFrame(num_props)
    if obs == "embedding":
        return FrozenEmbedding(frozen_encoder(encoder))
    return None


def policy_keys(agent_cfg, obs: str) -> tuple[str, ...]:
    """The vector inputs a ``features`` or ``embedding`` policy's encoder reads, in its
    order (``()`` for a pixel policy): what ``obs.policy_frames`` stacks."""
    if obs == "features":
        return (
            FEATURES_KEY,
            PROPRIO_KEY,
            *((HAND_FRAME_KEY,) if agent_cfg.model.hand_frame else ()),
        )
    if obs == "embedding":
        return (PIXEL_EMBEDDING_KEY, PROPRIO_KEY)
    return ()


def batch_history(dataset: TrajectoryDataset, agent_cfg, obs, transform: Transform | None):
    """The batch side of ``obs.policy_frames``: a :class:`~srl.trainers.FrameHistory` over
    ``dataset`` (whose rows went through ``transform``), or ``None`` for one frame."""
    if obs.policy_frames == 1:
        return None
    keys = policy_keys(agent_cfg, obs.policy)
    return FrameHistory(dataset, obs.policy_frames, keys, transform=transform)


def make_policy_env(task, obs, agent_cfg, *, seed: int | None) -> EnvBase:
    """The task's env as the agent's policy reads it: ``make_env`` with the ``task`` and
    ``obs`` schemas, in a ``TransformedEnv`` with :func:`policy_transform` if there is one,
    and with ``obs.policy_frames > 1`` TorchRL's ``CatFrames`` over :func:`policy_keys`
    (the env side of :func:`batch_history`). A ``features`` policy's env renders nothing
    (``obs="features"`` whatever ``obs.env``: rendering does not touch the physics, so its
    episodes are the ones an ``obs.env=both`` env runs, at several times the speed)."""
    kwargs = env_kwargs(task, obs)
    if obs.policy == "features":
        kwargs["obs"] = "features"
    env = make_env(task.name, seed=seed, **kwargs)
    transforms = [policy_transform(agent_cfg, obs.policy, env.num_props, encoder=obs.encoder)]
    if obs.policy_frames > 1:
        keys = list(policy_keys(agent_cfg, obs.policy))
        transforms.append(CatFrames(N=obs.policy_frames, dim=-1, in_keys=keys, padding="same"))
    transforms = [t for t in transforms if t is not None]
    if not transforms:
        return env
    return TransformedEnv(env, transforms[0] if len(transforms) == 1 else Compose(*transforms))


def feature_normalization(
    dataset: TrajectoryDataset,
    seed: int,
    *,
    keys: Sequence[str] = (FEATURES_KEY, PROPRIO_KEY),
    transform: Transform | None = None,
    frames: int = 1,
):
    """Mean and std of the feature encoder's input vector, ``cat`` of ``keys`` (after
    ``transform``, e.g. ``HandFrame``'s ``hand_frame``), over a fixed random subset of rows;
    with ``frames``, each key's over its ``frames`` steps (one step's statistics each)."""
    generator = torch.Generator().manual_seed(seed)
    rows = torch.randint(
        len(dataset), (min(NORMALIZATION_ROWS, len(dataset)),), generator=generator
    )
    data = dataset.storage.get(rows)
    if transform is not None:
        data = transform(data)
    x = torch.cat([data.get(key).repeat(1, frames) for key in keys], dim=-1)
    return x.mean(0), x.std(0)


def episode_ids(path: str, num_episodes: int | None = None) -> list[int]:
    """Episode ids from a JSON list, or from srl-reward's ``annotations.json`` (its
    ``demos``: D_E, what BC trains on); each in ``[0, num_episodes)`` when that is given.

    Raises:
        DatasetNotReadyError: a missing or unreadable file, no ids, or ids out of range,
            naming ``train.episodes`` and what to do.
    """
    try:
        loaded = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise DatasetNotReadyError(
            f"train.episodes={path}: no such file; give a JSON list of episode ids or an "
            "srl-reward run's annotations.json."
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DatasetNotReadyError(
            f"train.episodes={path}: not readable as JSON ({error}); give a JSON list of "
            "episode ids or an srl-reward run's annotations.json."
        ) from None
    if isinstance(loaded, dict):
        if "demos" not in loaded:
            raise DatasetNotReadyError(f"{path}: a dict without 'demos' (D_E); give a JSON list.")
        loaded = loaded["demos"]
    if not isinstance(loaded, list) or not all(
        isinstance(i, int) and not isinstance(i, bool) for i in loaded
    ):
        raise DatasetNotReadyError(f"train.episodes={path}: not a list of integer episode ids.")
    if not loaded:
        raise DatasetNotReadyError(f"{path}: no episode ids.")
    if num_episodes is not None:
        outside = sorted({i for i in loaded if not 0 <= i < num_episodes})
        if outside:
            shown = ", ".join(map(str, outside[:10])) + (", ..." if len(outside) > 10 else "")
            raise DatasetNotReadyError(
                f"train.episodes={path}: episode ids {shown} are outside this dataset's "
                f"[0, {num_episodes}): was the list made for another dataset? Use the "
                "annotations.json of a reward run on train.dataset's dataset."
            )
    return [int(i) for i in loaded]


def training_device(name: str) -> torch.device:
    """``device`` as a torch device; a CUDA device on a machine without one is refused."""
    try:
        device = torch.device(name)
    except RuntimeError as error:
        raise ValueError(f"device={name!r} is not a torch device ({error}).") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device={name!r}, but torch sees no CUDA device here; use device=cpu.")
    return device


def training_dataset(cfg: DictConfig) -> str:
    """``train.dataset``, or with ``reward=gt`` (and an agent that reads rewards) its
    ground-truth copy (:func:`~srl.rewards.relabel.ground_truth_relabelled`)."""
    schemas = validate(cfg)
    dataset = schemas["train"].dataset
    if schemas["reward"].method != "gt" or not schemas["agent"].reads_reward:
        return dataset
    gt_dir = schemas["train"].gt_dir
    dest = (
        Path(gt_dir) if gt_dir else Path(dataset).parent / "relabelled" / f"{Path(dataset).name}-gt"
    )
    problem = writable_problem(dest)
    if problem is not None:
        raise DatasetNotReadyError(
            f"reward=gt writes the ground-truth copy of {dataset} to {dest}, but {problem}; "
            "set train.gt_dir to a writable folder (e.g. train.gt_dir=runs/gt/<name>)."
        )
    gt = ground_truth_relabelled(dataset, dest)
    if not gt.storage.get(slice(None)).get(("next", "reward")).any():
        raise DatasetNotReadyError(
            f"reward=gt: {dataset} has no successful step, so its ground-truth "
            "reward is all zeros; generate more episodes or use a dataset with successes."
        )
    log.info("reward=gt: training on %s", gt.root)
    return str(gt.root)


def stored_keys(loss_keys: Sequence, written: dict) -> list:
    """The dataset keys a training batch needs: the loss's ``in_keys``, where a key the
    batch transforms write stands (``written``: key -> the keys its transform reads, at
    the same level, root or ``"next"``) those it reads instead.

    Examples:
        >>> stored_keys(["action", "hand_frame", ("next", "hand_frame"), "return_to_go"],
        ...             {"hand_frame": ("features", "proprio"), "return_to_go": ()})
        ['action', 'features', 'proprio', ('next', 'features'), ('next', 'proprio')]
    """
    keys = []
    for key in map(unravel_key, loss_keys):
        prefix, leaf = (key[:-1], key[-1]) if isinstance(key, tuple) else ((), key)
        if leaf in written:
            keys += [unravel_key((*prefix, read)) for read in written[leaf]]
        else:
            keys.append(key)
    return list(dict.fromkeys(keys))


def build(cfg: DictConfig, run_dir: Path, *, extra_hooks=()):
    """Validates ``cfg``, opens the data, builds the agent and the trainer (no training)."""
    schemas = validate(cfg)
    task, obs, agent_cfg, root = schemas["task"], schemas["obs"], schemas["agent"], schemas["root"]
    train_cfg = dataclasses.replace(schemas["train"], dataset=training_dataset(cfg))
    device = training_device(root.device)
    torch.set_num_threads(train_cfg.threads)
    torch.manual_seed(root.seed)

    env_options = env_kwargs(task, obs)
    probe_env = make_env(task.name, seed=train_cfg.eval_seed, **env_options)
    num_props = probe_env.num_props
    low, high = probe_env.action_spec.space.low, probe_env.action_spec.space.high
    observation_shapes = {
        key: tuple(spec.shape) for key, spec in probe_env.observation_spec.items() if spec.ndim
    }
    probe_env.close()

    sampler = None
    verify = schemas["data"].verify  # checksums read once per process: the second open is free
    plain = TrajectoryDataset(train_cfg.dataset, check_values=False, verify=verify)
    check_dataset(
        plain, action_dim=low.numel(), observation_shapes=observation_shapes,
        needs_reward=agent_cfg.reads_reward, task=task.name, obs=obs.env,
    )  # fmt: skip
    if train_cfg.episodes is not None:
        ids = episode_ids(train_cfg.episodes, plain.num_episodes)
        sampler = plain.subset_sampler(ids)  # global RNG: checkpointed
    open_dataset = TrajectoryDataset
    if obs.policy == "embedding":  # the batches read the cache, the env runs the encoder
        cache, encoder_hash = embedding_cache(plain, obs.encoder, device=device, verify=verify)
        open_dataset = functools.partial(EmbeddedDataset, cache=cache, encoder_hash=encoder_hash)
    dataset = open_dataset(
        train_cfg.dataset, batch_size=train_cfg.batch, sampler=sampler, check_values=True,
        verify=verify,
    )  # fmt: skip
    features_dim = None
    normalization = None
    proprio_dim = dataset.manifest.keys["steps"]["proprio"].shape[-1]
    transform = (
        None if obs.policy == "embedding" else policy_transform(agent_cfg, obs.policy, num_props)
    )
    if transform is not None:
        dataset.append_transform(transform)
    frames = obs.policy_frames
    if obs.policy == "features":
        features_dim = dataset.manifest.keys["steps"]["features"].shape[-1]
        keys = (FEATURES_KEY, PROPRIO_KEY, *(transform.out_keys if transform else ()))
        normalization = feature_normalization(
            plain, root.seed, keys=keys, transform=transform, frames=frames
        )
    elif obs.policy == "embedding":
        features_dim = dataset.embedding_dim
        keys = (PIXEL_EMBEDDING_KEY, PROPRIO_KEY)
        normalization = feature_normalization(dataset, root.seed, keys=keys, frames=frames)
    precision = resolve_precision(train_cfg.precision, device)
    if precision == "bf16" and not native_bf16(device):
        log.warning(
            "train.precision=bf16 on %s, which has no native bfloat16 (no AMX or AVX512-BF16): "
            "it is emulated, several times slower than fp32; train.precision=auto chooses", device,
        )  # fmt: skip
    agent = make_agent(
        agent_cfg, obs=obs.policy, action_low=low, action_high=high, gamma=root.gamma,
        features_dim=features_dim, proprio_dim=proprio_dim, num_props=num_props,
        normalization=normalization, precision=precision, frames=frames,
    )  # fmt: skip
    agent.loss.to(device)
    return_to_go = None
    if getattr(agent.loss, "needs_return_to_go", False):
        return_to_go = ReturnToGo(plain.returns_to_go(root.gamma))
    history = batch_history(dataset, agent_cfg, obs, transform)
    batch_transform = BatchTransforms(history, return_to_go) if history or return_to_go else None
    # gather only what the loss reads (a Monte-Carlo critic reads no next observation)
    written = {key: tuple(transform.in_keys) for key in transform.out_keys} if transform else {}
    if return_to_go is not None:
        written[return_to_go.key] = ()  # from the sample's "index"
    dataset.storage.sample_only(stored_keys(agent.loss.in_keys, written))
    make_eval_env = functools.partial(
        make_policy_env, task, obs, agent_cfg, seed=train_cfg.eval_seed
    )
    trainer = make_offline_trainer(
        train_cfg, agent=agent, dataset=dataset, make_eval_env=make_eval_env, run_dir=run_dir,
        lr=agent_cfg.optim.lr, lr_schedule=agent_cfg.optim.lr_schedule,
        clip_norm=agent_cfg.optim.clip_norm, resume=root.resume,
        batch_transform=batch_transform, device=device,
    )  # fmt: skip
    for stage, hook in extra_hooks:
        trainer.register_op(stage, hook)
    return trainer, agent


#: The run's own config, resolved, beside its weights (what ``srl-eval`` rebuilds from).
RUN_CONFIG = "config.yaml"


def deciding_config(cfg: DictConfig) -> dict:
    """``cfg``'s nodes that decide a run (every schema's and the top-level keys), resolved."""
    keys = [*SCHEMAS, "seed", "device", "gamma"]
    resolved = resolve_defaults(cfg)
    return {k: OmegaConf.to_container(resolved[k], resolve=True) if isinstance(resolved[k], DictConfig)
            else resolved[k] for k in keys if k in resolved}  # fmt: skip


def save_run_config(cfg: DictConfig, run_dir: Path) -> Path:
    """Writes :func:`deciding_config` to ``run_dir/config.yaml``: plain YAML, readable without
    Hydra's run."""
    path = Path(run_dir) / RUN_CONFIG
    OmegaConf.save(OmegaConf.create(deciding_config(cfg)), path)
    return path


#: Keys a resumed run may change: how it reports and how fast it runs, not what it learns.
RESUME_FREE_KEYS = frozenset(
    {"device", "data.verify"}
    | {f"train.{k}" for k in ("progress", "threads", "logger", "log_every", "compile", "precision",
                              "wandb_project", "wandb_mode")}
)  # fmt: skip
#: The parts of a run's config that decide what it learns (see :func:`check_resumable`).
RESUME_KEYS = ("agent", "task", "obs", "train", "reward.method", "seed", "gamma")
#: Options added since runs were saved, with the value every earlier run's config meant.
ADDED_OPTIONS = {("obs", "policy_frames"): 1}


def check_resumable(cfg: DictConfig, run_dir: Path) -> None:
    """With ``resume=true`` and a checkpoint in ``run_dir``, refuses a config that learns
    otherwise than the run's own ``config.yaml`` (another batch, learning rate, model...).

    Raises:
        ResumeError: naming each key that differs, with both values, and what to do.
    """
    saved_path = Path(run_dir) / RUN_CONFIG
    if not (Path(run_dir) / "checkpoints" / "last.pt").exists() or not saved_path.exists():
        return
    saved = OmegaConf.to_container(OmegaConf.load(saved_path))
    for (group, option), value in ADDED_OPTIONS.items():
        if isinstance(saved.get(group), dict):
            saved[group].setdefault(option, value)
    now = OmegaConf.to_container(OmegaConf.create(deciding_config(cfg)))

    def decides(key: str) -> bool:
        return key not in RESUME_FREE_KEYS and any(
            key == part or key.startswith(part + ".") for part in RESUME_KEYS
        )

    keys = differences(saved, now, decides)
    if keys:
        saved, now = flatten(saved), flatten(now)
        shown = "; ".join(f"{k}: {saved.get(k)!r} in the run, {now.get(k)!r} now" for k in keys)
        raise ResumeError(
            f"resume=true: {run_dir} was trained with another config ({shown}). Resume with "
            f"the run's own values (its {RUN_CONFIG}), or train in a new run directory."
        )


def run_train(cfg: DictConfig, run_dir: Path, *, extra_hooks=()) -> dict:
    """Builds and trains; returns the summary (also written to ``summary.json``).

    Raises:
        ResumeError: with ``resume=true``, a run directory whose checkpoint another config
            made, or one that cannot be read (:func:`check_resumable`).
    """
    if validate(cfg)["root"].resume:
        check_resumable(cfg, run_dir)
    started = time.perf_counter()
    trainer, agent = build(cfg, run_dir, extra_hooks=extra_hooks)
    save_run_config(cfg, run_dir)
    first_step = trainer._optim_count  # a resumed run starts at its checkpoint's
    with logging_redirect_tqdm():  # log lines above the bar, not inside it
        trainer.train()
    torch.save(agent.loss.state_dict(), run_dir / "final.pt")
    dataset = trainer.dataset
    provenance = {
        "dataset": str(dataset.root),
        "dataset_hash": dataset.manifest.content_hash,
        "precision": agent.precision,  # what train.precision resolved to
        # this process's share of the run (a resumed run: since its checkpoint): build,
        # updates and evaluations, for a study's compute account
        "timing": {
            "seconds": round(time.perf_counter() - started, 1),
            "updates": trainer._optim_count - first_step,
            "threads": torch.get_num_threads(),
        },
    }
    if isinstance(dataset, EmbeddedDataset):  # which encoder's embeddings the policy read
        provenance.update(encoder=str(cfg.obs.encoder), encoder_hash=dataset.encoder_hash)
    return write_summary(trainer, run_dir / "summary.json", agent=cfg.agent.name, **provenance)
