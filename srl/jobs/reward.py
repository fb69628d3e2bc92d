"""The reward job: annotate a dataset (or take its annotations), learn a reward with one
method, save it, score it on V and, if asked, write the relabelled dataset. A reward that
reads a frozen pixel encoder's embeddings (``reward=ot reward.ot_input=embedding``) fits on
the dataset opened with its cache of ``obs.encoder``'s, computed once when missing."""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import torch
from omegaconf import DictConfig

from srl.config import differences, flatten, validate
from srl.data import TrajectoryDataset, annotate
from srl.data.annotate import Annotations
from srl.data.embeddings import EmbeddedDataset
from srl.envs.layout import PIXEL_KEYS
from srl.jobs.embeddings import embedding_cache, encoder_hash
from srl.jobs.train import training_device
from srl.nets.precision import net_precision
from srl.rewards import RewardRelabel, make_reward_method
from srl.rewards.active import annotate_actively
from srl.rewards.methods import validation_quality
from srl.rewards.relabel import relabel_dataset

log = logging.getLogger(__name__)

__all__ = [
    "REWARD_FREE_KEYS",
    "REWARD_RECORD",
    "RewardRunError",
    "reward_dir_name",
    "reward_inputs",
    "reward_record",
    "run_reward",
]

#: What decided a reward run, beside its outputs: a re-run into the folder must match it.
REWARD_RECORD = "reward_config.json"
#: ``reward`` options that change how a run reports or how fast, or whether it also writes
#: the relabelled copy: not what it learns (nor the pipeline's reward stage's cache key).
REWARD_FREE_KEYS = ("progress", "threads", "relabel")


class RewardRunError(ValueError):
    """A reward run's folder holds a run of another configuration (its checkpoints would
    be reused for this one)."""


def reward_dir_name(cfg: DictConfig) -> str:
    """The folder a reward run writes into: ``reward=<method>,supervision=<kind>,budget=<b>``."""
    return f"reward={cfg.reward.method},supervision={cfg.supervision.kind},budget={cfg.supervision.budget}"


def _model_record(report) -> dict:
    record = {
        "name": report.name, "labeller": report.labeller,
        "train_episodes": len(report.train_episodes),
    }  # fmt: skip
    if report.result:
        result = report.result
        record |= {
            "best_step": result.best_step, "best_value": result.best_value,
            "steps_done": result.steps_done, "stopped_early": result.stopped_early,
            "history": result.history,
        }  # fmt: skip
    return record


def reward_inputs(groups: dict) -> dict:
    """What the reward reads beside the dataset and the ``reward`` options, as its record and
    the pipeline's reward-stage key hold it: for a reward that reads a frozen encoder's
    embeddings (``reward=ot reward.ot_input=embedding``), the weights hash of ``obs.encoder``
    (:func:`~srl.jobs.embeddings.encoder_hash`, the hash its cache is filed under), so that
    another encoder is another run; ``{}`` for every other reward, whose records stay as
    they were.

    Raises:
        FileNotFoundError, ValueError: ``obs.encoder`` is no file, or no encoder
            (:func:`~srl.jobs.embeddings.frozen_encoder`).
    """
    if not groups["reward"].reads_embedding:
        return {}
    return {"encoder_hash": encoder_hash(groups["obs"].encoder)}


def reward_record(groups: dict, dataset, steps: int, batch: int) -> dict:
    """What decides a reward run's outputs (written to :data:`REWARD_RECORD`)."""
    reward = groups["reward"].record()
    return {
        "task": groups["task"].name, "dataset": str(Path(dataset.root).resolve()),
        "obs": str(groups["obs"].reward), "seed": groups["root"].seed, "steps": steps,
        "batch": batch, "supervision": groups["supervision"].record(),
        "reward": {k: v for k, v in reward.items() if k not in REWARD_FREE_KEYS},
        **reward_inputs(groups),
    }  # fmt: skip


def _check_cameras(dataset: TrajectoryDataset) -> None:
    """Refuses a dataset without cameras for a reward that reads their embedding."""
    missing = [key for key in PIXEL_KEYS if key not in dataset.manifest.keys["steps"]]
    if missing:
        raise ValueError(
            f"reward.ot_input=embedding compares a frozen encoder's embedding of the cameras, "
            f"but {dataset.root} stores no {', '.join(missing)} (it was generated with "
            f"obs={dataset.manifest.obs}); use a dataset generated with obs=pixels or "
            "obs=both, or reward.ot_input=features."
        )


def _embedded(annotations: Annotations, encoder: str, *, device: str, verify: bool):
    """``annotations`` on their dataset opened with its cache of ``encoder``'s embeddings
    (:func:`~srl.jobs.embeddings.embedding_cache`: checked and reused, or computed)."""
    dataset = annotations.dataset
    cache, weights_hash = embedding_cache(dataset, encoder, device=device, verify=verify)
    embedded = EmbeddedDataset(dataset.root, cache, encoder_hash=weights_hash, verify=verify)
    return dataclasses.replace(annotations, dataset=embedded)


def _check_record(out: Path, record: dict) -> None:
    """Refuses to reuse ``out`` for another configuration than the one it records."""
    path = out / REWARD_RECORD
    if not path.exists():
        if (out / "checkpoints").is_dir() and any((out / "checkpoints").iterdir()):
            log.warning(
                "%s holds checkpoints but no %s (an older srl): they are reused as they are",
                out, REWARD_RECORD,
            )  # fmt: skip
        return
    saved = json.loads(path.read_text())

    now = json.loads(json.dumps(record))  # as the file holds it: tuples as lists
    keys = differences(saved, now)
    if keys:
        before, now = flatten(saved), flatten(now)
        shown = "; ".join(f"{k}: {before.get(k)!r} there, {now.get(k)!r} now" for k in keys)
        raise RewardRunError(
            f"{out} holds a reward run of another configuration ({shown}); its checkpoints "
            "would be reused for this one. Write to another run directory "
            "(hydra.run.dir=...), or delete that folder to start afresh."
        )


def run_reward(
    cfg: DictConfig, out_dir: str | Path, *, annotations: Annotations | None = None
) -> dict:
    """Annotates (unless ``annotations`` are given), fits, saves and scores the reward of
    ``cfg`` into ``out_dir / reward_dir_name(cfg)``; returns what its ``metrics.json`` holds.

    Args:
        cfg: the composed config (``task``, ``obs``, ``scale``, ``reward``, ``supervision``,
            ``data``, ``seed``, ``device``).
        out_dir: the run's folder.
        annotations: the annotators' output on ``cfg``'s dataset (the pipeline's annotate
            stage passes its own); ``None`` annotates here with ``cfg.supervision``
            (``active``: :func:`srl.rewards.active.annotate_actively`).

    With ``reward=ot reward.ot_input=embedding`` the method fits on the same annotations
    with the dataset opened with its cache of ``obs.encoder``'s embeddings
    (:class:`~srl.data.embeddings.EmbeddedDataset`; the cache is computed once when missing,
    after the folder's record is checked); the model it writes looks rows up by episode and
    step, so it relabels the dataset itself.

    Returns:
        ``metrics.json``'s dict: V's scores under ``"quality"``, the annotation counts,
        each model's training history, TGR-i's per-iteration scores under
        ``"iterations"`` (``None`` for the other methods) and the reward config (and for
        OT on embeddings, ``"encoder"`` and ``"encoder_hash"``).

    Raises:
        ValueError: ``reward.ot_input=embedding`` on a dataset without cameras, before
            annotating; a folder that holds a run of another configuration
            (:class:`RewardRunError`).
    """
    groups = validate(cfg)
    reward, supervision, scale = groups["reward"], groups["supervision"], groups["scale"]
    obs = str(groups["obs"].reward)
    seed = groups["root"].seed
    device = training_device(groups["root"].device)
    torch.set_num_threads(reward.threads)
    data = groups["data"]
    if annotations is None:
        dataset = TrajectoryDataset(Path(data.root) / data.name, verify=data.verify)
    else:
        dataset = annotations.dataset
    if reward.reads_embedding:  # refused before annotating (active's ensemble trains)
        _check_cameras(dataset)
    out = Path(out_dir) / reward_dir_name(cfg)
    out.mkdir(parents=True, exist_ok=True)
    if annotations is None:
        annotations = annotate(dataset, seed=seed, **supervision.kwargs())
        if supervision.kind == "active":  # the draw's D and V; the ensemble chooses D_E
            annotations = annotate_actively(
                annotations, **supervision.active_kwargs(), device=str(device)
            ).annotations
    steps, batch = scale.reward_budget(obs)
    record = reward_record(groups, dataset, steps, batch)
    _check_record(out, record)
    (out / REWARD_RECORD).write_text(json.dumps(record, indent=1))
    annotations.save(out / "annotations.json")
    method = make_reward_method(
        reward, obs=obs, steps=steps, batch_size=batch, seed=seed, progress=reward.progress,
        out_dir=out, device=str(device),
    )  # fmt: skip
    fit_on, inputs = annotations, {}
    if reward.reads_embedding:
        encoder = groups["obs"].encoder
        fit_on = _embedded(annotations, encoder, device=str(device), verify=data.verify)
        inputs = {"encoder": str(encoder), "encoder_hash": fit_on.dataset.encoder_hash}
    model = method.fit(fit_on)
    transform = RewardRelabel(model, threshold=reward.relabel_threshold)
    transform.save(out / "reward_model.pt")
    quality = validation_quality(RewardRelabel(model), annotations)  # R's, thresholded or not
    metrics = {
        "task": groups["task"].name, "dataset": str(dataset.root), "method": reward.method,
        # named as results name them: active's chooser, mixed's share and cost join the kind
        **supervision.result_fields(), "obs": obs, "seed": seed,
        "quality": dataclasses.asdict(quality), "counts": annotations.counts,
        "summary": annotations.summary(), "chosen_regularizer": getattr(method, "chosen", None),
        "models": [_model_record(report) for report in method.reports],
        "iterations": method.iteration_report(),
        "config": dataclasses.asdict(reward), **inputs,
        "precision": net_precision(model),  # None: a method that fits no net
    }  # fmt: skip
    if reward.relabel:
        relabelled = relabel_dataset(
            transform, dataset, out / "relabelled", note=reward_dir_name(cfg)
        )
        metrics["relabelled"] = str(relabelled.root)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    log.info(
        "%s on %s (%s, %sx): V AUC-PR %.3f, precision %.3f, F1 %.3f", reward.method,
        groups["task"].name, supervision.kind, supervision.budget, quality.auc_pr,
        quality.precision, quality.f_score,
    )  # fmt: skip
    return metrics
