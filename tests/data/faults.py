"""Damage for the integrity tests: a pickle payload planted where tensordict loads one, a
flipped bit, file checksums, and env factories that fail inside a collector worker.

``python -m tests.data.faults <fault> <dest>`` runs a 2-worker generation whose workers
fail (``init``: building the env; ``step``: stepping it), for the tests that need a fresh
interpreter to show that the parent stops instead of waiting forever.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from pathlib import Path

from tensordict import TensorDict


class Payload:
    """Unpickling it creates ``marker``: the proof that a loader ran code from disk."""

    def __init__(self, marker: Path) -> None:
        self.marker = Path(marker)

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def plant_pickle(part: Path, marker: Path, name: str = "evil") -> None:
    """Plants a non-tensor entry ``name`` in ``part`` the way tensordict saves one (a
    ``NonTensorData`` folder with ``other.pickle``, listed in ``part/meta.json``), so that
    ``TensorDict.load_memmap(part)`` unpickles it."""
    scratch = part.parent / f"{part.name}-scratch"
    td = TensorDict(batch_size=[])
    td.set_non_tensor(name, Payload(marker))
    td.memmap(scratch)
    shutil.copytree(scratch / name, part / name)
    meta_path = part / "meta.json"
    planted = json.loads((scratch / "meta.json").read_text())
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else planted
    meta[name] = planted[name]
    meta_path.write_text(json.dumps(meta))
    shutil.rmtree(scratch)


def flip_bit(path: Path, offset: int = 100) -> None:
    """Flips the lowest bit of the byte at ``offset`` of ``path``, in place."""
    with open(path, "r+b") as f:
        f.seek(offset)
        byte = f.read(1)[0]
        f.seek(offset)
        f.write(bytes([byte ^ 1]))


def tree_digest(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root``, by relative path."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def broken_env(cfg, worker: int, first_episode: int):
    """Stands in for ``srl.data.generate._worker_env``: the env cannot be built."""
    raise RuntimeError(f"worker {worker} cannot build its env (planted fault)")


def stepping_env(cfg, worker: int, first_episode: int):
    """Stands in for ``srl.data.generate._worker_env``: the env fails at its 30th step."""
    from torchrl.envs import TransformedEnv
    from torchrl.envs.transforms import Transform

    from srl.data.generate import _worker_env

    class FailAt(Transform):
        steps = 0

        def _step(self, tensordict, next_tensordict):
            FailAt.steps += 1
            if FailAt.steps >= 30:
                raise RuntimeError(f"worker {worker}'s env failed at a step (planted fault)")
            return next_tensordict

    return TransformedEnv(_worker_env(cfg, worker, first_episode), FailAt())


def main(fault: str, dest: str) -> None:
    import srl.data.generate as generate

    generate._worker_env = {"init": broken_env, "step": stepping_env}[fault]
    cfg = generate.GenerateConfig(task="lift", obs="features", episodes=4, workers=2, max_steps=40)
    generate.generate(cfg, dest, progress=False)


if __name__ == "__main__":
    main(*sys.argv[1:])
