"""Evaluates a finished ``srl-train`` run's weights on more episodes than it was trained with.

    python scripts/eval_run.py runs/crr6/bin-ret-c51-cos-s0 --episodes 50
    python scripts/eval_run.py RUN_DIR --weights checkpoints/eval_step_20000.pt

Rebuilds the agent from the run's own command line (``.hydra/overrides.yaml``, composed
again with srl's configs, so the nets, inputs and normalisation match), loads ``final.pt`` (or ``--weights``), and runs the deterministic
policy on ``--episodes`` episodes of ``make_env(task, seed=--seed)`` (default: the run's
``train.eval_seed``, the start states its evaluations saw). Prints and writes JSON to
``RUN_DIR/eval_<weights stem>_<episodes>ep_seed<seed>.json``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from srl.cli.train import CONF_DIR, build
from srl.config import env_kwargs, validate
from srl.envs import make_env
from srl.evaluation import evaluate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--weights", default="final.pt", help="relative to the run directory")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=None, help="env seed (default: train.eval_seed)")
    args = p.parse_args()

    overrides = OmegaConf.load(args.run_dir / ".hydra" / "overrides.yaml")
    overrides = [o for o in overrides if not o.startswith(("hydra.", "resume="))]
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    schemas = validate(cfg)
    with tempfile.TemporaryDirectory() as scratch:
        _, agent = build(cfg, Path(scratch))
    weights = args.run_dir / args.weights
    agent.loss.load_state_dict(torch.load(weights, weights_only=True))
    seed = cfg.train.eval_seed if args.seed is None else args.seed
    task, obs = schemas["task"], schemas["obs"]
    env = make_env(task.name, seed=seed, **env_kwargs(task, obs))
    result = evaluate(agent.policy, env, args.episodes)
    env.close()
    out = {
        "run_dir": str(args.run_dir), "weights": args.weights, "episodes": args.episodes,
        "seed": seed, "success_rate": result.success_rate, "return": result.return_mean,
    }  # fmt: skip
    path = args.run_dir / f"eval_{Path(args.weights).stem}_{args.episodes}ep_seed{seed}.json"
    path.write_text(json.dumps(out, indent=1))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
