"""``srl-encoder DATASET``: train a frozen-encoder policy input on a pixel dataset's frames.

srl-encoder data/lift-both-cpu-seed0                      # into runs/srl-encoder/<dataset>
srl-encoder data/box-both-cpu-seed0 --out runs/enc/box --steps 2000 --threads 1
srl-encoder data/lift-both-cpu-seed0 --method state --out runs/enc/lift-state

``--method keypoints`` (default): the deep spatial autoencoder's feature points
(:mod:`srl.nets.keypoints`), learned by reconstructing each camera's small grayscale frame
from 16 image points per camera; no labels enter. ``--method state``: the state-regression
encoder, a variant of ours: the reward nets' pixel encoder trained to regress the dataset's
stored object ``features`` (the simulator's state; an ``obs=both`` dataset) from the
cameras, which a real robot's log would not hold. Either run's ``encoder.pt`` is a policy
input: ``srl-train obs=embedding obs.env=both obs.encoder=<out>``. A stopped run resumes
from its checkpoint; a finished one is reused (:func:`srl.jobs.encoder.train_encoder`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from pathlib import Path

import torch

from srl.jobs.encoder import METHODS, EncoderRunError, train_encoder


def _options() -> dict[str, dict[str, object]]:
    """Each setting's name -> its default per method that has it."""
    options: dict[str, dict[str, object]] = {}
    for method, config in METHODS.items():
        for field in dataclasses.fields(config):
            options.setdefault(field.name, {})[method] = field.default
    return options


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="srl-encoder", description=__doc__.split("\n")[0])
    parser.add_argument("dataset", type=Path, metavar="DATASET", help="a pixel or both dataset")
    parser.add_argument(
        "--out", type=Path, help="the run's folder (default: runs/srl-encoder/<dataset name>)"
    )
    parser.add_argument("--method", choices=sorted(METHODS), default="keypoints",
                        help="keypoints (label-free, default) or state (regresses the "
                             "stored features; obs=both)")  # fmt: skip
    options = _options()
    for name, defaults in options.items():
        kind = type(next(iter(defaults.values())))
        shown = ", ".join(f"{method} {value}" for method, value in defaults.items())
        parser.add_argument(f"--{name.replace('_', '-')}", type=kind, default=None,
                            help=f"default: {shown}")  # fmt: skip
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default: 1)")
    args = parser.parse_args(argv)
    given = {name: getattr(args, name) for name in options if getattr(args, name) is not None}
    foreign = sorted(name for name in given if args.method not in options[name])
    if foreign:
        parser.error(
            f"--method {args.method} has no "
            + ", ".join(f"--{name.replace('_', '-')}" for name in foreign)
        )
    logging.basicConfig(level=logging.INFO, format="srl-encoder: %(message)s")
    torch.set_num_threads(args.threads)
    out = args.out or Path("runs/srl-encoder") / args.dataset.name
    try:
        record = train_encoder(args.dataset, out, METHODS[args.method](**given))
    except (EncoderRunError, FileNotFoundError, ValueError) as error:
        print(f"srl-encoder: {error}", file=sys.stderr)
        return 2
    summary = {
        k: v for k, v in record.items() if k not in ("loss_history", "held_out_r2_per_feature")
    }
    print(json.dumps(summary | {"out": str(out), "final_loss": record["loss_history"][-1][1]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
