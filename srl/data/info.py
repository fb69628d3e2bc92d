"""Statistics of a dataset, a PNG montage of successful and failed episodes, and a table of
each behaviour variant's episodes and success.

The montage and the variant table read the hidden ground truth (``gt_solved``), which is
what a dataset inspection is for; nothing that learns may do so.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from srl.data.behaviour import VARIANTS  # noqa: E402
from srl.data.dataset import TrajectoryDataset  # noqa: E402
from srl.data.storage import DatasetError  # noqa: E402
from srl.envs.layout import PIXEL_KEYS  # noqa: E402

__all__ = ["VariantCount", "behaviour_table", "montage", "statistics", "variant_counts"]


def statistics(ds: TrajectoryDataset) -> dict:
    """Counts, success fraction, lengths and success by quarter of the generation order."""
    episodes = ds._episodes
    lengths = episodes.get("length").numpy()
    solved = episodes.get("gt_solved").numpy().astype(bool).reshape(-1)
    quarters = np.array_split(np.argsort(episodes.get("generator_index").numpy()), 4)
    return {
        "path": str(ds.root),
        "task": ds.manifest.task,
        "obs": ds.manifest.obs,
        "episodes": ds.num_episodes,
        "steps": ds.manifest.steps,
        "success_fraction": float(solved.mean()),
        "success_by_quarter": [
            float(solved[q].mean()) if len(q) else float("nan") for q in quarters
        ],
        "length_mean": float(lengths.mean()),
        "length_min": int(lengths.min()),
        "length_max": int(lengths.max()),
        "bytes_on_disk": sum(p.stat().st_size for p in ds.root.rglob("*") if p.is_file()),
        "content_hash": ds.manifest.content_hash,
    }


def montage(
    ds: TrajectoryDataset, path: Path, *, per_group: int = 3, frames: int = 6, seed: int = 0
) -> None:
    """Writes frames of ``per_group`` successful and failed episodes, and a length histogram."""
    episodes = ds._episodes
    solved = episodes.get("gt_solved").reshape(-1).bool()
    rng = np.random.default_rng(seed)
    groups = {}
    for name, mask in (("solved", solved), ("failed", ~solved)):
        ids = mask.nonzero().reshape(-1).numpy()
        groups[name] = (
            rng.choice(ids, size=min(per_group, len(ids)), replace=False) if len(ids) else []
        )
    rows = [(name, int(i)) for name, ids in groups.items() for i in ids]
    has_pixels = all(key in ds.obs_keys for key in PIXEL_KEYS)
    fig = plt.figure(figsize=(2 * frames, 1.2 * (2 * len(rows) + 2.5)), constrained_layout=True)
    grid = fig.add_gridspec(max(len(rows), 1) + 1, 1, height_ratios=[2] * max(len(rows), 1) + [2.5])
    for r, (name, episode) in enumerate(rows):
        ax = fig.add_subplot(grid[r])
        length = int(episodes.get("length")[episode])
        if has_pixels:
            ep = ds.episode(episode)
            steps = np.linspace(0, length - 1, frames).round().astype(int)
            cols = [
                torch.cat([ep.get(("next", key))[t] for key in PIXEL_KEYS]).numpy() for t in steps
            ]
            ax.imshow(np.concatenate(cols, axis=1))
            ax.set_xticks([(i + 0.5) * 64 for i in range(frames)], [f"t={t + 1}" for t in steps])
        ax.set_yticks([])
        ax.set_title(f"{name}: episode {episode} ({length} steps; front over in-hand)", fontsize=9)
    hist = fig.add_subplot(grid[-1])
    lengths = episodes.get("length").numpy()
    bins = np.linspace(0, max(lengths.max(), 1), 30)
    hist.hist(
        [lengths[solved.numpy()], lengths[~solved.numpy()]],
        bins=bins,
        stacked=True,
        label=["solved", "failed"],
    )
    hist.set_xlabel("episode length (steps)")
    hist.set_ylabel("episodes")
    hist.legend()
    hist.set_title(
        f"{ds.manifest.task}: {ds.num_episodes} episodes, {float(solved.float().mean()):.0%} solved"
    )
    fig.savefig(path, dpi=80)
    plt.close(fig)


@dataclass(frozen=True)
class VariantCount:
    """One behaviour variant's episodes in a dataset.

    Attributes:
        solved: episodes that end solved (the hidden ``gt_solved``).
        episodes: episodes the variant ran.
        solved_steps: steps in its solved episodes (what a success-filtered BC trains on).
    """

    solved: int
    episodes: int
    solved_steps: int


def variant_counts(ds: TrajectoryDataset) -> dict[str, VariantCount]:
    """Per behaviour variant that ran in ``ds``, in :data:`~srl.data.behaviour.VARIANTS` order.

    An episode's variant is its first step's ``behaviour_variant`` (an index into
    ``VARIANTS``; all steps of an episode share it).

    Raises:
        DatasetError: ``ds`` has no ``behaviour_variant`` (it was not made with a
            ``BehaviourMix``).
    """
    if "behaviour_variant" not in ds._steps.keys():
        raise DatasetError(f"{ds.root}: no behaviour_variant (not made with a BehaviourMix).")
    episodes = ds._episodes
    starts = episodes.get("start").reshape(-1)
    variant = torch.as_tensor(ds._steps.get("behaviour_variant")[starts]).reshape(-1)
    solved = episodes.get("gt_solved").reshape(-1).bool()
    length = episodes.get("length").reshape(-1)
    out = {}
    for i, name in enumerate(VARIANTS):
        mask = variant == i
        if mask.any():
            out[name] = VariantCount(
                solved=int(solved[mask].sum()),
                episodes=int(mask.sum()),
                solved_steps=int(length[mask & solved].sum()),
            )
    return out


def behaviour_table(datasets: Sequence[TrajectoryDataset]) -> str:
    """A markdown table: a row per variant (and its group), a column per dataset.

    Each cell is ``solved/episodes (share)``, the share being the variant's part of the
    dataset's steps in solved episodes (left out when none of its episodes is solved); ``-``
    where the variant did not run. Columns are named by task, or by directory where two
    datasets share a task.

    Raises:
        DatasetError: a dataset made without a ``BehaviourMix``.
    """
    counts = [variant_counts(ds) for ds in datasets]
    tasks = [ds.manifest.task for ds in datasets]
    names = [
        ds.root.name if tasks.count(ds.manifest.task) > 1 else ds.manifest.task for ds in datasets
    ]
    lines = [
        "| variant | group | "
        + " | ".join(f"{name}: solved/episodes (share)" for name in names)
        + " |",
        "| --- | --- |" + " --- |" * len(datasets),
    ]
    for variant in VARIANTS.values():
        if not any(variant.name in table for table in counts):
            continue
        cells = []
        for table in counts:
            count = table.get(variant.name)
            total = sum(c.solved_steps for c in table.values())
            if count is None:
                cells.append("-")
            elif count.solved:
                cells.append(f"{count.solved}/{count.episodes} ({count.solved_steps / total:.1%})")
            else:
                cells.append(f"0/{count.episodes}")
        lines.append(f"| `{variant.name}` | {variant.group} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
