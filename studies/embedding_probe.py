"""How much of the task's state a frozen pixel encoder's embedding holds: a linear read-out.

    python studies/embedding_probe.py runs/capacity/lift/gt-both-dataset \
        --encoder runs/capacity/lift/encoder/reward=gt,supervision=episode,budget=1 \
        --encoder runs/capacity/lift/encoder-keypoints --out runs/capacity/lift/embedding_probe.json

For each encoder (an ``obs.encoder`` path: a reward run's model or an srl-encoder run), the
embedding cache of the dataset (computed when missing, as srl-train would), then a ridge
regression from the policy's pixel input (``pixel_embedding``, with and without ``proprio``)
to each of the dataset's ``features`` (the hidden object state a features policy reads), fitted
on four fifths of the episodes and scored by R² on the rest (episode ids ``% 5 == 0``). Rows:
the first prop's position and its position minus the grip point (what a grasp needs),
``proprio`` alone as the baseline. Constant columns (the goal point) are left out.

Reads the dataset's ``features``, which nothing that learns reads from a pixel dataset: this
is a diagnosis, not a learner.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from srl.data import TrajectoryDataset
from srl.data.embeddings import open_embeddings
from srl.envs.layout import PROP_GRIP
from srl.jobs.embeddings import embedding_cache

#: The first prop's features the table names (features' layout: srl.envs.layout).
GROUPS = {"prop position": slice(0, 3), "prop minus grip": PROP_GRIP}
RIDGE = 1e-3


def r2_scores(x: torch.Tensor, y: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
    """Per column of ``y``, R² on the ``test`` rows of a ridge fit on the others (both
    standardised on the fitted rows)."""
    fit = ~test
    x = (x - x[fit].mean(0)) / (x[fit].std(0) + 1e-6)
    y = (y - y[fit].mean(0)) / (y[fit].std(0) + 1e-6)
    x = torch.cat([x, torch.ones(len(x), 1)], dim=1)
    gram = x[fit].T @ x[fit] + RIDGE * len(x) * torch.eye(x.shape[1])
    weights = torch.linalg.solve(gram, x[fit].T @ y[fit])
    residual = y[test] - x[test] @ weights
    return 1 - residual.pow(2).mean(0) / y[test].var(0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dataset", type=Path, help="a both dataset (cameras and features)")
    parser.add_argument("--encoder", type=Path, action="append", required=True)
    parser.add_argument("--out", type=Path, help="write the scores as JSON here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    dataset = TrajectoryDataset(args.dataset, check_values=False)
    steps = dataset.storage.get(slice(None))
    features = steps.get("features").float()
    proprio = steps.get("proprio").float()
    test = steps.get("episode") % 5 == 0
    varying = features[~test].std(0) > 1e-6
    inputs = {"proprio": proprio}
    for encoder in args.encoder:
        cache, encoder_hash = embedding_cache(dataset, encoder)
        embedding = open_embeddings(cache, dataset, encoder_hash=encoder_hash)[0]
        embedding = embedding.get("pixel_embedding")[:].float()
        label = encoder.parent.name if encoder.name.startswith("reward=") else encoder.name
        inputs[label] = embedding
        inputs[f"{label} + proprio"] = torch.cat([embedding, proprio], dim=1)
    results = {}
    print(f"R² on held-out episodes ({int(test.sum())} of {len(test)} rows)")
    print(f"{'input':<30} " + " ".join(f"{g:>22}" for g in GROUPS))
    for name, x in inputs.items():
        scores = torch.full((features.shape[1],), float("nan"))
        scores[varying] = r2_scores(x, features[:, varying], test)
        groups = {g: scores[s].tolist() for g, s in GROUPS.items()}
        results[name] = {"dim": x.shape[1], "per_feature": scores.tolist(), "groups": groups}
        shown = " ".join(f"{' '.join(f'{v:.2f}' for v in vals):>22}" for vals in groups.values())
        print(f"{name:<30} {shown}")
    if args.out:
        args.out.write_text(
            json.dumps({"dataset": str(args.dataset), "results": results}, indent=1)
        )


if __name__ == "__main__":
    main()
