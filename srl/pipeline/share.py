"""Stage outputs shared between job folders (``pipeline.share=DIR``): a stage is computed once.

A stage's ``done.json`` hash covers everything that decides its output (its configuration,
the upstream stage's hash, the dataset's content hash, the code), so two job folders whose
stage has the same hash would compute the same output. The paper's figures overlap in this
way: Fig. 5's reward models at one learning rate are Fig. 3's selection candidates, a cell
relabelled with ``[R >= 0.5]`` trains the reward model of its R cell, the supplementary
budgets' 1x cells are Fig. 4's. With ``pipeline.share=DIR`` each finished stage leaves an
entry ``DIR/<stage>/<hash>.json`` naming its folder, and a job about to run a stage of that
hash copies that folder instead: files copied, except the relabelled dataset's, which are
hard links (datasets are never written in place, and a relabelled copy is hard links to
its source already).

An entry is a pointer, not a trusted output: it is used only while the folder it names holds
a ``done.json`` of the same hash; an entry that does not (the folder removed, or run again
with other settings) is ignored and the stage runs. The copy's ``done.json`` says where it
came from (``shared_from``) and holds the copy's own seconds, so a study's compute table
counts the work once.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

from srl.pipeline.cache import is_done, read_marker

__all__ = ["HEADS", "SHARED_STAGES", "SharedOutputs"]

#: The reward heads' entries, ``DIR/reward-heads/<key>.json``: a finished reward stage's
#: head checkpoints, by the key of everything that decides them (the reward stage's hash
#: without ``iterations`` and ``combine``: :meth:`srl.pipeline.stages.RewardStage.heads_key`).
#: TGR-i after 1 and after 3 refinement iterations (Fig. 6) train the same heads A0 ... B1;
#: the second copies them and trains only what the first did not.
HEADS = "reward-heads"

#: The stages whose whole output is their folder (the evaluate stage writes into the train
#: stage's folder and the method's, the ope stage reads the train stage's: not shared).
SHARED_STAGES: tuple[str, ...] = ("annotate", "reward", "relabel", "train")
#: Under these folders of a stage's output, files are hard-linked, not copied.
LINKED = {"relabel": ("dataset",)}


class SharedOutputs:
    """The entries of one ``pipeline.share`` folder."""

    def __init__(self, root: str | Path):
        self.root = Path(root).resolve()

    def _entry(self, stage: str, digest: str) -> Path:
        return self.root / stage / f"{digest}.json"

    def find(self, stage: str, digest: str, out: Path) -> Path | None:
        """The folder of a finished ``stage`` of hash ``digest`` other than ``out``, or ``None``."""
        if stage not in SHARED_STAGES:
            return None
        try:
            entry = json.loads(self._entry(stage, digest).read_text())
        except (OSError, UnicodeDecodeError, ValueError):
            return None
        source = entry.get("out") if isinstance(entry, dict) else None
        if not isinstance(source, str):
            return None
        source = Path(source)
        if source.resolve() == Path(out).resolve() or not is_done(source, digest):
            return None
        return source

    def copy(self, stage: str, source: Path, out: Path) -> float:
        """Copies ``source`` to ``out`` (which must not exist); returns the seconds taken."""
        start = time.perf_counter()
        linked = tuple(source / name for name in LINKED.get(stage, ()))

        def copy_file(src: str, dst: str) -> None:
            if any(Path(src).is_relative_to(folder) for folder in linked):
                os.link(src, dst)
            else:
                shutil.copy2(src, dst)

        def markers(folder: str, names: list[str]) -> list[str]:
            # the copy's done.json is written afresh; a started.json is no output
            top = Path(folder) == source
            return [n for n in names if top and n in ("done.json", "started.json")]

        shutil.copytree(source, out, copy_function=copy_file, ignore=markers)
        return time.perf_counter() - start

    def add(self, stage: str, digest: str, out: Path) -> None:
        """Records ``out`` as the folder of ``stage``'s output of hash ``digest`` (a folder
        already recorded and still done keeps its entry)."""
        if stage not in SHARED_STAGES or self.find(stage, digest, out) is not None:
            return  # another finished folder holds it already
        _write_entry(self._entry(stage, digest), {"out": str(Path(out).resolve())})

    def add_heads(self, key: str, out: Path, checkpoints: Path) -> None:
        """Records the head checkpoints of the finished reward stage ``out`` (whose
        ``done.json`` holds ``heads_key``) under ``key``; the last one recorded wins."""
        data = {"out": str(Path(out).resolve()), "checkpoints": str(Path(checkpoints).resolve())}
        _write_entry(self.root / HEADS / f"{key}.json", data)

    def seed_heads(self, key: str, out: Path, checkpoints: Path) -> list[str]:
        """Copies into ``checkpoints`` (a reward stage about to run in ``out``) the head
        checkpoints recorded under ``key`` that it does not hold yet; returns their names.

        An entry is a pointer, not a trusted output: it is used only while the folder it
        names is finished (``done.json``) with this very ``heads_key``, and is not ``out``.
        A head's checkpoint name says which head it is (its tag, or what the method names
        it: :meth:`srl.rewards.training.HeadTrainer.train`), so a copied checkpoint is the
        head this stage would train, finished; the stage resumes each from it.
        """
        try:
            entry = json.loads((self.root / HEADS / f"{key}.json").read_text())
            source, saved = Path(entry["out"]), Path(entry["checkpoints"])
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
            return []
        done = read_marker(source)
        if (
            source.resolve() == Path(out).resolve()
            or not isinstance(done, dict)
            or done.get("heads_key") != key
            or not saved.is_relative_to(source)
        ):
            return []
        Path(checkpoints).mkdir(parents=True, exist_ok=True)
        copied = []
        for path in sorted(saved.glob("*.pt")):
            target = Path(checkpoints) / path.name
            if not target.exists():
                shutil.copy2(path, target)
                copied.append(path.stem)
        return copied


def _write_entry(entry: Path, data: dict) -> None:
    """Writes an entry (``data`` and the time) atomically: a reader sees the old or the new."""
    entry.parent.mkdir(parents=True, exist_ok=True)
    tmp = entry.with_name(f".{entry.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({**data, "time": time.time()}))
    tmp.replace(entry)
