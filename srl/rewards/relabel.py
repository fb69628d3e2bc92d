"""A relabelled copy of a dataset: the same files, with ``("next", "reward")`` from a model.

Unchanged files are hard-linked (copied across file systems), so a copy of a pixel
dataset costs one reward column; the source is never written (datasets open read-only,
and the reward file is a new one, not written through the link).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import torch

from srl.data import TrajectoryDataset
from srl.data.schema import MANIFEST, Manifest, key_file
from srl.data.storage import PARTS, content_hash, file_record, load_part, part_rows
from srl.data.writer import DestinationError
from srl.rewards.ground_truth import (
    GROUND_TRUTH_MODELS,
    GT_KEY,
    GroundTruthReward,
    ground_truth_dataset,
)
from srl.rewards.transform import RewardRelabel

__all__ = ["ground_truth_relabelled", "relabel_dataset", "source_for"]


def source_for(transform: RewardRelabel, dataset: TrajectoryDataset) -> TrajectoryDataset:
    """The dataset to read for ``transform``: with its ground truth for the models that read
    it (:data:`~srl.rewards.ground_truth.GROUND_TRUTH_MODELS`) only."""
    if isinstance(transform.model, GROUND_TRUTH_MODELS):
        return ground_truth_dataset(dataset)
    return dataset


def _link_or_copy(src: str, dst: str) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def _refuse_foreign(path: Path) -> None:
    """Raises unless ``path`` is absent or a dataset (or a dataset copy in progress)."""
    if not (path.exists() or path.is_symlink()):
        return
    if (
        path.is_dir()
        and not path.is_symlink()
        and {e.name for e in path.iterdir()} <= {MANIFEST, *PARTS}
    ):
        return
    raise DestinationError(
        f"{path} exists and is not a dataset; a relabelled copy never replaces it: move it "
        "away, or choose another destination."
    )


def _relabelled_note(transform: RewardRelabel, note: str) -> str:
    note = note or transform.model.kind
    return note if transform.threshold is None else f"{note} [R>={transform.threshold:g}]"


def relabel_dataset(
    transform: RewardRelabel,
    source: str | Path | TrajectoryDataset,
    dest: str | Path,
    *,
    batch_size: int | None = None,
    note: str = "",
) -> TrajectoryDataset:
    """Writes ``dest``, a copy of ``source`` whose ``("next", "reward")`` is the model's.

    The rewards are computed over every row in batched no-grad chunks
    (:meth:`RewardRelabel.relabel`); the manifest gets the new content hash and
    ``generator["relabelled"] = note`` (by default the model's kind), followed by the
    threshold where the transform applies one (``"tgr [R>=0.5]"``).

    Returns:
        ``dest`` opened as a :class:`TrajectoryDataset`.
    """
    dataset = source if isinstance(source, TrajectoryDataset) else TrajectoryDataset(source)
    src, dest = dataset.root, Path(dest)
    rewards = transform.relabel(source_for(transform, dataset), batch_size=batch_size)
    tmp = Path(f"{dest}.tmp")
    _refuse_foreign(tmp)
    _refuse_foreign(dest)
    shutil.rmtree(tmp, ignore_errors=True)
    own = {MANIFEST, *PARTS}  # not what else lies beside them (a montage, say)
    shutil.copytree(
        src, tmp, copy_function=_link_or_copy,
        ignore=lambda d, names: [n for n in names if Path(d) == src and n not in own],
    )  # fmt: skip
    # Files that change are unlinked first: writing through a hard link would change the source.
    reward_file = tmp / "steps" / "next" / "reward.memmap"
    reward_file.unlink()
    out = np.memmap(reward_file, dtype=np.float32, mode="w+", shape=(len(rewards), 1))
    out[:] = rewards.numpy()
    out.flush()
    del out
    manifest = Manifest.read(tmp)
    (tmp / MANIFEST).unlink()
    parts = [(p, load_part(tmp, p, manifest.keys[p], part_rows(manifest, p))) for p in PARTS]
    manifest.content_hash = content_hash(parts)
    manifest.files[key_file("steps", "next.reward")] = file_record(reward_file)
    manifest.generator = {**manifest.generator, "relabelled": _relabelled_note(transform, note)}
    manifest.write(tmp)
    shutil.rmtree(dest, ignore_errors=True)
    os.replace(tmp, dest)
    relabelled = TrajectoryDataset(dest, check_values=False)
    check = relabelled.storage.get(torch.arange(min(8, len(rewards)))).get(("next", "reward"))
    if not torch.allclose(check, rewards[: len(check)]):
        raise RuntimeError(f"{dest}: the written rewards do not read back.")
    return relabelled


def ground_truth_relabelled(
    source: str | Path | TrajectoryDataset, dest: str | Path | None = None
) -> TrajectoryDataset:
    """``source`` with ``("next", "reward")`` = the gt model's reward (CRR-GT's data).

    ``source`` itself when its rewards already are the ground truth; otherwise a relabelled
    copy at ``dest`` (default ``<source's parent>/relabelled/<source's name>-gt``), made
    once and reused while it records ``source``'s content hash.
    """
    dataset = source if isinstance(source, TrajectoryDataset) else TrajectoryDataset(source)
    rows = ground_truth_dataset(dataset).storage.get(slice(None))
    if torch.equal(rows.get(("next", "reward")), rows.get(GT_KEY).float()):
        return dataset
    root = dataset.root
    dest = Path(dest) if dest is not None else root.parent / "relabelled" / f"{root.name}-gt"
    note = f"gt of {dataset.manifest.content_hash}"
    if (dest / MANIFEST).exists() and Manifest.read(dest).generator.get("relabelled") == note:
        return TrajectoryDataset(dest, check_values=False)
    dest.parent.mkdir(parents=True, exist_ok=True)
    return relabel_dataset(RewardRelabel(GroundTruthReward()), dataset, dest, note=note)
