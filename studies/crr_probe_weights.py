"""Diagnosis: does a trained CRR critic tell the successful episodes' actions from the rest?

Loads an ``srl-train`` run's ``final.pt``, samples transitions, and reports the CRR
advantage and weight ``f`` separately on steps of solved and of failed episodes (read
from the hidden ``gt_solved``: an experiment script, not library code). It reads
``CRRLoss``'s private steps (``_embed``, ``_dist``, ``_advantage``, ``_weight_fn``, ``_q``):
the per-row advantages and weights the loss only reports as means.

    python studies/crr_probe_weights.py runs/srl-train/lift-gt-crr_binary_hard-s0 \
        --dataset runs/relabelled/lift-features-cpu-seed0-gt
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import torch

from srl.config import validate
from srl.data import TrajectoryDataset
from srl.envs import make_env
from srl.jobs.evaluate import run_config
from srl.jobs.train import build, policy_transform


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--dataset", required=True)
    p.add_argument("--rows", type=int, default=4096)
    p.add_argument("--betas", default="1,0.1,0.03,0.01", help="also: exp weights at these β")
    args = p.parse_args()
    torch.set_num_threads(1)
    run = Path(args.run)
    cfg = run_config(run, ["train.logger=none"])  # the run's own command line
    with tempfile.TemporaryDirectory() as scratch:
        _, agent = build(cfg, Path(scratch))
    agent.loss.load_state_dict(torch.load(run / "final.pt", weights_only=True))
    ds = TrajectoryDataset(args.dataset, with_ground_truth=True, check_values=False)
    solved = ds.episodes.get("gt_solved").reshape(-1).bool()
    rows = torch.randint(len(ds), (args.rows,), generator=torch.Generator().manual_seed(0))
    batch = ds.storage.get(rows)
    schemas = validate(cfg)
    probe = make_env(schemas["task"].name)
    transform = policy_transform(schemas["agent"], schemas["obs"].policy, probe.num_props)
    probe.close()
    if transform is not None:  # e.g. HandFrame: the inputs the run's batches carried
        batch = transform(batch)
    if agent.loss.needs_return_to_go:  # advantage_q=return: A reads the logged G_t
        batch.set("return_to_go", ds.returns_to_go(cfg.gamma)[rows].unsqueeze(-1))
    in_solved = solved[batch.get("episode").reshape(-1)]
    loss = agent.loss.eval()
    with torch.no_grad():
        embedded = loss._embed(batch)
        dist = loss._dist(embedded, loss.actor_network_params)
        advantage = loss._advantage(embedded, dist)
        weight = loss._weight_fn(
            advantage, beta=loss.config.beta, max_weight=loss.config.max_weight
        )
        q = loss._q(embedded, batch.get("action"), loss.qvalue_network_params).mean(0)
    out = {}
    for name, mask in (("solved", in_solved), ("failed", ~in_solved)):
        out[name] = {
            "rows": int(mask.sum()), "q_mean": float(q[mask].mean()),
            "advantage_mean": float(advantage[mask].mean()),
            "weight_mean": float(weight[mask].mean()),
            "weight_share": float(weight[mask].sum() / weight.sum()),
        }  # fmt: skip
    for beta in (float(b) for b in args.betas.split(",")):
        w = (advantage / beta).clamp(max=torch.log(torch.tensor(20.0))).exp()
        out[f"exp_beta={beta}_solved_share"] = float(w[in_solved].sum() / w.sum())
    out["binary_solved_share"] = float((advantage > 0)[in_solved].sum() / (advantage > 0).sum())
    out["solved_share_of_rows"] = float(in_solved.float().mean())
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
