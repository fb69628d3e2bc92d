"""Reading a dataset directory: validated memmaps and a storage that rebuilds next observations.

Nothing here loads the data into RAM: the arrays stay memory-mapped, and only sampled rows
are gathered.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import torch
from tensordict import NestedKey, TensorDict, TensorDictBase
from torchrl.data.replay_buffers import TensorStorage

from srl.data.schema import FLOAT_OBS_KEYS, MANIFEST, SCHEMA_VERSION, KeySpec, Manifest

PARTS = ("steps", "final", "episodes")
_ITEMSIZE = {
    "uint8": 1, "bool": 1, "int8": 1, "int16": 2, "int32": 4, "int64": 8,
    "float16": 2, "bfloat16": 2, "float32": 4, "float64": 8,
}  # fmt: skip


class DatasetError(ValueError):
    """A dataset directory that is missing, incomplete, corrupt or of another schema."""


def key_path(key: str) -> tuple[str, ...]:
    """``"next.reward"`` (the manifest's spelling of a nested key) -> ``("next", "reward")``."""
    return tuple(key.split("."))


def key_name(key: NestedKey) -> str:
    return key if isinstance(key, str) else ".".join(key)


def specs_of(td: TensorDictBase) -> dict[str, KeySpec]:
    return {key_name(k): KeySpec.of(v) for k, v in td.items(include_nested=True, leaves_only=True)}


def read_manifest(directory: Path) -> Manifest:
    directory = Path(directory)
    if not (directory / MANIFEST).is_file():
        if Path(f"{directory}.partial").exists():
            raise DatasetError(
                f"{directory}: never finalised, generation was interrupted; run the same "
                "srl-generate command again to resume it."
            )
        if not directory.is_dir():
            raise DatasetError(f"{directory}: no such dataset directory.")
        raise DatasetError(f"{directory}: no {MANIFEST}, so the dataset was never finalised.")
    try:
        manifest = Manifest.read(directory)
    except (ValueError, KeyError, TypeError) as error:
        raise DatasetError(f"{directory / MANIFEST}: unreadable manifest ({error}).") from error
    if manifest.schema_version != SCHEMA_VERSION:
        raise DatasetError(
            f"{directory / MANIFEST}: schema version {manifest.schema_version}, but this srl reads "
            f"version {SCHEMA_VERSION}; regenerate the dataset with this version's srl-generate."
        )
    return manifest


def check_files(directory: Path, part: str, specs: dict[str, KeySpec], rows: int) -> None:
    """Every key has its memmap file, at least as large as ``rows`` rows of its spec."""
    for key, spec in specs.items():
        path = Path(directory, part, *key_path(key)[:-1], f"{key_path(key)[-1]}.memmap")
        if not path.is_file():
            raise DatasetError(f"{path}: missing file for key {key!r} of {part}/.")
        expected = rows * math.prod(spec.shape) * _ITEMSIZE[spec.dtype]
        size = path.stat().st_size
        if size < expected:
            raise DatasetError(
                f"{path}: truncated, {size} bytes where {rows} rows of {spec.dtype} "
                f"{list(spec.shape)} need {expected}."
            )


def load_part(directory: Path, part: str, specs: dict[str, KeySpec], rows: int) -> TensorDict:
    """Opens one memmap part after checking its files, keys, dtypes and shapes."""
    check_files(directory, part, specs, rows)
    try:
        td = TensorDict.load_memmap(Path(directory, part))
    except Exception as error:  # tensordict raises many kinds on a damaged meta.json
        raise DatasetError(f"{Path(directory, part)}: cannot open ({error}).") from error
    found = specs_of(td)
    for key, spec in specs.items():
        if key not in found:
            raise DatasetError(f"{Path(directory, part)}: key {key!r} is missing.")
        if found[key] != spec:
            raise DatasetError(
                f"{Path(directory, part)}: key {key!r} is {found[key].dtype} {list(found[key].shape)}, "
                f"expected {spec.dtype} {list(spec.shape)}."
            )
    if td.shape[0] != rows:
        raise DatasetError(f"{Path(directory, part)}: {td.shape[0]} rows, manifest says {rows}.")
    return td


def check_finite(directory: Path, part: str, td: TensorDictBase, chunk: int = 65536) -> None:
    """Raises if a float observation holds NaN or infinity (scanned in chunks)."""
    for key in FLOAT_OBS_KEYS:
        if key not in td.keys():
            continue
        values = td.get(key)
        for start in range(0, values.shape[0], chunk):
            block = values[start : start + chunk]
            bad = ~torch.isfinite(block)
            if bad.any():
                row = start + int(bad.reshape(block.shape[0], -1).any(-1).nonzero()[0])
                raise DatasetError(
                    f"{Path(directory, part, key + '.memmap')}: non-finite value in {key!r} at row {row}."
                )


def content_hash(tds: Iterable[tuple[str, TensorDictBase]], chunk: int = 16384) -> str:
    """sha256 over every key's bytes, in a fixed order (part, then sorted key)."""
    digest = hashlib.sha256()
    for part, td in tds:
        for key in sorted(specs_of(td)):
            digest.update(f"{part}/{key}".encode())
            values = td.get(key_path(key))
            for start in range(0, values.shape[0], chunk):
                block = values[start : start + chunk].contiguous()
                digest.update(block.view(torch.uint8).numpy().tobytes() if block.numel() else b"")
    return digest.hexdigest()


def gather(td: TensorDictBase, index: torch.Tensor) -> TensorDict:
    """Rows ``index`` of every leaf of ``td``, as a new TensorDict in RAM.

    The leaves are the dataset's CPU memmaps; each goes through ``numpy.take`` along rows, a
    row-wise memcpy: on the lift pixel dataset a batch of 1024 takes half the time of
    ``torch.index_select`` (and advanced indexing is slower still: its uint8 kernel copies
    element by element).
    """
    out = {}
    rows = index.numpy()
    for key, leaf in td.items(include_nested=True, leaves_only=True):
        out[key] = torch.from_numpy(np.take(leaf.numpy(), rows, axis=0))
    td = TensorDict(batch_size=index.shape)
    for key, value in out.items():
        td.set(key, value)
    return td


class TrajectoryStorage(TensorStorage):
    """A read-only storage over ``steps/`` that adds ``("next", <obs>)`` to what it returns.

    Indexing with integers, index tensors or lists (what samplers hand to the replay
    buffer) gathers those rows and their next observations: row ``i + 1`` within the
    episode, or the episode's ``final`` row after its last step, so no transition ever
    crosses episodes. Indexing with a slice returns the stored rows as memmap views,
    without ``next`` observations (for bulk reads; see ``TrajectoryDataset.episode``).

    Args:
        steps: the per-step memmap TensorDict.
        final: the per-episode last next-observations.
        obs_keys: the observation keys to rebuild under ``"next"``.
        hidden_keys: keys left out of what is returned.
    """

    def __init__(
        self,
        steps: TensorDictBase,
        final: TensorDictBase,
        obs_keys: tuple[str, ...],
        hidden_keys: tuple[str, ...] = (),
    ) -> None:
        self.obs_keys, self.hidden_keys = obs_keys, hidden_keys
        visible = steps.exclude(*hidden_keys) if hidden_keys else steps
        super().__init__(visible, max_size=steps.shape[0])
        self.final = final
        self._obs = steps.select(*obs_keys)
        self._final_obs = final.select(*obs_keys)
        # Small per-row columns, held in RAM: the episode id and whether a row ends it.
        self._episode = torch.as_tensor(steps.get("episode")).clone()
        self._last = torch.as_tensor(steps.get(("next", "done"))).reshape(-1).clone()

    def get(self, index):
        if isinstance(index, slice) or index is Ellipsis:
            return super().get(index)
        if isinstance(index, tuple) and len(index) == 1:
            index = index[0]
        shape_index = torch.as_tensor(index, dtype=torch.long)
        idx = shape_index.reshape(-1)
        rows = gather(self._storage, idx)
        following = (idx + 1).clamp(max=len(self) - 1)
        nxt = gather(self._obs, following)  # (B,)
        ends = self._last[idx].nonzero().squeeze(-1)
        if ends.numel():
            finals = gather(self._final_obs, self._episode[idx[ends]])
            for key in self.obs_keys:
                nxt.get(key).index_copy_(0, ends, finals.get(key))
        rows.get("next").update(nxt)
        return rows.reshape(shape_index.shape) if shape_index.dim() != 1 else rows
