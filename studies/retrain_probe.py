"""A trained run's policy trained again on its own relabelled data, with the learned reward
thresholded (``[R >= tau]``, as ``reward.threshold`` relabels) and/or the agent's options
changed: what a learned reward's policy loses to (issue 19, box: TGR's reward at V AUC-PR
0.98 trains a 0% policy where GT's trains 24%).

    python studies/retrain_probe.py RUN_DIR --out runs/retrain/box-tgr-s0-t05 --threshold 0.5
    python studies/retrain_probe.py RUN_DIR --out runs/retrain/box-tgr-s0-xfit \
        --override agent.loss.num_qvalue_nets=2 --override agent.loss.critic_folds=2

``RUN_DIR`` is an ``srl-train`` run (a pipeline's ``<method>/train`` folder) whose
``train.dataset`` is a relabelled copy: its ``("next", "reward")`` holds R. This writes

- with ``--threshold``, ``OUT/dataset``: that copy with ``[R >= tau]``
  (``srl.rewards.relabel.relabel_dataset``; the other files hard-linked, the source never
  written), made once; without it the run's own dataset is read;
- ``OUT/train``: ``srl-train`` with the run's own config and the ``--override`` options
  (dot-list ``key=value``) on it, resumed when interrupted;
- its report evaluation, the pipeline's: final weights, ``--episodes`` episodes of env seed
  ``--seed`` (``eval_final_<N>ep_seed<S>.json`` in ``OUT/train``; one newer than the
  weights is read, not made again), and
  ``OUT/retrain_probe.json``.

Thresholding takes no reward model: the pipeline's relabel with ``reward.threshold``
computes the same R and thresholds it. Nothing here reads the hidden ground truth;
``studies/advantage_filter.py OUT/train`` then splits CRR's filter by it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from srl.data import TrajectoryDataset
from srl.data.schema import MANIFEST, Manifest
from srl.jobs.evaluate import evaluate_run, run_config
from srl.jobs.train import run_train
from srl.rewards.relabel import relabel_dataset

REWARD = ("next", "reward")


class StoredThreshold:
    """What :func:`relabel_dataset` asks of a transform: the dataset's own rewards,
    thresholded (no model: they are already R)."""

    model = None  # not a ground-truth model: the dataset is read as it is

    def __init__(self, threshold: float) -> None:
        if not 0.0 < threshold < 1.0:
            raise SystemExit(f"--threshold must lie in (0, 1), got {threshold}")
        self.threshold = threshold

    def relabel(self, dataset: TrajectoryDataset, batch_size=None) -> torch.Tensor:
        dataset.storage.sample_only([REWARD])
        rewards = dataset.storage.get(torch.arange(len(dataset))).get(REWARD).float()
        if rewards.min() < 0 or rewards.max() > 1:
            raise SystemExit(
                f"{dataset.root}: its rewards span [{rewards.min():.3g}, {rewards.max():.3g}], "
                "not a learned reward's [0, 1]: give the run of a learned reward."
            )
        return (rewards >= self.threshold).float().reshape(-1, 1)


def thresholded_copy(source: Path, dest: Path, threshold: float) -> Path:
    note = f"[R >= {threshold}] of {Manifest.read(source).content_hash}"
    if (dest / MANIFEST).exists():
        if Manifest.read(dest).generator.get("relabelled") != note:
            raise SystemExit(f"{dest} holds another copy; give another --out.")
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    relabel_dataset(StoredThreshold(threshold), TrajectoryDataset(source), dest, note=note)
    return dest


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--threshold", type=float, default=None, help="default: R itself")
    p.add_argument("--override", action="append", default=[], help="key=value, repeatable")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=3000, help="the pipeline's report_seed")
    args = p.parse_args()
    cfg = run_config(args.run_dir, args.override)
    dataset = Path(cfg.train.dataset)
    if args.threshold is not None:
        dataset = thresholded_copy(dataset, args.out / "dataset", args.threshold)
    cfg.train.dataset = str(dataset)
    cfg.resume = True  # an interrupted probe continues from its checkpoint
    train_dir = args.out / "train"
    final = train_dir / "final.pt"
    if not final.exists():
        run_train(cfg, train_dir)
    # these weights' own report, if made (as the pipeline's evaluate stage reuses one)
    report = evaluate_run(train_dir, episodes=args.episodes, seed=args.seed, reuse=True)
    summary = {
        "source_run": str(args.run_dir), "threshold": args.threshold,
        "overrides": args.override, "dataset": str(dataset),
        "success_rate": report["success_rate"], "return": report["return"],
        "episodes": args.episodes, "seed": args.seed,
    }  # fmt: skip
    (args.out / "retrain_probe.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
