"""``srl-encoder DATASET``: train the label-free keypoint encoder on a pixel dataset's frames.

srl-encoder data/lift-both-cpu-seed0                      # into runs/srl-encoder/<dataset>
srl-encoder data/box-both-cpu-seed0 --out runs/enc/box --steps 2000 --threads 1

The encoder (the deep spatial autoencoder's feature points, :mod:`srl.nets.keypoints`)
learns to reconstruct each camera's small grayscale frame from 16 image points per camera;
no labels enter. Its ``encoder.pt`` is a policy input: ``srl-train obs=embedding
obs.env=both obs.encoder=<out>``. A stopped run resumes from its checkpoint; a finished one
is reused (:func:`srl.jobs.encoder.train_keypoint_encoder`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from pathlib import Path

import torch

from srl.jobs.encoder import EncoderRunError, KeypointTrainConfig, train_keypoint_encoder


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="srl-encoder", description=__doc__.split("\n")[0])
    parser.add_argument("dataset", type=Path, metavar="DATASET", help="a pixel or both dataset")
    parser.add_argument(
        "--out", type=Path, help="the run's folder (default: runs/srl-encoder/<dataset name>)"
    )
    defaults = KeypointTrainConfig()
    for field in dataclasses.fields(KeypointTrainConfig):
        parser.add_argument(
            f"--{field.name.replace('_', '-')}", type=type(getattr(defaults, field.name)),
            default=getattr(defaults, field.name),
            help=f"default: {getattr(defaults, field.name)}",
        )  # fmt: skip
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default: 1)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="srl-encoder: %(message)s")
    torch.set_num_threads(args.threads)
    out = args.out or Path("runs/srl-encoder") / args.dataset.name
    try:
        cfg = KeypointTrainConfig(
            **{f.name: getattr(args, f.name) for f in dataclasses.fields(KeypointTrainConfig)}
        )
        record = train_keypoint_encoder(args.dataset, out, cfg)
    except (EncoderRunError, FileNotFoundError, ValueError) as error:
        print(f"srl-encoder: {error}", file=sys.stderr)
        return 2
    summary = {k: v for k, v in record.items() if k != "loss_history"}
    print(json.dumps(summary | {"out": str(out), "final_loss": record["loss_history"][-1][1]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
