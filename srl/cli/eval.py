"""``srl-eval RUN_DIR``: a finished ``srl-train`` run's weights on more episodes than it trained with.

srl-eval runs/srl-train/<run> --episodes 50           # final.pt, the run's train.eval_seed
srl-eval RUN_DIR --weights checkpoints/eval_step_20000.pt --seed 7
srl-eval RUN_DIR --override device=cpu                # a run trained on a GPU, here on CPU

Writes ``RUN_DIR/eval_<weights stem>_<episodes>ep_seed<seed>.json`` and prints it
(:func:`srl.jobs.evaluate.evaluate_run`).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from srl.envs.gl import RenderingUnavailableError
from srl.jobs.evaluate import evaluate_run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="srl-eval", description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="an srl-train run directory")
    parser.add_argument("--episodes", type=int, default=50, help="default: 50")
    parser.add_argument("--seed", type=int, help="env seed (default: the run's train.eval_seed)")
    parser.add_argument(
        "--weights", default="final.pt", help="relative to RUN_DIR (default: final.pt)"
    )
    parser.add_argument(
        "--override",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a Hydra override applied after the run's own (repeatable)",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="srl-eval: %(levelname)s: %(message)s")
    try:
        result = evaluate_run(
            args.run_dir,
            episodes=args.episodes,
            seed=args.seed,
            weights=args.weights,
            overrides=args.override,
        )
    except (FileNotFoundError, RenderingUnavailableError, ValueError) as error:
        print(f"srl-eval: {error}", file=sys.stderr)
        return 2
    print(json.dumps({k: v for k, v in result.items() if k not in ("successes", "lengths")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
