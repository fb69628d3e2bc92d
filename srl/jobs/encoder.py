"""``srl-encoder``'s job: train the label-free keypoint encoder (:mod:`srl.nets.keypoints`)
on a pixel dataset's frames, resumably, and load it back for ``obs.policy=embedding``.

The run folder holds ``encoder.pt`` (the encoder's settings and weights: tensors and plain
values only, read with ``torch.load(weights_only=True)``), ``encoder.json`` (what made it
and its reconstruction loss) and, while it trains, ``checkpoint.pt``.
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

import torch
from torch.nn import functional as F

from srl.data import TrajectoryDataset
from srl.envs.layout import PIXEL_KEYS
from srl.nets.keypoints import KeypointDecoder, KeypointEncoder, grayscale_target
from srl.records import git_revision

__all__ = [
    "ENCODER_FILE",
    "ENCODER_RECORD",
    "EncoderRunError",
    "KeypointTrainConfig",
    "load_keypoint_encoder",
    "train_keypoint_encoder",
]

log = logging.getLogger(__name__)

#: The trained encoder, in an srl-encoder run's folder.
ENCODER_FILE = "encoder.pt"
#: What made it (dataset, settings, seed) and its loss curve.
ENCODER_RECORD = "encoder.json"
CHECKPOINT_FILE = "checkpoint.pt"
#: ``encoder.pt``'s ``format``.
FORMAT = "srl-keypoint-encoder/1"


class EncoderRunError(ValueError):
    """An srl-encoder folder that holds another run, or a file that is no keypoint encoder."""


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

    def __post_init__(self) -> None:
        for name in ("steps", "batch", "keypoints", "channels", "num_layers", "target_size",
                     "decoder_channels", "checkpoint_every", "log_every"):  # fmt: skip
            if getattr(self, name) < 1:
                raise ValueError(f"encoder.{name} must be >= 1, got {getattr(self, name)}.")
        for name in ("lr", "sigma"):
            if not getattr(self, name) > 0:
                raise ValueError(f"encoder.{name} must be > 0, got {getattr(self, name)}.")


def _nets(cfg: KeypointTrainConfig) -> tuple[KeypointEncoder, KeypointDecoder]:
    encoder = KeypointEncoder(
        num_cameras=len(PIXEL_KEYS), channels=cfg.channels, num_layers=cfg.num_layers,
        keypoints=cfg.keypoints,
    )  # fmt: skip
    decoder = KeypointDecoder(
        num_cameras=len(PIXEL_KEYS), keypoints=cfg.keypoints, size=cfg.target_size,
        channels=cfg.decoder_channels, sigma=cfg.sigma,
    )  # fmt: skip
    return encoder, decoder


def _run_record(dataset: TrajectoryDataset, cfg: KeypointTrainConfig) -> dict:
    """What decides the run's weights: a folder holding another record is refused."""
    return {
        "method": "keypoints", "dataset": str(dataset.root.resolve()),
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


def train_keypoint_encoder(
    dataset: str | Path | TrajectoryDataset, out: str | Path, cfg: KeypointTrainConfig
) -> dict:
    """Trains the keypoint encoder on ``dataset``'s frames into ``out`` and returns its
    record (``encoder.json``); resumes from ``out/checkpoint.pt``, and returns the record
    at once when ``out`` already holds this run's finished encoder.

    Raises:
        EncoderRunError: ``out`` holds a run of another dataset or configuration (it is
            left as it is), or the dataset has no cameras.
    """
    if not isinstance(dataset, TrajectoryDataset):
        dataset = TrajectoryDataset(dataset, check_values=False)
    missing = [key for key in PIXEL_KEYS if key not in dataset.manifest.keys["steps"]]
    if missing:
        raise EncoderRunError(
            f"{dataset.root} stores no {', '.join(missing)} (obs={dataset.manifest.obs!r}); the "
            "keypoint encoder learns from the cameras: give a dataset made with obs=pixels "
            "or obs=both."
        )
    out = Path(out)
    record_path = out / ENCODER_RECORD
    run = _run_record(dataset, cfg)
    if record_path.is_file():
        record = json.loads(record_path.read_text())
        if record.get("run") != run:
            raise EncoderRunError(
                f"{record_path}: a keypoint encoder of another run is there ({record.get('run')}, "
                f"this run: {run}); it is left as it is: give another output folder."
            )
        if (out / ENCODER_FILE).is_file():
            log.info("keypoint encoder: %s is finished, reusing it", out)
            return record
    elif (out / CHECKPOINT_FILE).is_file() or (out / ENCODER_FILE).is_file():
        raise EncoderRunError(
            f"{out}: holds an encoder or checkpoint without the {ENCODER_RECORD} that says "
            "which run made it; it is left as it is: give another output folder."
        )
    out.mkdir(parents=True, exist_ok=True)
    record_path.write_text(json.dumps({"run": run, "finished": False}, indent=1))

    commit = git_revision()  # the code this start trains with
    torch.manual_seed(cfg.seed)
    encoder, decoder = _nets(cfg)
    params = [*encoder.parameters(), *decoder.parameters()]
    optim = torch.optim.Adam(params, lr=cfg.lr)
    start, history, seconds = 0, [], 0.0
    checkpoint = out / CHECKPOINT_FILE
    if checkpoint.is_file():
        state = torch.load(checkpoint, weights_only=True)
        encoder.load_state_dict(state["encoder"])
        decoder.load_state_dict(state["decoder"])
        optim.load_state_dict(state["optim"])
        start, history, seconds = state["step"], list(state["history"]), state["seconds"]
        log.info("keypoint encoder: resuming %s at step %d", out, start)
    frames = dataset.storage.get(slice(None))
    rows = dataset.manifest.steps
    draws = torch.Generator()
    began, window = time.perf_counter(), []
    encoder.train(), decoder.train()
    for step in range(start, cfg.steps):
        draws.manual_seed(cfg.seed * 1_000_003 + step)  # a resumed run draws the same frames
        idx = torch.randint(rows, (cfg.batch,), generator=draws).sort().values
        images = [frames.get(key)[idx] for key in PIXEL_KEYS]  # (B, H, W, 3) uint8 each
        loss = reconstruction_loss(encoder, decoder, images, cfg.target_size)
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()
        window.append(loss.item())
        done = step + 1
        if done % cfg.log_every == 0 or done == cfg.steps:
            history.append([done, sum(window) / len(window)])
            log.info("keypoint encoder: step %d/%d, reconstruction loss %.3f",
                     done, cfg.steps, history[-1][1])  # fmt: skip
            window = []
        if done % cfg.checkpoint_every == 0 and done < cfg.steps:
            state = {
                "encoder": encoder.state_dict(), "decoder": decoder.state_dict(),
                "optim": optim.state_dict(), "step": done, "history": history,
                "seconds": seconds + time.perf_counter() - began,
            }  # fmt: skip
            _save_atomically(state, checkpoint)
    seconds += time.perf_counter() - began
    encoder.eval()
    _save_atomically(
        {"format": FORMAT, "settings": encoder.settings(), "state_dict": encoder.state_dict()},
        out / ENCODER_FILE,
    )
    record = {
        "run": run, "finished": True, "embedding_dim": encoder.image_dim,
        "loss_history": history, "seconds": round(seconds, 1), "commit": commit,
        "resumed_at": start or None,
    }  # fmt: skip
    record_path.write_text(json.dumps(record, indent=1))
    checkpoint.unlink(missing_ok=True)
    log.info("keypoint encoder: %s written (embedding size %d, %.0f s)", out / ENCODER_FILE,
             encoder.image_dim, seconds)  # fmt: skip
    return record


def load_keypoint_encoder(path: str | Path) -> KeypointEncoder:
    """The frozen :class:`KeypointEncoder` of an srl-encoder run's ``encoder.pt``, read
    with ``torch.load(weights_only=True)``, in eval mode.

    Raises:
        EncoderRunError: a file that holds pickled objects or is no keypoint encoder,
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
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise EncoderRunError(
            f"{path}: not an srl-encoder keypoint encoder (format {FORMAT!r} expected); give "
            f"the {ENCODER_FILE} of an srl-encoder run."
        )
    try:
        encoder = KeypointEncoder(**state["settings"])
        encoder.load_state_dict(state["state_dict"])
    except (KeyError, TypeError, RuntimeError, ValueError) as error:
        raise EncoderRunError(f"{path}: a damaged keypoint encoder ({error}).") from None
    return encoder.eval().requires_grad_(False)
