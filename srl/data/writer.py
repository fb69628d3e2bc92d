"""Writing a dataset: complete episodes into checksummed shards, then one atomic finalisation.

While generating, complete episodes go to ``<dest>.partial/shard_NNNNN/``; a shard counts
only once its ``COMPLETE`` marker exists, and the marker records the shard's episodes, keys
and each file's size and sha256. Running again verifies every shard against its marker:
an incomplete or damaged one is named, deleted and its episodes generated again, so the
result is the bytes of an uninterrupted run. New shards are numbered past the highest.
``finalise`` merges the shards, in episode order, into ``<dest>.partial/merged/``, writes
the manifest last and renames the folder to ``<dest>``: a dataset directory with a
manifest is always whole.

Nothing is deleted that this writer did not make: an existing ``<dest>`` that is not
empty, or a ``<dest>.partial`` without this writer's plan (or with another plan), is refused.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import re
import shutil
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase

from srl.data.schema import MANIFEST, KeySpec, Manifest, key_file, observation_keys
from srl.data.storage import (
    DTYPES,
    PARTS,
    DatasetError,
    check_entries,
    content_hash,
    file_sha256,
    key_name,
    load_part,
)

log = logging.getLogger(__name__)

COMPLETE = "COMPLETE"
#: The settings a partial dataset was started with; resuming needs the same.
PLAN = "generator.json"
_MERGED = "merged"
_SHARD = re.compile(r"shard_(\d{5,})")
_DONE_KEYS = ("done", "terminated", "truncated")


class DestinationError(FileExistsError, ValueError):
    """A destination holding what this writer did not make: refused, nothing deleted.

    A ``ValueError`` too, so the command lines report it as a bad setting, without a
    traceback.
    """


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class PartWriter:
    """Appends rows of one part to its raw ``.memmap`` files, hashing the bytes written.

    Args:
        directory: the dataset (or shard) folder; the files go to ``directory/part/``.
        part: ``steps``, ``final`` or ``episodes``.
    """

    def __init__(self, directory: Path, part: str) -> None:
        self.directory, self.part = Path(directory), part
        self.rows = 0
        self._files: dict[str, tuple] = {}  # key -> (file, sha256, spec)

    def append(self, td: TensorDictBase) -> None:
        leaves = {key_name(k): v for k, v in td.items(include_nested=True, leaves_only=True)}
        if self._files and set(leaves) != set(self._files):
            raise ValueError(
                f"{self.part}: rows with keys {sorted(leaves)} after rows with {sorted(self._files)}."
            )
        for key, value in leaves.items():
            value = value.detach().cpu().contiguous()
            spec = KeySpec.of(value)
            if key not in self._files:
                path = self.directory / key_file(self.part, key)
                path.parent.mkdir(parents=True, exist_ok=True)
                self._files[key] = (open(path, "xb"), hashlib.sha256(), spec)
            file, digest, expected = self._files[key]
            if spec != expected:
                raise ValueError(f"{self.part}/{key}: {spec} after {expected}.")
            data = value.view(torch.uint8).numpy() if value.numel() else b""
            file.write(data)
            digest.update(data)
        self.rows += td.shape[0]

    def close(self) -> tuple[dict[str, KeySpec], dict[str, dict]]:
        """Closes the files; returns the part's key specs and its files' records."""
        specs, files = {}, {}
        for key, (file, digest, spec) in self._files.items():
            file.close()
            specs[key] = spec
            size = self.rows * math.prod(spec.shape) * DTYPES[spec.dtype].itemsize
            files[key_file(self.part, key)] = {"bytes": size, "sha256": digest.hexdigest()}
        return specs, files


def write_part(directory: Path, part: str, td: TensorDictBase):
    """Writes ``td`` as ``directory/part``; returns its key specs and files' records."""
    writer = PartWriter(directory, part)
    writer.append(td)
    return writer.close()


def episode_record(rollout: TensorDictBase, obs_keys: tuple[str, ...], extra_keys=()) -> dict:
    """Splits one env episode ``[T]`` into its stored rows, final observation and info.

    The env's reward (its ground-truth success) becomes the hidden ``gt_success``; the
    stored reward is zero until a reward model relabels the dataset.
    """
    nxt = rollout.get("next")
    length = rollout.shape[0]
    success = nxt.get("success").reshape(length, 1)
    rows = rollout.select(*obs_keys, "action", "expert_action", *extra_keys).clone()
    rows.set("step_count", torch.arange(length))
    rows.set("gt_success", success.clone())
    rows.set("next", nxt.select(*_DONE_KEYS).clone())
    rows.set(("next", "reward"), torch.zeros(length, 1))
    final = nxt[-1:].select(*obs_keys).clone()
    info = TensorDict(
        {"length": torch.tensor([length]), "gt_solved": nxt.get("solved")[-1:].reshape(1)},
        batch_size=[1],
    )
    return {"steps": rows, "final": final, "episodes": info}


class ShardWriter:
    """Buffers complete episodes and writes them to numbered, checksummed shards.

    Args:
        dest: the dataset directory to be (absent or empty); shards go to ``<dest>.partial``.
        shard_steps: flush a shard once this many steps are buffered.
        plan: the settings that decide the content (``GenerateConfig.content()``); a
            partial dataset started with another plan is refused, not resumed.

    Raises:
        DestinationError: ``dest`` exists and is not empty, or ``<dest>.partial`` exists
            and was not made by a ShardWriter (or holds entries it did not write).
        ValueError: ``dest`` does not end in a folder name, or the plans differ.
    """

    def __init__(self, dest: Path, *, shard_steps: int = 20000, plan: dict | None = None) -> None:
        self.dest = Path(dest)
        if self.dest.name in ("", ".", ".."):
            raise ValueError(
                f"{dest}: {self.dest.name!r} is not a dataset's name; a destination must "
                "end in one folder name (data.name)."
            )
        _refuse_occupied(self.dest)
        self.partial = Path(f"{dest}.partial")
        self.shard_steps = shard_steps
        self.plan = json.loads(json.dumps({} if plan is None else plan))  # tuples as lists
        self._buffer: list[tuple[int, dict]] = []
        self._shards: dict[Path, dict] = {}  # verified complete shard -> its COMPLETE record
        self._next = 0
        if self.partial.exists() and not self._just_started():
            self._open_partial()
        else:
            self.partial.mkdir(parents=True, exist_ok=True)
            _write_atomic(self.partial / PLAN, json.dumps(self.plan, indent=2))

    def _just_started(self) -> bool:
        """The partial folder of a run stopped before its plan was in place: empty, or
        holding only the plan's temporary file."""
        if not self.partial.is_dir() or self.partial.is_symlink():
            return False
        return {e.name for e in self.partial.iterdir()} <= {f"{PLAN}.tmp"}

    def _open_partial(self) -> None:
        plan = self.partial / PLAN
        if self.partial.is_symlink() or not plan.is_file():
            raise DestinationError(
                f"{self.partial} exists but is not an srl partial dataset (no {PLAN}); "
                "srl-generate never deletes a folder it did not make: move it away, or "
                "choose another data.name."
            )
        try:
            previous = json.loads(plan.read_text())
            if not isinstance(previous, dict):
                raise ValueError("not a JSON object")
        except ValueError as error:
            raise DestinationError(
                f"{plan}: unreadable ({error}); delete {self.partial} to start afresh."
            ) from error
        if previous != self.plan:
            keys = set(previous) | set(self.plan)
            changed = sorted(k for k in keys if previous.get(k) != self.plan.get(k))
            raise ValueError(
                f"{self.partial} was started with a different configuration ({', '.join(changed)} "
                f"differ). Run with the same overrides to resume, or delete {self.partial}."
            )
        entries = sorted(self.partial.iterdir())
        unknown = [e.name for e in entries if not _ours(e)]
        if unknown:
            raise DestinationError(
                f"{self.partial}: unknown entries {', '.join(unknown)}, not made by srl-generate; "
                "move them away to resume."
            )
        if (self.partial / _MERGED).exists():  # a finalisation killed half-way
            shutil.rmtree(self.partial / _MERGED)
        claimed: set[int] = set()
        for shard in (e for e in entries if _SHARD.fullmatch(e.name)):
            self._next = max(self._next, int(_SHARD.fullmatch(shard.name)[1]) + 1)
            record, problem = _read_shard(shard)
            if record is not None and claimed & set(record["episodes"]):
                problem = "holds episodes another shard holds"
            if problem is None:
                self._shards[shard] = record
                claimed.update(record["episodes"])
                continue
            if (shard / COMPLETE).exists():
                log.warning("%s: %s; deleting it, its episodes are generated again", shard, problem)
            else:
                log.info("%s: %s; deleting it", shard, problem)
            shutil.rmtree(shard)

    def shards(self) -> list[Path]:
        """The complete, verified shards, in order."""
        return sorted(self._shards)

    def completed(self) -> set[int]:
        """Generator indices of the episodes already written."""
        return {index for record in self._shards.values() for index in record["episodes"]}

    def add(self, index: int, record: dict) -> None:
        self._buffer.append((index, record))
        if sum(r["steps"].shape[0] for _, r in self._buffer) >= self.shard_steps:
            self.flush()

    def flush(self) -> None:
        if not self._buffer:
            return
        shard = self.partial / f"shard_{self._next:05d}"
        self._next += 1
        shard.mkdir()
        record = {
            "episodes": [index for index, _ in self._buffer],
            "rows": {},
            "keys": {},
            "files": {},
        }
        for part in PARTS:
            td = torch.cat([r[part] for _, r in self._buffer])
            specs, files = write_part(shard, part, td)
            record["rows"][part] = td.shape[0]
            record["keys"][part] = {
                k: {"dtype": v.dtype, "shape": list(v.shape)} for k, v in specs.items()
            }
            record["files"].update(files)
        # Written last, atomically: the shard exists for readers only once this file does.
        _write_atomic(shard / COMPLETE, json.dumps(record))
        self._shards[shard] = _parse_record(record)
        self._buffer.clear()

    def finalise(
        self, *, task: str, obs: str, generator: dict, arithmetic: dict | None = None
    ) -> Manifest:
        """Merges every shard into ``dest`` atomically and returns the manifest
        (``arithmetic``: :func:`srl.data.portable.arithmetic` of the run that finalises it)."""
        self.flush()
        shards = self.shards()
        if not shards:
            raise RuntimeError(f"{self.partial}: no complete episode to finalise.")
        records = [self._shards[s] for s in shards]
        parts = {
            p: [load_part(s, p, r["keys"][p], r["rows"][p]) for s, r in zip(shards, records)]
            for p in PARTS
        }
        # (generator index, shard, position in shard), in generator order.
        where = sorted(
            (index, shard, pos)
            for shard, record in enumerate(records)
            for pos, index in enumerate(record["episodes"])
        )
        starts = [torch.cumsum(ep.get("length"), 0) - ep.get("length") for ep in parts["episodes"]]
        episodes = torch.cat([parts["episodes"][shard][pos : pos + 1] for _, shard, pos in where])
        episodes.set("generator_index", torch.tensor([index for index, _, _ in where]))
        episodes.set("start", torch.cumsum(episodes.get("length"), 0) - episodes.get("length"))
        total = int(episodes.get("length").sum())

        merged = self.partial / _MERGED
        if merged.exists():
            shutil.rmtree(merged)
        merged.mkdir()
        steps, final = PartWriter(merged, "steps"), PartWriter(merged, "final")
        for new_id, (_, shard, pos) in enumerate(where):
            start = int(starts[shard][pos])
            length = int(parts["episodes"][shard].get("length")[pos])
            chunk = parts["steps"][shard][start : start + length].clone()
            chunk.set("episode", torch.full((length,), new_id, dtype=torch.long))
            steps.append(chunk)
            final.append(parts["final"][shard][pos : pos + 1])
        keys, files = {}, {}
        for part, writer in (("steps", steps), ("final", final)):
            keys[part], part_files = writer.close()
            files.update(part_files)
        keys["episodes"], part_files = write_part(merged, "episodes", episodes)
        files.update(part_files)
        rows = {"steps": total, "final": len(where), "episodes": len(where)}
        named = [(p, load_part(merged, p, keys[p], rows[p])) for p in PARTS]
        manifest = Manifest(
            task=task,
            obs=obs,
            episodes=len(where),
            steps=total,
            success_fraction=episodes.get("gt_solved").float().mean().item(),
            content_hash=content_hash(named),
            keys=keys,
            files=files,
            generator=generator,
            arithmetic=arithmetic or {},
        )
        missing = set(observation_keys(obs)) - set(manifest.keys["steps"])
        if missing:
            raise RuntimeError(f"episodes lack the observation keys {sorted(missing)}")
        manifest.write(merged)  # last: a directory with a manifest is complete
        _refuse_occupied(self.dest)
        if self.dest.exists():
            self.dest.rmdir()  # empty
        merged.rename(self.dest)
        shutil.rmtree(self.partial)
        return manifest


def _ours(entry: Path) -> bool:
    """Whether ``entry`` of a partial folder is one a ShardWriter makes there."""
    if entry.is_symlink():
        return False
    if entry.name == PLAN:
        return entry.is_file()
    return entry.is_dir() and (entry.name == _MERGED or bool(_SHARD.fullmatch(entry.name)))


def _refuse_occupied(dest: Path) -> None:
    """Raises unless ``dest`` is absent or an empty folder: a writer replaces nothing."""
    if not (dest.exists() or dest.is_symlink()):
        return
    if dest.is_dir() and not dest.is_symlink() and not any(dest.iterdir()):
        return
    if (dest / MANIFEST).is_file():
        raise DestinationError(f"{dest} already holds a dataset; delete it to write another there.")
    raise DestinationError(
        f"{dest} exists and is not an srl dataset (no {MANIFEST}); srl-generate never "
        "replaces what it did not make: move it away, or choose another data.name."
    )


def _parse_record(record: dict) -> dict:
    """A COMPLETE marker's JSON with its key specs as :class:`KeySpec`; raises if malformed."""
    episodes = record["episodes"]
    if not isinstance(episodes, list) or not all(isinstance(i, int) for i in episodes):
        raise TypeError("episodes must be a list of integers")
    keys = {
        part: {k: KeySpec(v["dtype"], tuple(v["shape"])) for k, v in record["keys"][part].items()}
        for part in PARTS
    }
    rows = {part: int(record["rows"][part]) for part in PARTS}
    files = {
        name: {"bytes": int(f["bytes"]), "sha256": str(f["sha256"])}
        for name, f in record["files"].items()
    }
    expected = {key_file(part, key) for part in PARTS for key in keys[part]}
    if set(files) != expected:
        raise ValueError(f"files {sorted(files)} are not the keys' {sorted(expected)}")
    for part in PARTS:
        for key, spec in keys[part].items():
            size = rows[part] * math.prod(spec.shape) * DTYPES[spec.dtype].itemsize
            if files[key_file(part, key)]["bytes"] != size:
                raise ValueError(f"{part}/{key}: recorded size is not {rows[part]} rows' {size}")
    return {"episodes": episodes, "rows": rows, "keys": keys, "files": files}


def _read_shard(shard: Path) -> tuple[dict | None, str | None]:
    """``(record, None)`` for a whole shard, ``(None, what is wrong)`` otherwise."""
    marker = shard / COMPLETE
    if not marker.is_file():
        return None, f"incomplete (no {COMPLETE} marker): the run was stopped while writing it"
    try:
        record = _parse_record(json.loads(marker.read_text()))
    except (ValueError, KeyError, TypeError, AttributeError) as error:
        return None, f"unreadable {COMPLETE} marker ({error!r})"
    extra = sorted(
        e.name
        for e in shard.iterdir()
        if not (e.name == COMPLETE and e.is_file() or e.name in PARTS and e.is_dir())
    )
    if extra:
        return None, f"unknown entries {', '.join(extra)}"
    for part in PARTS:
        try:
            check_entries(shard, part, record["keys"][part])
        except DatasetError as error:
            return None, str(error)
    for name, expected in record["files"].items():
        path = shard / name
        if path.stat().st_size != expected["bytes"]:
            return (
                None,
                f"{name} has {path.stat().st_size} bytes, its marker says {expected['bytes']}",
            )
        if file_sha256(path) != expected["sha256"]:
            return None, f"{name} differs from its marker's sha256"
    return record, None
