"""Reward-training samples/s of srl's loop against a plain PyTorch loop, same net and batch.

Builds a synthetic features dataset (the real schema and writer), then, in one run and in
alternating blocks (so load drifts hit both alike), times ``srl.rewards.train_reward`` on
TGR's three pools against a hand-written loop: the same ``RewardHead`` on the same rows
preloaded as tensors, uniform indices, BCE, Adam. srl steps a fused Adam
(``srl.optim.adam``); the plain loop is timed twice, with ``torch.optim.Adam``'s default
and with ``fused=True``, so the ratio against the second is the loop alone.
Target: ratio >= 0.95.
Writes ``benchmarks/results/reward_training.json``.

    python benchmarks/reward_training.py [--steps 300] [--blocks 4] [--obs features|pixels]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from common import write_result
from tensordict import TensorDict

from srl.data import ShardWriter, TrajectoryDataset
from srl.rewards import NetReward, Pool, RowCache, TrainSettings, train_reward

LENGTH = 300


def synthetic_episode(g: torch.Generator, obs: str) -> dict:
    n = LENGTH
    state = {
        "proprio": torch.randn(n + 1, 36, generator=g),
        "features": torch.randn(n + 1, 22, generator=g),
    }
    if obs == "pixels":
        for key in ("pixels_front", "pixels_hand"):
            state[key] = torch.randint(0, 256, (n + 1, 64, 64, 3), dtype=torch.uint8, generator=g)
    flags = lambda: torch.zeros(n, 1, dtype=torch.bool)
    rows = TensorDict(
        {**{k: v[:-1] for k, v in state.items()}, "action": torch.zeros(n, 9),
         "expert_action": torch.zeros(n, 9), "step_count": torch.arange(n),
         "gt_success": flags(),
         "next": {"reward": torch.zeros(n, 1), "done": flags(), "terminated": flags(), "truncated": flags()}},
        batch_size=[n],
    )  # fmt: skip
    rows.get(("next", "done"))[-1] = True
    rows.get(("next", "truncated"))[-1] = True
    final = TensorDict({k: v[-1:] for k, v in state.items()}, batch_size=[1])
    info = TensorDict(
        {"length": torch.tensor([n]), "gt_solved": torch.zeros(1, dtype=torch.bool)}, [1]
    )
    return {"steps": rows, "final": final, "episodes": info}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--steps", type=int, default=300, help="steps per timed block")
    parser.add_argument("--blocks", type=int, default=4, help="blocks per side")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--obs", choices=("features", "pixels"), default="features")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = args.out or f"benchmarks/results/reward_training_{args.obs}.json"
    work = Path(tempfile.mkdtemp(prefix="srl-bench-"))
    try:
        writer = ShardWriter(work / "ds", shard_steps=20 * LENGTH)
        g = torch.Generator().manual_seed(0)
        for i in range(args.episodes):
            writer.add(i, synthetic_episode(g, args.obs))
        writer.finalise(
            task="synthetic", obs="both" if args.obs == "pixels" else "features", generator={}
        )
        ds = TrajectoryDataset(work / "ds")
        n = len(ds)
        rows = torch.arange(n)
        labels = (torch.rand(n, generator=g) < 0.05).float()
        third = n // 3  # TGR's three pools: early demo (0), late demo (1), unlabelled (0)
        pools = [Pool("early", rows[:third], torch.zeros(third)), Pool("late", rows[third : 2 * third], torch.ones(third)),
                 Pool("unlabelled", rows[2 * third :], torch.zeros(n - 2 * third))]  # fmt: skip
        keys = (
            ("pixels_front", "pixels_hand", "proprio")
            if args.obs == "pixels"
            else ("features", "proprio")
        )
        cache = RowCache(ds, rows, keys)
        features_dim = 22 if args.obs == "features" else None
        torch.manual_seed(0)
        srl_model = NetReward(args.obs, features_dim=features_dim)
        tensors = cache.tensors  # the same preloaded next observations
        settings = TrainSettings(steps=args.steps, batch_size=args.batch_size, eval_every=10**9,
                                 patience=0, progress=False)  # fmt: skip

        def plain_loop(fused: bool):
            torch.manual_seed(0)
            model = NetReward(args.obs, features_dim=features_dim)
            opt = torch.optim.Adam(model.parameters(), lr=3e-4, fused=fused or None)

            def block() -> None:
                model.train()
                for _ in range(args.steps):
                    idx = torch.randint(n, (args.batch_size,))
                    logits = model.logits(*(t[idx] for t in tensors)).reshape(-1)
                    loss = F.binary_cross_entropy_with_logits(logits, labels[idx])
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()

            return block

        sides = {
            "srl": lambda: train_reward(srl_model, pools, cache=cache, settings=settings),
            "plain": plain_loop(fused=False),
            "plain_fused": plain_loop(fused=True),
        }
        for block in sides.values():  # warm-up
            block()
        seconds = dict.fromkeys(sides, 0.0)
        for _ in range(args.blocks):
            for name, block in sides.items():
                start = time.perf_counter()
                block()
                seconds[name] += time.perf_counter() - start
        samples = args.blocks * args.steps * args.batch_size
        rate = {name: samples / t for name, t in seconds.items()}
        result = {
            "benchmark": "reward_training", "obs": args.obs, "rows": n,
            "batch_size": args.batch_size, "steps_per_block": args.steps, "blocks": args.blocks,
            "srl_samples_per_s": rate["srl"], "plain_samples_per_s": rate["plain"],
            "plain_fused_samples_per_s": rate["plain_fused"],
            "ratio": rate["srl"] / rate["plain"],
            "ratio_fused": rate["srl"] / rate["plain_fused"], "target": 0.95, "threads": 1,
        }  # fmt: skip
        print(
            f"reward training ({args.obs}, batch {args.batch_size}): srl.train_reward "
            f"{rate['srl']:,.0f} samples/s; plain PyTorch loop {rate['plain']:,.0f} "
            f"(ratio {result['ratio']:.3f}), with fused Adam {rate['plain_fused']:,.0f} "
            f"(ratio {result['ratio_fused']:.3f}); target >= 0.95"
        )
        write_result(result, out)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
