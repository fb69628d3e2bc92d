"""A stage's ``done.json``: the hash of the configuration and the code that decide its output.

A stage whose ``done.json`` holds the hash it would write now is finished and skipped;
any other is run (again) from an empty output folder. Each hash covers the upstream
stage's hash, so a change anywhere re-runs everything downstream of it, and the code
(:func:`code_version`: srl's version and a hash of its sources), so a fix re-runs it too.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import srl
from srl.records import git_revision

DONE = "done.json"
STARTED = "started.json"
#: srl's package folder: the sources whose hash keys every stage.
PACKAGE_DIR = Path(srl.__file__).resolve().parent
#: The files of the package that decide what a stage computes (code and default configs).
SOURCE_SUFFIXES = (".py", ".yaml")


def _is_source(path: Path) -> bool:
    return path.suffix in SOURCE_SUFFIXES


@functools.cache
def source_hash(
    package_dir: Path = PACKAGE_DIR, include: Callable[[Path], bool] = _is_source
) -> str:
    """sha256 over the relative path and bytes of every file under ``package_dir`` (sorted)
    that ``include`` keeps, given its path relative to ``package_dir``; by default every
    ``.py`` and ``.yaml`` file. The same sources give the same hash wherever they live."""
    digest = hashlib.sha256()
    package_dir = Path(package_dir)
    files = sorted(  # followlinks: a checkout's srl/conf is a link to the top-level conf/
        Path(root, name)
        for root, _, names in os.walk(package_dir, followlinks=True)
        for name in names
    )
    for path in files:
        relative = path.relative_to(package_dir)
        if include(relative):
            digest.update(relative.as_posix().encode() + b"\0")
            digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def code_version() -> dict:
    """The code that runs the stages: ``version`` (srl's), ``revision`` (the checkout's
    ``git describe``, or ``None``) and ``source_hash`` (:func:`source_hash`).

    The cache keys on ``version`` and ``source_hash``: a commit that changes no source
    (docs, tests) keeps the stages' results, any edit of ``srl/`` re-runs them;
    ``revision`` is recorded for people, in ``done.json`` and ``result.json``.
    """
    return {"version": srl.__version__, "revision": git_revision(), "source_hash": source_hash()}


def config_hash(stage: str, config: dict, upstream: str | None = None) -> str:
    """sha256 of the stage's name, its configuration (JSON-ready), the upstream hash and
    the code (:func:`code_version`'s ``version`` and ``source_hash``)."""
    code = code_version()
    blob = json.dumps(
        {"stage": stage, "config": config, "upstream": upstream,
         "code": {"version": code["version"], "source_hash": code["source_hash"]}},
        sort_keys=True,
    )  # fmt: skip
    return hashlib.sha256(blob.encode()).hexdigest()


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def read_marker(out_dir: Path, name: str = DONE) -> dict | None:
    path = Path(out_dir) / name
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        return None


def is_done(out_dir: Path, digest: str) -> bool:
    marker = read_marker(out_dir)
    return marker is not None and marker.get("hash") == digest


def mark_started(out_dir: Path, stage: str, digest: str) -> None:
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    _write_json(Path(out_dir) / STARTED, {"stage": stage, "hash": digest, "time": time.time()})


def mark_done(out_dir: Path, stage: str, digest: str, seconds: float, **extra) -> None:
    (Path(out_dir) / STARTED).unlink(missing_ok=True)
    _write_json(
        Path(out_dir) / DONE,
        {
            "stage": stage,
            "hash": digest,
            "seconds": round(seconds, 2),
            "time": time.time(),
            "code": code_version(),
            **extra,
        },
    )
