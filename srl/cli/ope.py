"""``srl-ope RUN_DIR``: a trained policy's value by fitted Q evaluation on logged episodes, no rollouts.

srl-ope job/tgr_i/train                                  # a pipeline run: its annotations, learned reward
srl-ope job/tgr_i/train --signal validation --steps 20000   # V's step labels only
srl-ope runs/srl-train/<run> --annotations runs/reward/<run>/annotations.json

Writes ``RUN_DIR/ope_<signal>.json`` (or ``--out``) and prints its summary
(:func:`srl.jobs.ope.run_fqe`; docs/ope.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from srl.config.pipeline import OPE_SIGNALS
from srl.jobs.ope import run_fqe


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="srl-ope", description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a training run directory")
    parser.add_argument(
        "--annotations", type=Path,
        help="the annotations.json the run's reward came from (default: a pipeline run's, "
        "RUN_DIR/../annotate/annotations.json)",
    )  # fmt: skip
    parser.add_argument("--signal", default="learned", choices=OPE_SIGNALS, help="default: learned")
    parser.add_argument(
        "--dataset", type=Path, help="the transitions (default: the run's train.dataset for "
        "learned, the annotated dataset for validation)",
    )  # fmt: skip
    parser.add_argument("--steps", type=int, default=5000, help="default: 5000")
    parser.add_argument("--batch", type=int, default=256, help="default: 256")
    parser.add_argument("--lr", type=float, default=3e-4, help="default: 3e-4")
    parser.add_argument("--seed", type=int, default=0, help="default: 0")
    parser.add_argument(
        "--weights", default="final.pt", help="relative to RUN_DIR (default: final.pt)"
    )
    parser.add_argument("--out", type=Path, help="default: RUN_DIR/ope_<signal>.json")
    parser.add_argument(
        "--override", action="append", default=[], metavar="KEY=VALUE",
        help="applied to the run's config (repeatable), e.g. device=cpu",
    )  # fmt: skip
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="srl-ope: %(levelname)s: %(message)s")
    try:
        result = run_fqe(
            args.run_dir, annotations=args.annotations, signal=args.signal, dataset=args.dataset,
            steps=args.steps, batch=args.batch, lr=args.lr, seed=args.seed,
            weights=args.weights, out=args.out, overrides=args.override,
        )  # fmt: skip
    except (FileNotFoundError, ValueError) as error:  # AnnotationError is a ValueError
        print(f"srl-ope: {error}", file=sys.stderr)
        return 2
    summary = {k: result[k] for k in ("signal", "fqe", "value", "gamma", "output")}
    summary["held_out_episodes"] = len(result["held_out"]["episodes"])
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
