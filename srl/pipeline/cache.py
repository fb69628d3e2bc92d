"""A stage's ``done.json``: the hash of the configuration that decides its output.

A stage whose ``done.json`` holds the hash it would write now is finished and skipped;
any other is run (again) from an empty output folder. Each hash covers the upstream
stage's hash, so a change anywhere re-runs everything downstream of it.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

DONE = "done.json"
STARTED = "started.json"


def config_hash(stage: str, config: dict, upstream: str | None = None) -> str:
    """sha256 of the stage's name, its configuration (JSON-ready) and the upstream hash."""
    blob = json.dumps({"stage": stage, "config": config, "upstream": upstream}, sort_keys=True)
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
            **extra,
        },
    )
