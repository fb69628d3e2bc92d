"""Per-variant episode counts and success of datasets made by ``srl-generate``.

    python scripts/behaviour_table.py data/lift-features-cpu-seed0 data/box-features-cpu-seed0

Prints a markdown table: for each dataset, each variant's solved/episodes (the hidden
``gt_solved``), its group, and its share of the steps in solved episodes.
"""

from __future__ import annotations

import argparse

import torch

from srl.data import TrajectoryDataset
from srl.data.behaviour import VARIANTS


def variant_rows(path: str) -> tuple[str, dict[str, tuple[int, int, int]]]:
    """``(task, {variant: (solved, episodes, steps in solved episodes)})``."""
    ds = TrajectoryDataset(path, with_ground_truth=True, check_values=False)
    starts = ds.episodes["start"].reshape(-1)
    variant = ds._storage.get(starts)["behaviour_variant"].reshape(-1)
    solved = ds.episodes["gt_solved"].reshape(-1).bool()
    length = ds.episodes["length"].reshape(-1)
    out = {}
    for i, spec in enumerate(VARIANTS.values()):
        mask = variant == i
        if mask.any():
            out[spec.name] = (
                int(solved[mask].sum()),
                int(mask.sum()),
                int(length[mask & solved].sum()),
            )
    return ds.manifest.task, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+")
    args = parser.parse_args()
    tables = [variant_rows(p) for p in args.datasets]
    names = [v.name for v in VARIANTS.values() if any(v.name in t for _, t in tables)]
    groups = {v.name: v.group for v in VARIANTS.values()}
    head = " | ".join(f"{task}: solved/episodes (steps of solved)" for task, _ in tables)
    print(f"| variant | group | {head} |")
    print("| --- | --- |" + " --- |" * len(tables))
    for name in names:
        cells = []
        for _, table in tables:
            if name in table:
                s, n, steps = table[name]
                total = sum(t[2] for t in table.values())
                cells.append(f"{s}/{n} ({steps / max(total, 1):.1%})")
            else:
                cells.append("-")
        print(f"| `{name}` | {groups[name]} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    torch.set_num_threads(1)
    main()
