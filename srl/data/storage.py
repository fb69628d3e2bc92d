"""Reading a dataset directory: validated, read-only memmaps, checksums, and a storage that
rebuilds next observations.

Nothing here loads the data into RAM: the arrays stay memory-mapped, and only sampled rows
are gathered. Only the files the manifest lists are opened, each as raw bytes of the dtype
and shape the manifest gives; nothing is unpickled, and a part holding anything else is
refused.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import MISSING, fields
from pathlib import Path

import numpy as np
import torch
from tensordict import NestedKey, TensorDict, TensorDictBase
from tensordict.utils import unravel_key
from torchrl.data.replay_buffers import TensorStorage

from srl.data.schema import (
    FLOAT_OBS_KEYS,
    KEY_DTYPES,
    KEY_SHAPES,
    MANIFEST,
    REQUIRED_KEYS,
    SCHEMA_VERSION,
    KeySpec,
    Manifest,
    describe_shape,
    key_file,
    shape_matches,
)
from srl.envs.layout import OBS_KEYS

PARTS = ("steps", "final", "episodes")
DTYPES = {
    name: getattr(torch, name)
    for name in ("uint8", "bool", "int8", "int16", "int32", "int64", "float16", "bfloat16",
                 "float32", "float64")
}  # fmt: skip
# Files already checked against their sha256 in this process: (device, inode, size,
# mtime_ns, sha256). A file changed since has another size or mtime and is read again.
_VERIFIED: set[tuple] = set()
#: What to do about a manifest that contradicts itself or its files.
_RESTORE = "restore the manifest from where the dataset came from, or regenerate the dataset"


class DatasetError(ValueError):
    """A dataset directory that is missing, incomplete, corrupt or of another schema."""


def key_path(key: str) -> tuple[str, ...]:
    """``"next.reward"`` (the manifest's spelling of a nested key) -> ``("next", "reward")``."""
    return tuple(key.split("."))


def key_name(key: NestedKey) -> str:
    return key if isinstance(key, str) else ".".join(key)


def specs_of(td: TensorDictBase) -> dict[str, KeySpec]:
    return {key_name(k): KeySpec.of(v) for k, v in td.items(include_nested=True, leaves_only=True)}


def part_rows(manifest: Manifest, part: str) -> int:
    """Rows of ``part``: one per step in ``steps``, one per episode in ``final`` and ``episodes``."""
    return manifest.steps if part == "steps" else manifest.episodes


def read_manifest(directory: Path) -> Manifest:
    directory = Path(directory)
    path = directory / MANIFEST
    if not path.is_file():
        if Path(f"{directory}.partial").exists():
            raise DatasetError(
                f"{directory}: never finalised, generation was interrupted; run the same "
                "srl-generate command again to resume it."
            )
        if not directory.is_dir():
            raise DatasetError(f"{directory}: no such dataset directory.")
        raise DatasetError(f"{directory}: no {MANIFEST}, so the dataset was never finalised.")
    try:
        data = json.loads(path.read_text())
    except (ValueError, OSError) as error:
        raise DatasetError(f"{path}: unreadable manifest ({error}); {_RESTORE}.") from error
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: not a JSON object, so not a manifest; {_RESTORE}.")
    version = data.get("schema_version")
    if type(version) is not int:
        raise DatasetError(
            f"{path}: schema_version is {version!r}, a {type(version).__name__}, not an "
            f"integer; this srl reads version {SCHEMA_VERSION} (an integer), so the manifest "
            f"was edited or written by another tool: {_RESTORE}."
        )
    if version != SCHEMA_VERSION:
        raise DatasetError(
            f"{path}: schema version {version!r}, but this srl reads version {SCHEMA_VERSION}; "
            "regenerate the dataset with this version's srl-generate."
        )
    _check_fields(path, data)
    try:
        manifest = Manifest.read(directory)
    except (ValueError, KeyError, TypeError, AttributeError) as error:
        raise DatasetError(f"{path}: unreadable manifest ({error!r}); {_RESTORE}.") from error
    _check_manifest(path, manifest)
    return manifest


def _check_fields(path: Path, data: dict) -> None:
    """The manifest's JSON has every field of :class:`Manifest`, of the right types."""
    required = [f.name for f in fields(Manifest) if f.default is f.default_factory is MISSING]
    for name in required:
        if name not in data:
            raise DatasetError(f"{path}: no field {name!r}; the manifest is damaged: {_RESTORE}.")
    unknown = sorted(set(data) - {f.name for f in fields(Manifest)})
    if unknown:
        raise DatasetError(f"{path}: unknown fields {unknown}; {_RESTORE}.")
    for name in ("episodes", "steps"):
        value = data[name]
        if type(value) is not int or value < 0:
            raise DatasetError(
                f"{path}: {name!r} must be a non-negative integer, got {value!r}; {_RESTORE}."
            )
    for name in ("task", "obs", "content_hash"):
        if not isinstance(data[name], str):
            raise DatasetError(
                f"{path}: {name!r} must be a string, got {data[name]!r}; {_RESTORE}."
            )
    keys = data["keys"]
    if not isinstance(keys, dict):
        raise DatasetError(
            f"{path}: 'keys' must map {', '.join(PARTS)} to their keys, got {keys!r}; {_RESTORE}."
        )
    missing = [part for part in PARTS if part not in keys]
    extra = [part for part in keys if part not in PARTS]
    if missing or extra:
        named = ", ".join(f"keys.{part}" for part in missing)
        instead = ", ".join(repr(part) for part in extra)
        raise DatasetError(
            f"{path}: "
            + (f"{named} missing" if missing else "")
            + (f" (it has {instead} instead)" if missing and extra else "")
            + (f"unknown key sections {instead}" if extra and not missing else "")
            + f"; the keys describe exactly {', '.join(PARTS)}: {_RESTORE}."
        )
    for part in PARTS:
        if not isinstance(keys[part], dict):
            raise DatasetError(f"{path}: keys.{part} must map keys to specs; {_RESTORE}.")
        for key, spec in keys[part].items():
            shape = spec.get("shape") if isinstance(spec, dict) else None
            if not (
                isinstance(spec, dict)
                and set(spec) == {"dtype", "shape"}
                and isinstance(spec["dtype"], str)
                and isinstance(shape, list)
                and all(type(n) is int and n >= 0 for n in shape)
            ):
                raise DatasetError(
                    f'{path}: keys.{part}.{key} must be {{"dtype": <name>, "shape": [<sizes>]}}, '
                    f"got {spec!r}; {_RESTORE}."
                )
    files = data.get("files", {})
    if not isinstance(files, dict) or not all(
        isinstance(r, dict) and type(r.get("bytes")) is int and isinstance(r.get("sha256"), str)
        for r in files.values()
    ):
        raise DatasetError(
            f'{path}: files must map each file to {{"bytes": <size>, "sha256": <hex>}}; {_RESTORE}.'
        )


def _check_manifest(path: Path, manifest: Manifest) -> None:
    """The manifest describes the three parts, in known dtypes (srl's own keys in theirs),
    with the keys each part needs and the observation keys of its ``obs``, and lists every
    key's file."""
    for part, specs in manifest.keys.items():
        for key, spec in specs.items():
            if spec.dtype not in DTYPES:
                raise DatasetError(
                    f"{path}: key {key!r} of {part}/ has the unknown dtype {spec.dtype!r} "
                    f"(known: {', '.join(DTYPES)})."
                )
            expected = KEY_DTYPES.get(key)
            if expected is not None and spec.dtype != expected:
                raise DatasetError(
                    f"{path}: key {key!r} of {part}/ is {spec.dtype}, but srl's {key} is "
                    f"{expected}; the manifest's dtype was changed (its bytes would read as "
                    f"garbage), so it is not opened: set it back to {expected}, or {_RESTORE}."
                )
            shape = KEY_SHAPES.get(key)
            if shape is not None and not shape_matches(spec.shape, shape):
                raise DatasetError(
                    f"{path}: key {key!r} of {part}/ has the shape {list(spec.shape)}, but "
                    f"srl's {key} is {describe_shape(shape)} per row (* any size); the "
                    f"manifest's shape was changed, so it is not opened: set it back, or "
                    f"{_RESTORE}."
                )
    for part, required in REQUIRED_KEYS.items():
        for key in required:
            if key not in manifest.keys[part]:
                raise DatasetError(
                    f"{path}: keys.{part} has no {key!r}, which every dataset's {part}/ holds; "
                    f"{_RESTORE}."
                )
    _check_obs(path, manifest)
    expected = {key_file(part, key) for part, specs in manifest.keys.items() for key in specs}
    if set(manifest.files) != expected:
        missing, extra = (
            sorted(expected - set(manifest.files)),
            sorted(set(manifest.files) - expected),
        )
        raise DatasetError(
            f"{path}: files must list each key's file once (missing {missing}, not keys {extra})."
        )


def _check_obs(path: Path, manifest: Manifest) -> None:
    """steps/ and final/ hold exactly the observation keys of the manifest's ``obs``."""
    obs = manifest.obs
    if obs not in OBS_KEYS:
        raise DatasetError(
            f"{path}: obs {obs!r} is unknown (known: {', '.join(map(repr, OBS_KEYS))}); {_RESTORE}."
        )
    every = dict.fromkeys(key for keys in OBS_KEYS.values() for key in keys)
    want = OBS_KEYS[obs]
    for part in ("steps", "final"):
        have = [key for key in every if key in manifest.keys[part]]
        if set(have) == set(want):
            continue
        missing = [key for key in want if key not in have]
        extra = [key for key in have if key not in want]
        guess = next((o for o, keys in OBS_KEYS.items() if set(keys) == set(have)), None)
        raise DatasetError(
            f"{path}: obs is {obs!r}, which stores {', '.join(want)}, but {part}/ holds "
            f"{', '.join(have) or 'no observation key'}"
            + (f" (missing {', '.join(map(repr, missing))})" if missing else "")
            + (f" (and {', '.join(map(repr, extra))}, not of obs={obs!r})" if extra else "")
            + (f", the keys of an obs={guess!r} dataset" if guess else "")
            + "; the manifest's obs was changed, or its files are another dataset's: set obs "
            + (f"back to {guess!r}" if guess else "back")
            + f", or {_RESTORE}."
        )


def check_entries(directory: Path, part: str, specs: dict[str, KeySpec]) -> None:
    """``directory/part`` holds exactly the files of ``specs`` (and their folders), no more.

    Anything else, a pickle or metadata a loader might follow included, is refused by name.
    """
    root = Path(directory, part)
    if root.is_symlink() or not root.is_dir():
        raise DatasetError(f"{root}: missing, or not a folder.")
    files = {key_file(part, key) for key in specs}
    folders = {part} | {f.rsplit("/", n)[0] for f in files for n in range(1, f.count("/"))}
    unknown = []
    for top, dirs, names in os.walk(root):
        for name in sorted(dirs + names):
            path = Path(top, name)
            rel = path.relative_to(directory).as_posix()
            known = folders if path.is_dir() else files
            if path.is_symlink() or rel not in known or not (path.is_dir() or path.is_file()):
                unknown.append(rel)
        dirs[:] = [d for d in dirs if Path(top, d).relative_to(directory).as_posix() in folders]
    if unknown:
        raise DatasetError(
            f"{root}: unknown entries {', '.join(unknown)}; a dataset part holds only the "
            "files its manifest lists (it may have been tampered with), so it is not opened."
        )


def check_files(directory: Path, part: str, specs: dict[str, KeySpec], rows: int) -> None:
    """Every key has its file, of exactly the size of ``rows`` rows of its spec."""
    for key, spec in specs.items():
        path = Path(directory, key_file(part, key))
        if not path.is_file():
            raise DatasetError(f"{path}: missing file for key {key!r} of {part}/.")
        expected = rows * math.prod(spec.shape) * DTYPES[spec.dtype].itemsize
        size = path.stat().st_size
        if size < expected:
            raise DatasetError(
                f"{path}: truncated, {size} bytes where {rows} rows of {spec.dtype} "
                f"{list(spec.shape)} need {expected}."
            )
        if size > expected:
            raise DatasetError(
                f"{path}: {size - expected} bytes more than {rows} rows of {spec.dtype} "
                f"{list(spec.shape)} need ({expected}); trailing data is refused."
            )


def open_array(path: Path, spec: KeySpec, rows: int) -> torch.Tensor:
    """The file as a ``(rows, *spec.shape)`` tensor, mapped copy-on-write from a read-only
    descriptor: writes to it stay in this process's memory, never reach the file."""
    shape = (rows, *spec.shape)
    dtype = DTYPES[spec.dtype]
    if not math.prod(shape):
        return torch.empty(shape, dtype=dtype)
    return torch.from_file(str(path), shared=False, size=math.prod(shape), dtype=dtype).view(shape)


def load_part(directory: Path, part: str, specs: dict[str, KeySpec], rows: int) -> TensorDict:
    """Opens one part after checking its entries and file sizes: the keys of ``specs`` only."""
    check_entries(directory, part, specs)
    check_files(directory, part, specs, rows)
    td = TensorDict(batch_size=[rows])
    for key, spec in specs.items():
        td.set(key_path(key), open_array(Path(directory, key_file(part, key)), spec, rows))
    return td


def file_sha256(path: Path, chunk: int = 1 << 22) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def file_record(path: Path) -> dict:
    """What a manifest records of a file: its exact size and sha256."""
    return {"bytes": Path(path).stat().st_size, "sha256": file_sha256(path)}


def verify_files(directory: Path, files: dict[str, dict], *, threads: int | None = None) -> None:
    """Checks each file's sha256 against ``files`` (:attr:`Manifest.files`), in threads.

    Reads every byte, once per process: a file already verified, and unchanged since (same
    inode, size and modification time), is not read again.

    Raises:
        DatasetError: naming the first file that differs, its key and how many others do.
    """
    directory = Path(directory)

    def differs(rel: str, record: dict) -> bool:
        stat = (directory / rel).stat()
        stamp = (stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns, record["sha256"])
        if stamp in _VERIFIED:
            return False
        if stat.st_size != record["bytes"] or file_sha256(directory / rel) != record["sha256"]:
            return True
        _VERIFIED.add(stamp)
        return False

    names = sorted(files)
    workers = max(1, min(threads or os.cpu_count() or 1, 8, len(names)))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        bad = [n for n, d in zip(names, pool.map(lambda n: differs(n, files[n]), names)) if d]
    if bad:
        part, key = bad[0].split("/", 1)
        others = f" ({len(bad) - 1} other files differ too)" if len(bad) > 1 else ""
        raise DatasetError(
            f"{directory / bad[0]}: its sha256 differs from the manifest's, so key "
            f"{key.removesuffix('.memmap').replace('/', '.')!r} of {part}/ is corrupt{others}; "
            "copy the dataset again or regenerate it."
        )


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


def out_of_range(what: str, index: torch.Tensor, size: int, where: str, unit: str, ids: str) -> str:
    """What is out of range, and the valid range: ``out_of_range("episode id", ...)`` says
    ``"episode ids 5, 9 are out of range: data/lift has 5 episodes, ids 0 to 4."``"""
    bad = sorted(set(index[(index < 0) | (index >= size)].tolist()))
    shown = ", ".join(map(str, bad[:5])) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
    many = len(bad) > 1
    valid = f"{ids} 0 to {size - 1}" if size else f"no {ids}"
    return (
        f"{what}{'s' if many else ''} {shown} {'are' if many else 'is'} out of range: {where} "
        f"has {size} {unit}, {valid}."
    )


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

    ``set`` raises, and the memmaps are mapped copy-on-write: an in-place op on anything
    returned (slice views included) changes this process's copy, never the files.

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
        self.sample_only(None)  # what get(index) gathers: every visible key
        # Small per-row columns, held in RAM: the episode id and whether a row ends it,
        # from the ids (not the done flags: an episode cut short without one still ends).
        self._episode = torch.as_tensor(steps.get("episode")).clone().reshape(-1)
        self._last = torch.ones_like(self._episode, dtype=torch.bool)
        self._last[:-1] = self._episode[1:] != self._episode[:-1]
        # the stored leaf keys rows() may read (the storage is read-only: they never change)
        self._stored_leaves = set(visible.keys(include_nested=True, leaves_only=True))

    def sample_only(self, keys) -> None:
        """Gathers only ``keys`` in row-indexed reads (what samplers make): the stored step
        keys among them, and the observations among their ``("next", obs)`` entries.
        Slice reads still return every visible key.

        Args:
            keys: nested keys, e.g. a loss module's ``in_keys``; ``None`` gathers all again.

        Raises:
            KeyError: a key that is neither stored nor a next observation, naming it.
        """
        if keys is None:
            self._sampled, self._next_keys = self._storage, self.obs_keys
            self._next_obs, self._next_final = self._obs, self._final_obs
            return
        stored = set(self._storage.keys(include_nested=True, leaves_only=True))
        wanted, next_obs = [], []
        for key in keys:
            key = unravel_key(key)
            if (
                isinstance(key, tuple)
                and key[0] == "next"
                and len(key) == 2
                and key[1] in self.obs_keys
            ):
                next_obs.append(key[1])
            elif key in stored:
                wanted.append(key)
            else:
                raise KeyError(
                    f"sample_only: {key!r} is not a stored key nor a next observation ({sorted(map(str, stored))})."
                )
        self._sampled = self._storage.select(*wanted)
        self._next_keys = tuple(k for k in self.obs_keys if k in next_obs)
        self._next_obs = self._obs.select(*self._next_keys)
        self._next_final = self._final_obs.select(*self._next_keys)

    def rows(self, index: torch.Tensor, keys: Sequence[NestedKey]) -> TensorDict:
        """Stored step ``keys`` of rows ``index`` (a 1-D tensor), without next observations
        and whatever ``sample_only`` chose: e.g. the earlier steps a policy with history reads
        (:class:`srl.trainers.hooks.FrameHistory`).

        Raises:
            IndexError: naming the rows out of range.
            KeyError: naming the keys that are not stored.
        """
        stored = self._stored_leaves
        missing = [key for key in keys if unravel_key(key) not in stored]
        if missing:
            raise KeyError(f"rows: {missing} are not stored keys ({sorted(map(str, stored))}).")
        self._check_rows(index)
        return gather(self._storage.select(*keys), index)

    def _check_rows(self, idx: torch.Tensor) -> None:
        """Raises ``IndexError`` naming the rows of the 1-D ``idx`` out of range."""
        if idx.numel() and (idx.min() < 0 or idx.max() >= len(self)):
            raise IndexError(
                out_of_range("storage row", idx, len(self), "the dataset", "rows", "rows")
            )

    @property
    def row_episodes(self) -> torch.Tensor:
        """``(rows,)``: the episode id of every row."""
        return self._episode

    def set(self, *args, **kwargs):
        raise RuntimeError(
            "TrajectoryStorage is read-only: a dataset on disk is never written. Relabel a "
            "copy (srl.rewards.relabel.relabel_dataset) or modify the sampled batches."
        )

    def get(self, index):
        if isinstance(index, slice) or index is Ellipsis:
            return super().get(index)
        if isinstance(index, tuple) and len(index) == 1:
            index = index[0]
        shape_index = torch.as_tensor(index, dtype=torch.long)
        idx = shape_index.reshape(-1)
        self._check_rows(idx)
        rows = gather(self._sampled, idx)
        if self._next_keys:
            following = (idx + 1).clamp(max=len(self) - 1)
            nxt = gather(self._next_obs, following)  # (B,)
            ends = self._last[idx].nonzero().squeeze(-1)
            if ends.numel():
                finals = gather(self._next_final, self._episode[idx[ends]])
                for key in self._next_keys:
                    nxt.get(key).index_copy_(0, ends, finals.get(key))
            if "next" in rows.keys():
                rows.get("next").update(nxt)
            else:
                rows.set("next", nxt)
        return rows.reshape(shape_index.shape) if shape_index.dim() != 1 else rows
