"""What CRR's binary filter keeps: a trained CRR run's advantages on its own training batches,
split by whether the step's episode was solved (issue 18: why CRR-GT trails BC-solved).

    python studies/advantage_filter.py runs/capacity/box/crr_gt-512x3-s0 [RUN_DIR ...]
    python studies/advantage_filter.py RUN --weights checkpoints/eval_step_10000.pt

For each run: its final weights, the batches its own srl-train config samples (its
dataset, batch size and transforms; ``--batches`` of them, torch seed 0), and per batch
the loss's advantage ``Â`` (:meth:`srl.objectives.CRRLoss._advantage`, as the actor loss
computes it), the logged return-to-go ``G`` and the episode's hidden ``gt_solved``. Printed
and written beside the run as ``advantage_filter.json`` (``advantage_filter_<weights>.json``
for other weights), for the solved and the failed
episodes' steps: their share of the batches, the share with ``1[Â > 0]`` (what the binary
filter keeps), the mean ``G``, ``Â`` and ``|Â|``. Reads the hidden ground truth on purpose.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import torch

from srl.data import TrajectoryDataset
from srl.jobs.evaluate import load_weights, run_config
from srl.jobs.train import build

OUTPUT = "advantage_filter.json"


@torch.no_grad()
def probe(run_dir: Path, batches: int, weights: str = "final.pt") -> dict:
    cfg = run_config(run_dir)
    with tempfile.TemporaryDirectory() as scratch:  # one build: sampling hooks and agent
        trainer, agent = build(cfg, Path(scratch))
    loss = load_weights(agent, run_dir / weights, run_dir).loss
    if not hasattr(loss, "_advantage"):
        raise SystemExit(f"{run_dir}: a {cfg.agent.name} run has no CRR advantage")
    trainer.dataset.storage.sample_only(None)  # every key: the batches' episode ids too
    solved = TrajectoryDataset(cfg.train.dataset, with_ground_truth=True, check_values=False)
    solved = solved.episodes.get("gt_solved").reshape(-1).bool()
    torch.manual_seed(0)
    advantage, returns, in_solved = [], [], []
    for _ in range(batches):
        batch = None
        for op, kwargs in trainer._process_optim_batch_ops:  # the run's own sampling
            batch = op(batch, **kwargs)
        embedded = loss._embed(batch)
        dist = loss._dist(loss._route(embedded, "actor"), loss.actor_network_params)
        advantage.append(loss._advantage(loss._route(embedded, "critic"), dist).float())
        returns.append(loss._return_to_go(embedded).reshape(-1).float())
        in_solved.append(solved[batch.get("episode").reshape(-1)])
    advantage, returns, in_solved = map(torch.cat, (advantage, returns, in_solved))
    out = {"run_dir": str(run_dir), "weights": str(weights), "steps": len(advantage),
           "batches": batches}  # fmt: skip
    for name, mask in (("solved", in_solved), ("failed", ~in_solved)):
        a = advantage[mask]
        if not len(a):  # no such step in the batches
            out[name] = {"share": 0.0, "kept": None, "mean_return": None,
                         "mean_advantage": None, "mean_abs_advantage": None}  # fmt: skip
            continue
        out[name] = {
            "share": float(mask.float().mean()), "kept": float((a > 0).float().mean()),
            "mean_return": float(returns[mask].mean()), "mean_advantage": float(a.mean()),
            "mean_abs_advantage": float(a.abs().mean()),
        }  # fmt: skip
    out["kept"] = float((advantage > 0).float().mean())
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--batches", type=int, default=8)
    parser.add_argument(
        "--weights", default="final.pt",
        help="relative to each run: final.pt or checkpoints/eval_step_<N>.pt",
    )  # fmt: skip
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    for run in args.runs:
        result = probe(run, args.batches, args.weights)
        name = (
            OUTPUT
            if args.weights == "final.pt"
            else f"advantage_filter_{Path(args.weights).stem}.json"
        )
        (run / name).write_text(json.dumps(result, indent=1))
        parts = [
            f"{name} steps {100 * r['share']:.1f}%: kept {100 * r['kept']:.1f}%, mean G "
            f"{r['mean_return']:.2f}, mean |A| {r['mean_abs_advantage']:.3f}"
            if r["kept"] is not None
            else f"{name} steps: none"
            for name, r in ((n, result[n]) for n in ("solved", "failed"))
        ]
        print(f"{run}: " + "; ".join(parts), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
