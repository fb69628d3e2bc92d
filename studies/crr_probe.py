"""CRR-GT probe: CRRLoss on a features dataset relabelled with the ground-truth reward.

An experiment script, not library code: it reads the hidden ``gt_success`` to relabel
``("next", "reward")`` (the ``gt`` reward method of srl.rewards does this in the
pipeline) and, for ``--method bc-success``, ``gt_solved`` to pick BC's episodes.

    python studies/crr_probe.py data/lift-features-cpu-seed0 --weight exp --steps 30000
    python studies/crr_probe.py data/lift-features-cpu-seed0 --method bc-success

Every ``--eval-every`` steps the deterministic actor (and CWP) is evaluated on
``--eval-episodes`` episodes of ``make_env(task, seed=1000)``. JSON goes to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from torchrl.objectives import HardUpdate, SoftUpdate

from srl.data import TrajectoryDataset
from srl.envs import make_env
from srl.evaluation import evaluate
from srl.nets import make_actor, make_critic, make_encoder
from srl.objectives import ActorPolicy, BCLoss, CriticWeightedPolicy, CRRConfig, CRRLoss


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataset")
    p.add_argument("--method", default="crr", choices=["crr", "bc-success", "bc-all"])
    p.add_argument("--weight", default="exp", choices=["exp", "binary", "bc"])
    p.add_argument("--advantage", default="mean", choices=["mean", "max"])
    p.add_argument("--beta", type=float, default=1.0)
    p.add_argument("--critic", default="scalar", choices=["scalar", "categorical"])
    p.add_argument("--v-max", type=float, default=25.0)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--target", default="soft", choices=["soft", "hard"])
    p.add_argument("--tau", type=float, default=0.005)
    p.add_argument("--hard-interval", type=int, default=100)
    p.add_argument("--eval-every", type=int, default=10_000)
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--eval-seed", type=int, default=1000)
    p.add_argument("--cwp", action="store_true", help="also evaluate CWP (argmax of 8)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None)
    return p.parse_args()


def main():
    args = parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    ds = TrajectoryDataset(args.dataset, with_ground_truth=True, check_values=False)
    task = ds.manifest.task
    sampler = None
    if args.method == "bc-success":
        solved = ds.episodes["gt_solved"].reshape(-1).bool()
        sampler = ds.subset_sampler(torch.arange(ds.num_episodes)[solved], seed=args.seed)
    train = TrajectoryDataset(
        args.dataset,
        batch_size=args.batch,
        with_ground_truth=True,
        check_values=False,
        sampler=sampler,
    )
    stats = ds.storage.get(torch.randint(len(ds), (50_000,)))
    x = torch.cat([stats["features"], stats["proprio"]], -1)
    env = make_env(task, obs="features", seed=args.eval_seed)
    low, high = env.action_spec.space.low, env.action_spec.space.high

    encoder = make_encoder("features", features_dim=stats["features"].shape[-1], embed_dim=None)
    encoder.module.set_normalization(x.mean(0), x.std(0))
    dim, h = encoder.module.out_dim, (args.hidden, args.hidden)
    actor = make_actor(dim, low, high, hidden_dims=h)
    kwargs = {"num_atoms": 51, "v_min": 0.0, "v_max": args.v_max} if args.critic != "scalar" else {}
    critic = make_critic(dim, low.numel(), head=args.critic, hidden_dims=h, **kwargs)
    weight = "bc" if args.method != "crr" else args.weight
    if args.method == "crr":
        config = CRRConfig(weight=weight, advantage=args.advantage, beta=args.beta)
        loss = CRRLoss(actor, critic, encoder_network=encoder, config=config)
        loss.make_value_estimator(gamma=args.gamma)
        if args.target == "soft":
            updater = SoftUpdate(loss, tau=args.tau)
        else:
            updater = HardUpdate(loss, value_network_update_interval=args.hard_interval)
    else:
        loss, updater = BCLoss(actor, encoder_network=encoder), None
    opt = torch.optim.Adam(loss.parameters(), lr=args.lr)

    data_proprio = stats["proprio"].shape[-1]

    def adapt(td):
        # The env gained finger velocities (proprio 33 -> 36, inserted at 21:24) after
        # this dataset was written: show the policy the layout it was trained on.
        proprio = td["proprio"]
        if proprio.shape[-1] == data_proprio + 3:
            td = td.clone(False)
            td["proprio"] = torch.cat([proprio[..., :21], proprio[..., 24:]], -1)
        return td

    actor_policy = ActorPolicy(loss)

    def policy(td):
        td["action"] = actor_policy(adapt(td))["action"]
        return td

    cwp_inner = (
        CriticWeightedPolicy(loss, num_samples=8, selection="argmax")
        if args.method == "crr"
        else None
    )

    def cwp(td):
        td["action"] = cwp_inner(adapt(td))["action"]
        return td

    history, t0 = [], time.time()
    train_time = 0.0
    for step in range(1, args.steps + 1):
        batch = train.sample()
        batch["next", "reward"] = batch["gt_success"].float()
        out = loss(batch)
        opt.zero_grad()
        sum(v for k, v in out.items() if k.startswith("loss")).backward()
        opt.step()
        if updater is not None:
            updater.step()
        if step % 2000 == 0:
            print(
                f"step {step}: "
                + " ".join(f"{k} {v.item():.3f}" for k, v in out.items())
                + f" ({time.time() - t0:.0f} s)",
                flush=True,
            )
        if step % args.eval_every == 0 or step == args.steps:
            train_time += time.time() - t0
            entry = {"step": step}
            use_cwp = args.cwp and args.method == "crr"
            for name, pol in (("actor", policy), *((("cwp", cwp),) if use_cwp else ())):
                env = make_env(task, obs="features", seed=args.eval_seed)
                r = evaluate(pol, env, args.eval_episodes)
                entry[name] = r.success_rate
                env.close()
            history.append(entry)
            print("  eval", entry, flush=True)
            t0 = time.time()
    result = {
        "args": vars(args),
        "history": history,
        "train_time_s": train_time,
        "updates_per_s": args.steps / train_time,
    }
    out = Path(args.out or f"runs/crr_probe/{args.method}-{weight}-s{args.seed}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
