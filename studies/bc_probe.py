"""Learnability probe: BC on a dataset's successful episodes, evaluated in the env.

The datasets issue's bar: BC trained on all successful episodes of a ``cpu`` dataset, with
their executed actions, must reach >= 70% success on lift and >= 50% on box (features).

    python studies/bc_probe.py data/lift-features-cpu-seed0
    python studies/bc_probe.py data/lift-features-cpu-seed0 --select-every 10000  # as run
    python studies/bc_probe.py data/box-features-cpu-seed0 --labels expert_action  # diagnosis
    python studies/bc_probe.py data/lift-features-cpu-seed0 --drop-codes 1,2,3,5  # diagnosis

Episodes are picked by the hidden ``gt_solved`` (the issue's definition of "successful").
Inputs: ``proprio`` + ``features``, standardised; targets: ``action`` (what ran) or
``expert_action``, scaled to [-1, 1] by the env's bounds; a 256-256 MLP with a tanh
output, MSE, Adam, batch 256, a fixed number of steps. With ``--select-every N`` the
policy is also evaluated every N steps on ``--select-episodes`` episodes of a separate
seed (2000) and the best checkpoint is kept (the final one otherwise). The deterministic
policy is evaluated on ``--eval-episodes`` episodes of ``make_env(task, seed=1000)``;
an episode counts as solved by ``td["next", "solved"][-1]``. Results go to stdout and to
``<out>`` (JSON, default ``runs/bc_probe/<dataset>-<labels>.json``; the weights beside it, ``.pt``).
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path

import torch
from torch import nn

from srl.data import EpisodeSubsetSampler, TrajectoryDataset
from srl.envs import hand_frame_terms, make_env

OBS = ("proprio", "features")


def inputs(td, props: int, hand_frame: bool) -> torch.Tensor:
    """The probe's input: proprio and features, optionally with hand-frame terms."""
    proprio, features = td["proprio"].float(), td["features"].float()
    parts = [proprio, features]
    if hand_frame:
        parts.append(hand_frame_terms(features, proprio, props))
    return torch.cat(parts, -1)


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataset")
    p.add_argument("--labels", default="action", choices=["action", "expert_action"])
    p.add_argument("--episodes", default="solved", choices=["solved", "all"])
    p.add_argument(
        "--drop-codes",
        default="",
        help="diagnosis: skip steps with these "
        "behaviour codes, e.g. 1,2,3,5 (slow, detour, pause, random)",
    )
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--depth", type=int, default=2, help="hidden layers")
    p.add_argument("--layer-norm", action="store_true", help="LayerNorm after each hidden layer")
    p.add_argument("--cosine", action="store_true", help="cosine learning-rate decay to 0")
    p.add_argument(
        "--ensemble",
        type=int,
        default=1,
        help="members, trained side by side on "
        "the same batches from their own initialisations; the policy acts with their mean",
    )
    p.add_argument(
        "--hand-frame",
        action="store_true",
        help="also feed each prop's rotation "
        "and every object/goal vector expressed in the hand's frame (computed from "
        "proprio and features: no new information, but what the expert's rotation "
        "and position errors are made of)",
    )
    p.add_argument(
        "--input-noise",
        type=float,
        default=0.0,
        help="Gaussian noise added to the "
        "standardised inputs during training (smooths the policy between states)",
    )
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--eval-seed", type=int, default=1000)
    p.add_argument("--select-every", type=int, default=0)
    p.add_argument("--select-episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None)
    return p.parse_args()


class Ensemble(nn.Module):
    """``k`` MLPs (``depth`` hidden ReLU layers, optional LayerNorm, tanh output) in batched
    matmuls. ``members(x)`` gives each one's action (k, batch, actions); ``forward`` their mean.
    Each member starts from its own initialisation (PyTorch's ``nn.Linear`` default).
    """

    def __init__(self, dim: int, actions: int, args) -> None:
        super().__init__()
        widths = [dim] + [args.hidden] * args.depth + [actions]
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for fan_in, fan_out in zip(widths[:-1], widths[1:]):
            layers = [nn.Linear(fan_in, fan_out) for _ in range(args.ensemble)]
            self.weights.append(nn.Parameter(torch.stack([layer.weight.T for layer in layers])))
            self.biases.append(nn.Parameter(torch.stack([layer.bias[None] for layer in layers])))
        self.layer_norm = args.layer_norm

    def members(self, x: torch.Tensor) -> torch.Tensor:
        k = self.weights[0].shape[0]
        h = x.reshape(1, -1, x.shape[-1]).expand(k, -1, -1)  # (k, batch, dim)
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b, h, w)
            if i < len(self.weights) - 1:
                if self.layer_norm:
                    h = nn.functional.layer_norm(h, h.shape[-1:])
                h = torch.relu(h)
        return torch.tanh(h).reshape(h.shape[0], *x.shape[:-1], h.shape[-1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.members(x).mean(0)


def make_net(dim: int, actions: int, args) -> Ensemble:
    return Ensemble(dim, actions, args)


@torch.no_grad()
def evaluate(net, norm, env, episodes: int, hand_frame: bool) -> tuple[float, list[int]]:
    """Success rate of the deterministic policy, and each episode's length."""
    mean, std, low, high = norm
    props = env.num_props

    def act(td):
        x = (inputs(td, props, hand_frame) - mean) / std
        td["action"] = low + (net(x) + 1) / 2 * (high - low)
        return td

    solved, lengths = 0, []
    for _ in range(episodes):
        td = env.rollout(400, act, break_when_any_done=True)
        solved += int(td["next", "solved"][-1].item())
        lengths.append(td.shape[0])
    return solved / episodes, lengths


def main():
    args = parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    ds = TrajectoryDataset(args.dataset, with_ground_truth=True)
    task, n = ds.manifest.task, ds.num_episodes
    solved = ds.episodes["gt_solved"].reshape(-1).bool()
    ids = torch.arange(n)[solved] if args.episodes == "solved" else torch.arange(n)
    rows = ds.episode_rows(ids)
    sampler = ds.subset_sampler(ids, seed=args.seed)
    if args.drop_codes:
        codes = ds.storage.get(rows)["behaviour_code"].reshape(-1)
        drop = torch.tensor([int(c) for c in args.drop_codes.split(",")])
        rows = rows[~torch.isin(codes, drop)]
        sampler = EpisodeSubsetSampler(rows, torch.Generator().manual_seed(args.seed))
    print(f"{task}: {len(ids)}/{n} episodes ({len(rows)} steps) for BC on {args.labels!r}")

    # Standardisation from the training rows; action scaling from the env's bounds.
    data = ds.storage.get(rows)
    env = make_env(task, obs="features", seed=args.eval_seed)
    props = env.num_props
    x_all = inputs(data, props, args.hand_frame)
    mean, std = x_all.mean(0), x_all.std(0).clamp_min(1e-3)
    low, high = env.action_spec.space.low, env.action_spec.space.high
    norm = (mean, std, low, high)

    # Batches come from the successful episodes only, through the dataset's sampler.
    train = TrajectoryDataset(
        args.dataset,
        batch_size=args.batch,
        with_ground_truth=True,
        check_values=False,
        sampler=sampler,
    )
    net = make_net(x_all.shape[-1], low.numel(), args)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, args.steps) if args.cosine else None

    select_env = make_env(task, obs="features", seed=2000) if args.select_every else None
    best, history, t0 = (-1.0, None, 0), [], time.time()
    for step in range(1, args.steps + 1):
        batch = train.sample()
        x = (inputs(batch, props, args.hand_frame) - mean) / std
        y = ((batch[args.labels] - low) / (high - low) * 2 - 1).clamp(-1, 1)
        if args.input_noise:
            x = x + args.input_noise * torch.randn_like(x)
        loss = ((net.members(x) - y) ** 2).mean()  # each member fits the labels
        opt.zero_grad()
        loss.backward()
        opt.step()
        if sched is not None:
            sched.step()
        if step % 5000 == 0:
            print(f"step {step}: loss {loss.item():.4f} ({time.time() - t0:.0f} s)")
        if args.select_every and step % args.select_every == 0:
            rate, _ = evaluate(net, norm, select_env, args.select_episodes, args.hand_frame)
            history.append({"step": step, "select_success": rate, "loss": loss.item()})
            print(f"  select: {rate:.2f} on {args.select_episodes} episodes (seed 2000)")
            if rate >= best[0]:
                best = (rate, copy.deepcopy(net.state_dict()), step)
    train_time = time.time() - t0
    if best[1] is not None:
        net.load_state_dict(best[1])

    t1 = time.time()
    rate, lengths = evaluate(net, norm, env, args.eval_episodes, args.hand_frame)
    result = {
        "task": task,
        "dataset": str(ds.root),
        "labels": args.labels,
        "drop_codes": args.drop_codes,
        "episodes_used": len(ids),
        "steps_used": len(rows),
        "dataset_episodes": n,
        "train_steps": args.steps,
        "batch": args.batch,
        "final_loss": loss.item(),
        "checkpoint_step": best[2] if best[1] is not None else args.steps,
        "select_history": history,
        "train_time_s": round(train_time, 1),
        "eval_seed": args.eval_seed,
        "eval_episodes": args.eval_episodes,
        "success_rate": rate,
        "solved": round(rate * args.eval_episodes),
        "eval_time_s": round(time.time() - t1, 1),
    }
    print(json.dumps(result, indent=2))
    tag = "-drop" + args.drop_codes.replace(",", "") if args.drop_codes else ""
    out = Path(args.out or f"runs/bc_probe/{ds.root.name}-{args.labels}{tag}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    torch.save({"net": net.state_dict(), "norm": norm, "args": vars(args)}, out.with_suffix(".pt"))


if __name__ == "__main__":
    main()
