"""``srl-encoder``'s job: train a pixel encoder on a dataset's frames, resumably, and load
it back for ``obs.policy=embedding``. Two methods (``--method``):

- ``keypoints`` (:class:`KeypointTrainConfig`): the label-free keypoint encoder
  (:mod:`srl.nets.keypoints`), trained to reconstruct the frames; no labels enter.
- ``state`` (:class:`StateTrainConfig`, a variant of ours, the *state-regression
  encoder*): the reward nets' :class:`~srl.nets.PixelEncoder` trained to regress the
  dataset's stored object ``features`` (the simulator's privileged state, standardised)
  from the two cameras. The policy still reads only pixels and proprio, in the env too,
  but the encoder's training used the state that a real robot's log would not hold: it
  measures what a pixel policy on a frozen encoder reaches when the encoder holds the
  state, not a method for real data.

The run folder holds ``encoder.pt`` (the encoder's format, settings and weights: tensors
and plain values only, read with ``torch.load(weights_only=True)``), ``encoder.json`` (what
made it and its loss curve; for ``state`` also the held-out R² of its regression) and,
while it trains, ``checkpoint.pt``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import pickle
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from srl.data import TrajectoryDataset
from srl.envs.layout import FEATURES_KEY, PIXEL_KEYS
from srl.nets import PixelEncoder
from srl.nets.keypoints import KeypointDecoder, KeypointEncoder, grayscale_target
from srl.records import git_revision

__all__ = [
    "ENCODER_FILE",
    "ENCODER_RECORD",
    "METHODS",
    "EncoderRunError",
    "KeypointTrainConfig",
    "StateTrainConfig",
    "load_encoder",
    "train_encoder",
]

log = logging.getLogger(__name__)

#: The trained encoder, in an srl-encoder run's folder.
ENCODER_FILE = "encoder.pt"
#: What made it (dataset, settings, seed) and its loss curve.
ENCODER_RECORD = "encoder.json"
CHECKPOINT_FILE = "checkpoint.pt"
#: ``encoder.pt``'s ``format``, per method.
FORMAT = "srl-keypoint-encoder/1"
STATE_FORMAT = "srl-state-encoder/1"
#: ``state``: every ``HELD_OUT_EVERY``-th episode (by position) is held out of training,
#: for the record's R².
HELD_OUT_EVERY = 20
#: ``state``: held-out rows the R² is measured on (evenly spaced), at most.
HELD_OUT_ROWS = 4096


class EncoderRunError(ValueError):
    """An srl-encoder folder that holds another run, a dataset it cannot learn from, or a
    file that is no srl-encoder encoder."""


def _check_settings(cfg) -> None:
    """Refuses a setting out of range, naming it: the floats in ``cfg.above_zero`` must be
    above 0, every other setting but the seed at least 1."""
    for field in dataclasses.fields(cfg):
        name, value = field.name, getattr(cfg, field.name)
        if name in cfg.above_zero:
            if not value > 0:
                raise ValueError(f"encoder.{name} must be > 0, got {value}.")
        elif name != "seed" and value < 1:
            raise ValueError(f"encoder.{name} must be >= 1, got {value}.")


@dataclass
class KeypointTrainConfig:
    """How the keypoint encoder trains: reconstruction of each camera's downsampled
    grayscale frame from its feature points (the deep spatial autoencoder, Finn et al.
    2016, with Jakab et al. 2018's Gaussian-map decoder), on frames drawn uniformly from
    every step of the dataset.

    Attributes:
        steps: optimiser steps.
        batch: frames per step (each with both cameras).
        lr: Adam's learning rate.
        keypoints: feature points per camera (the embedding has ``cameras * keypoints * 2``).
        channels: the conv trunk's width.
        num_layers: conv layers (the first has stride 2).
        target_size: the reconstructed grayscale image's side.
        decoder_channels: the decoder's conv width.
        sigma: the width of the decoder's Gaussian maps (the image spans ``[-1, 1]``).
        seed: the initialisation's and the frame draws' seed.
        checkpoint_every: steps between checkpoints (a stopped run resumes from the last).
        log_every: steps between loss lines in the log.
    """

    method: ClassVar[str] = "keypoints"

    steps: int = 4000
    batch: int = 64
    lr: float = 1e-3
    keypoints: int = 16
    channels: int = 32
    num_layers: int = 3
    target_size: int = 32
    decoder_channels: int = 16
    sigma: float = 0.1
    seed: int = 0
    checkpoint_every: int = 500
    log_every: int = 250

    above_zero: ClassVar[tuple[str, ...]] = ("lr", "sigma")

    def __post_init__(self) -> None:
        _check_settings(self)


@dataclass
class StateTrainConfig:
    """How the state-regression encoder trains (``--method state``, a variant of ours): a
    :class:`~srl.nets.PixelEncoder` (the reward nets' conv trunk and projection, with
    random shifts) and a linear head regress the dataset's stored ``features``, each
    standardised over the dataset (constant ones left out), from both cameras, by mean
    squared error, on frames drawn uniformly from the training episodes (all but every
    ``HELD_OUT_EVERY``-th). Its embedding is the projection's ``feature_dim`` outputs.

    Attributes:
        steps: optimiser steps.
        batch: frames per step (each with both cameras).
        lr: Adam's learning rate.
        channels: the conv trunk's width.
        num_layers: conv layers (the first has stride 2).
        feature_dim: the embedding's size.
        seed: the initialisation's and the frame draws' seed.
        checkpoint_every: steps between checkpoints.
        log_every: steps between loss lines in the log.
    """

    method: ClassVar[str] = "state"

    steps: int = 3000
    batch: int = 64
    lr: float = 1e-3
    channels: int = 32
    num_layers: int = 4
    feature_dim: int = 50
    seed: int = 0
    checkpoint_every: int = 500
    log_every: int = 250

    above_zero: ClassVar[tuple[str, ...]] = ("lr",)

    def __post_init__(self) -> None:
        _check_settings(self)


#: ``--method`` -> its settings.
METHODS = {cfg.method: cfg for cfg in (KeypointTrainConfig, StateTrainConfig)}


class _Keypoints:
    """``keypoints``: the encoder and its decoder; the loss is the frames' reconstruction."""

    datasets: ClassVar[str] = "obs=pixels or obs=both"  # what it learns from: the cameras

    def __init__(self, cfg: KeypointTrainConfig, dataset: TrajectoryDataset) -> None:
        self.cfg = cfg
        self.encoder = KeypointEncoder(
            num_cameras=len(PIXEL_KEYS), channels=cfg.channels, num_layers=cfg.num_layers,
            keypoints=cfg.keypoints,
        )  # fmt: skip
        self.head = KeypointDecoder(
            num_cameras=len(PIXEL_KEYS), keypoints=cfg.keypoints, size=cfg.target_size,
            channels=cfg.decoder_channels, sigma=cfg.sigma,
        )  # fmt: skip
        self.rows = torch.arange(dataset.manifest.steps)  # every frame trains

    def loss(self, frames, idx: Tensor) -> Tensor:
        images = [frames.get(key)[idx] for key in PIXEL_KEYS]  # (B, H, W, 3) uint8 each
        return reconstruction_loss(self.encoder, self.head, images, self.cfg.target_size)

    def saved(self) -> dict:
        return {"format": FORMAT, "settings": self.encoder.settings(),
                "state_dict": self.encoder.state_dict()}  # fmt: skip

    def report(self, frames) -> dict:
        return {}


class _State:
    """``state``: a :class:`PixelEncoder` and a linear head; the loss is the regression of
    the standardised ``features``."""

    datasets: ClassVar[str] = "obs=both"  # the cameras and the stored features

    def __init__(self, cfg: StateTrainConfig, dataset: TrajectoryDataset) -> None:
        if FEATURES_KEY not in dataset.manifest.keys["steps"]:
            raise EncoderRunError(
                f"{dataset.root} stores no {FEATURES_KEY} (obs={dataset.manifest.obs!r}); the "
                "state-regression encoder learns to read them from the cameras: give a "
                f"dataset made with {self.datasets}."
            )
        self.cfg = cfg
        self.settings = {"channels": cfg.channels, "num_layers": cfg.num_layers,
                         "feature_dim": cfg.feature_dim}  # fmt: skip
        self.encoder = PixelEncoder(**self.settings)
        features = dataset.storage.get(slice(None)).get(FEATURES_KEY)
        values = torch.as_tensor(features[:]).double()  # (rows, F)
        self.loc, scale = values.mean(0), values.std(0)
        self.kept = (scale > 1e-6).nonzero().squeeze(-1)  # constant ones say nothing
        self.scale = scale.clamp(min=1e-6)
        self.head = nn.Linear(cfg.feature_dim, len(self.kept))
        episode = dataset.storage.row_episodes
        order = torch.unique(episode, sorted=True)
        held = order[HELD_OUT_EVERY - 1 :: HELD_OUT_EVERY]
        held_rows = torch.isin(episode, held)
        if not held.numel() or held_rows.all():
            raise EncoderRunError(
                f"{dataset.root}: {len(order)} episodes, too few to hold out every "
                f"{HELD_OUT_EVERY}th for the regression's R² (at least {HELD_OUT_EVERY} needed)."
            )
        self.rows = (~held_rows).nonzero().squeeze(-1)
        held_idx = held_rows.nonzero().squeeze(-1)
        step = max(1, len(held_idx) // HELD_OUT_ROWS)
        self.held_out = held_idx[::step][:HELD_OUT_ROWS]
        self.held_out_episodes = len(held)

    def target(self, frames, idx: Tensor) -> Tensor:
        values = torch.as_tensor(frames.get(FEATURES_KEY)[idx]).double()
        return ((values - self.loc) / self.scale)[:, self.kept].float()

    def predict(self, frames, idx: Tensor) -> Tensor:
        images = [frames.get(key)[idx] for key in PIXEL_KEYS]
        return self.head(self.encoder.image_features(*images))

    def loss(self, frames, idx: Tensor) -> Tensor:
        return F.mse_loss(self.predict(frames, idx), self.target(frames, idx))

    def saved(self) -> dict:
        return {"format": STATE_FORMAT, "settings": dict(self.settings),
                "state_dict": self.encoder.state_dict()}  # fmt: skip

    @torch.no_grad()
    def report(self, frames) -> dict:
        """The regression's R² on the held-out episodes' rows, per kept feature and their
        mean (1: the state read exactly; 0: no better than its mean). ``train_encoder``
        calls it with the encoder in eval mode."""
        preds, targets = [], []
        for chunk in self.held_out.split(256):
            preds.append(self.predict(frames, chunk))
            targets.append(self.target(frames, chunk))
        pred, target = torch.cat(preds), torch.cat(targets)
        r2 = 1 - ((pred - target) ** 2).mean(0) / target.var(0, unbiased=False).clamp(min=1e-12)
        return {
            "held_out_r2": round(float(r2.mean()), 4),
            "held_out_r2_per_feature": {int(k): round(float(v), 4) for k, v in zip(self.kept, r2)},
            "held_out": {"episodes": self.held_out_episodes, "rows": len(self.held_out)},
        }


#: ``--method`` -> what trains it (its nets, loss and record).
_TRAINERS = {"keypoints": _Keypoints, "state": _State}


def _run_record(dataset: TrajectoryDataset, cfg) -> dict:
    """What decides the run's weights: a folder holding another record is refused."""
    return {
        "method": cfg.method, "dataset": str(dataset.root.resolve()),
        "dataset_hash": dataset.manifest.content_hash, "config": dataclasses.asdict(cfg),
    }  # fmt: skip


def _save_atomically(obj: dict, path: Path) -> None:
    partial = path.with_name(path.name + ".partial")
    torch.save(obj, partial)
    os.replace(partial, path)


def reconstruction_loss(
    encoder: KeypointEncoder, decoder: KeypointDecoder, images: list[torch.Tensor], size: int
) -> torch.Tensor:
    """The mean over frames of each camera's squared reconstruction error, summed over
    pixels and cameras (Finn et al. 2016's reconstruction term, without its smoothness
    term)."""
    points = encoder.points(*images)  # (N, cams, K, 2)
    target = torch.stack([grayscale_target(image, size) for image in images], dim=1)
    return F.mse_loss(decoder(points), target, reduction="sum") / len(images[0])


def train_encoder(
    dataset: str | Path | TrajectoryDataset,
    out: str | Path,
    cfg: KeypointTrainConfig | StateTrainConfig,
) -> dict:
    """Trains the encoder of ``cfg``'s method on ``dataset``'s frames into ``out`` and
    returns its record (``encoder.json``); resumes from ``out/checkpoint.pt``, and returns
    the record at once when ``out`` already holds this run's finished encoder.

    Raises:
        EncoderRunError: ``out`` holds a run of another dataset, method or configuration
            (it is left as it is), or the dataset has no cameras (or, for ``state``, no
            ``features``, or too few episodes to hold some out).
    """
    if not isinstance(dataset, TrajectoryDataset):
        dataset = TrajectoryDataset(dataset, check_values=False)
    missing = [key for key in PIXEL_KEYS if key not in dataset.manifest.keys["steps"]]
    if missing:
        raise EncoderRunError(
            f"{dataset.root} stores no {', '.join(missing)} (obs={dataset.manifest.obs!r}); the "
            f"{cfg.method} encoder learns from the cameras: give a dataset made with "
            f"{_TRAINERS[cfg.method].datasets}."
        )
    out = Path(out)
    record_path = out / ENCODER_RECORD
    run = _run_record(dataset, cfg)
    if record_path.is_file():
        record = json.loads(record_path.read_text())
        if record.get("run") != run:
            raise EncoderRunError(
                f"{record_path}: an encoder of another run is there ({record.get('run')}, "
                f"this run: {run}); it is left as it is: give another output folder."
            )
        if (out / ENCODER_FILE).is_file():
            log.info("%s encoder: %s is finished, reusing it", cfg.method, out)
            return record
    elif (out / CHECKPOINT_FILE).is_file() or (out / ENCODER_FILE).is_file():
        raise EncoderRunError(
            f"{out}: holds an encoder or checkpoint without the {ENCODER_RECORD} that says "
            "which run made it; it is left as it is: give another output folder."
        )
    torch.manual_seed(cfg.seed)
    # refuses a dataset it cannot learn from, before anything is written
    method = _TRAINERS[cfg.method](cfg, dataset)
    out.mkdir(parents=True, exist_ok=True)
    record_path.write_text(json.dumps({"run": run, "finished": False}, indent=1))

    commit = git_revision()  # the code this start trains with
    params = [*method.encoder.parameters(), *method.head.parameters()]
    optim = torch.optim.Adam(params, lr=cfg.lr)
    start, history, seconds = 0, [], 0.0
    checkpoint = out / CHECKPOINT_FILE
    if checkpoint.is_file():
        state = torch.load(checkpoint, weights_only=True)
        method.encoder.load_state_dict(state["encoder"])
        method.head.load_state_dict(state["decoder"])
        optim.load_state_dict(state["optim"])
        if "rng" in state:  # the state method's random shifts go on as if never stopped
            torch.set_rng_state(state["rng"])
        start, history, seconds = state["step"], list(state["history"]), state["seconds"]
        log.info("%s encoder: resuming %s at step %d", cfg.method, out, start)
    frames = dataset.storage.get(slice(None))
    draws = torch.Generator()
    began, window = time.perf_counter(), []
    method.encoder.train(), method.head.train()
    for step in range(start, cfg.steps):
        draws.manual_seed(cfg.seed * 1_000_003 + step)  # a resumed run draws the same frames
        pick = torch.randint(len(method.rows), (cfg.batch,), generator=draws)
        idx = method.rows[pick].sort().values
        loss = method.loss(frames, idx)
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()
        window.append(loss.item())
        done = step + 1
        if done % cfg.log_every == 0 or done == cfg.steps:
            history.append([done, sum(window) / len(window)])
            log.info("%s encoder: step %d/%d, loss %.4f",
                     cfg.method, done, cfg.steps, history[-1][1])  # fmt: skip
            window = []
        if done % cfg.checkpoint_every == 0 and done < cfg.steps:
            state = {
                "encoder": method.encoder.state_dict(), "decoder": method.head.state_dict(),
                "optim": optim.state_dict(), "step": done, "history": history,
                "seconds": seconds + time.perf_counter() - began, "rng": torch.get_rng_state(),
            }  # fmt: skip
            _save_atomically(state, checkpoint)
    seconds += time.perf_counter() - began
    method.encoder.eval()
    _save_atomically(method.saved(), out / ENCODER_FILE)
    record = {
        "run": run, "finished": True, "embedding_dim": method.encoder.image_dim,
        "loss_history": history, "seconds": round(seconds, 1), "commit": commit,
        "resumed_at": start or None, **method.report(frames),
    }  # fmt: skip
    record_path.write_text(json.dumps(record, indent=1))
    checkpoint.unlink(missing_ok=True)
    log.info("%s encoder: %s written (embedding size %d, %.0f s)", cfg.method,
             out / ENCODER_FILE, method.encoder.image_dim, seconds)  # fmt: skip
    return record


def load_encoder(path: str | Path) -> KeypointEncoder | PixelEncoder:
    """The frozen encoder of an srl-encoder run's ``encoder.pt`` (a
    :class:`KeypointEncoder`, or for ``state`` a :class:`PixelEncoder` without random
    shifts), read with ``torch.load(weights_only=True)``, in eval mode.

    Raises:
        EncoderRunError: a file that holds pickled objects or is no srl-encoder encoder,
            naming it.
    """
    path = Path(path)
    try:
        state = torch.load(path, weights_only=True)
    except pickle.UnpicklingError as error:
        raise EncoderRunError(
            f"{path}: refused, it holds more than tensors and plain settings "
            f"(torch.load(weights_only=True): {str(error).splitlines()[0]})."
        ) from None
    except (RuntimeError, EOFError) as error:
        raise EncoderRunError(f"{path}: not a readable torch file ({error}).") from None
    kinds = {FORMAT: KeypointEncoder, STATE_FORMAT: PixelEncoder}
    if not isinstance(state, dict) or state.get("format") not in kinds:
        raise EncoderRunError(
            f"{path}: not an srl-encoder encoder (format {' or '.join(map(repr, kinds))} "
            f"expected); give the {ENCODER_FILE} of an srl-encoder run."
        )
    try:
        settings = dict(state["settings"])
        if state["format"] == STATE_FORMAT:
            settings["augment"] = False  # a frozen encoder never shifts
        encoder = kinds[state["format"]](**settings)
        encoder.load_state_dict(state["state_dict"])
    except (KeyError, TypeError, RuntimeError, ValueError) as error:
        raise EncoderRunError(f"{path}: a damaged srl-encoder encoder ({error}).") from None
    return encoder.eval().requires_grad_(False)
