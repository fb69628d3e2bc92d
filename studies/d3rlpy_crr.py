"""d3rlpy's CRR on an srl dataset, evaluated in the srl env: the issue-5 success comparison.

Trains d3rlpy 2.8's CRR (a benchmark-only dependency: ``pip install d3rlpy``) on a
relabelled ``features`` dataset with the same inputs as ``srl-train`` (``cat(features,
proprio)`` plus the hand-frame terms, standardised by d3rlpy's
``StandardObservationScaler``; actions scaled by its ``MinMaxActionScaler``), the same widths (256-256; critic with LayerNorm), batch,
γ and soft target updates, then rolls its greedy policy out in ``make_env(task,
obs="features", seed=1000)`` every ``--eval-every`` updates, like ``srl-train``'s
evaluation. Writes a JSON with the evaluations and the updates/s.

    python studies/d3rlpy_crr.py runs/relabelled/lift36-gt --steps 30000 --out runs/d3rlpy/crr-s0.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from srl.data import TrajectoryDataset, to_d3rlpy
from srl.envs import hand_frame_terms, make_env


def observation(td, num_props: int) -> torch.Tensor:
    features, proprio = td["features"].float(), td["proprio"].float()
    return torch.cat([features, proprio, hand_frame_terms(features, proprio, num_props)], -1)


def evaluate(algo, task: str, episodes: int, seed: int) -> tuple[float, float]:
    env = make_env(task, obs="features", seed=seed)
    solved, returns = 0, 0.0
    for _ in range(episodes):
        td = env.reset()
        total = 0.0
        while True:
            x = observation(td, env.num_props).numpy()[None]
            td["action"] = torch.as_tensor(algo.predict(x)[0], dtype=torch.float32)
            td = env.step(td)
            total += float(td["next", "reward"])
            nxt = td["next"]
            if bool(nxt["done"]):
                solved += int(bool(nxt["solved"]))
                break
            td = env.step_mdp(td)
        returns += total
    env.close()
    return solved / episodes, returns / episodes


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataset")
    p.add_argument("--task", default="lift")
    p.add_argument("--steps", type=int, default=30000)
    p.add_argument("--eval-every", type=int, default=10000)
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--weight", default="exp", choices=["exp", "binary"])
    p.add_argument("--beta", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", required=True)
    args = p.parse_args()

    import d3rlpy

    torch.set_num_threads(args.threads)
    d3rlpy.seed(args.seed)
    probe = make_env(args.task, obs="features", seed=0)
    num_props = probe.num_props
    low, high = probe.action_spec.space.low.numpy(), probe.action_spec.space.high.numpy()
    probe.close()
    ds = TrajectoryDataset(args.dataset, check_values=False)
    rows = ds.storage[:]
    x = observation(rows, num_props).numpy()
    dataset = to_d3rlpy(rows, x)
    hidden = [256, 256]
    crr = d3rlpy.algos.CRRConfig(
        batch_size=args.batch,
        gamma=0.99,
        actor_encoder_factory=d3rlpy.models.VectorEncoderFactory(hidden_units=hidden),
        critic_encoder_factory=d3rlpy.models.VectorEncoderFactory(
            hidden_units=hidden, use_layer_norm=True
        ),
        observation_scaler=d3rlpy.preprocessing.StandardObservationScaler(
            mean=x.mean(0), std=np.maximum(x.std(0), 1e-3)
        ),
        # the Jaco's joint-velocity bounds are not [-1, 1]: d3rlpy's tanh actor needs them
        action_scaler=d3rlpy.preprocessing.MinMaxActionScaler(minimum=low, maximum=high),
        weight_type=args.weight,
        beta=args.beta,
        advantage_type="mean",
        n_action_samples=4,
        target_update_type="soft",
        tau=0.005,
    ).create(device=False)
    crr.build_with_dataset(dataset)

    history, train_time = [], 0.0
    for step in range(1, args.steps + 1):
        start = time.perf_counter()
        crr.update(dataset.sample_transition_batch(args.batch))
        train_time += time.perf_counter() - start
        if step % args.eval_every == 0 or step == args.steps:
            rate, ret = evaluate(crr, args.task, args.eval_episodes, seed=1000)
            history.append({"step": step, "success_rate": rate, "return": ret})
            print(json.dumps(history[-1]), flush=True)
    out = {
        "dataset": args.dataset, "task": args.task, "steps": args.steps, "batch": args.batch,
        "weight": args.weight, "beta": args.beta, "seed": args.seed,
        "updates_per_s": args.steps / train_time, "evaluations": history,
    }  # fmt: skip
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"updates/s {out['updates_per_s']:.1f}; final success {history[-1]['success_rate']:.2f}")


if __name__ == "__main__":
    main()
