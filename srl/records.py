"""A run's records: the small files that say what it ran and what it scored, without its
weights, checkpoints or data, copied into a folder that version control keeps.

A study on this project's machines spans sittings, and a sitting may start on a fresh machine
whose ``runs/`` is empty: what a finished cell measured survives only in its records.
``studies/capacity.py --records results/capacity`` saves each finished job's records there,
skips a job whose records say it finished, and ``srl-report --capacity results/capacity``
makes the tables from them alone.

    from srl.records import save_records
    save_records("runs/capacity/box/crr_gt-256x2-s0", "results/capacity/box/crr_gt-256x2-s0")

A record is a file of :data:`RECORD_PATTERNS`, at most :data:`MAX_RECORD_BYTES`: a larger
one is refused (:class:`RecordError`, naming it), since it is not what a record is for.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import tempfile
from pathlib import Path

__all__ = [
    "COMPLETE",
    "MAX_RECORD_BYTES",
    "RECORD_PATTERNS",
    "RecordError",
    "git_revision",
    "read_json_object",
    "read_records",
    "record_files",
    "save_records",
    "write_record",
]

#: The file that says a pipeline method's records are complete, and for which settings
#: (:mod:`srl.pipeline.records` writes it; ``srl-report`` reads which cells have one).
COMPLETE = "record.json"
RECORD_PATTERNS = (
    "config.yaml",  # the run's resolved config (srl-train)
    ".hydra/overrides.yaml",  # its command line
    "summary.json",  # provenance, evaluations during training
    "eval.jsonl",
    "eval_final_*.json",  # srl-eval of the final weights
    "failure_modes_*.json",  # studies/failure_modes.py
    "advantage_filter.json",  # studies/advantage_filter.py
    "failed.json",  # why a study job failed
    "metrics.json",  # srl-reward: V's scores, the counts, each model's history
    "reward_config.json",  # srl-reward: what decides its outputs
    "encoder.json",  # srl-encoder: what made the encoder, its loss curve
)
MAX_RECORD_BYTES = 1 << 20
_PACKAGE_DIR = Path(__file__).resolve().parent


@functools.cache
def git_revision(package_dir: Path = _PACKAGE_DIR) -> str | None:
    """``git describe --always`` of the checkout holding ``package_dir`` (srl's sources by
    default): the commit a record names, with ``-dirty`` when the code the runs read,
    ``package_dir`` and the ``conf`` folder beside it, differs from that commit (a change
    elsewhere, such as a study's copy whose ``results/`` and ``data/`` are links to
    another checkout's, is not the code's). Outside a checkout, the commit ``git archive``
    wrote into ``_revision.txt`` (``export-subst``: a frozen copy made with ``git archive
    HEAD srl conf``); ``None`` when neither says (a wheel)."""
    try:
        git = {"cwd": package_dir, "capture_output": True, "text": True, "timeout": 10}
        out = subprocess.run(["git", "describe", "--always", "--tags"], check=True, **git)
        revision = out.stdout.strip()
        if revision:
            status = subprocess.run(["git", "status", "--porcelain", "--", ".", "../conf"],
                                    check=True, **git)  # fmt: skip
            return revision + ("-dirty" if status.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        archived = (Path(package_dir) / "_revision.txt").read_text().strip()
    except OSError:
        return None
    return archived if archived and not archived.startswith("$Format") else None


class RecordError(ValueError):
    """A run's record cannot be saved (too large, or its folder is not a run's)."""


def record_files(run_dir: str | Path) -> list[Path]:
    """The records in ``run_dir``, as paths relative to it, sorted."""
    run_dir = Path(run_dir)
    found = {path for pattern in RECORD_PATTERNS for path in run_dir.glob(pattern)}
    return sorted(path.relative_to(run_dir) for path in found if path.is_file())


def _write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(handle, "wb") as out:
            out.write(data)
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would keep a shared checkout's records private
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_record(path: str | Path, data: bytes) -> None:
    """Writes one record file atomically (readable by all: a shared checkout's records).

    Raises:
        RecordError: ``data`` over :data:`MAX_RECORD_BYTES`.
    """
    if len(data) > MAX_RECORD_BYTES:
        raise RecordError(
            f"{path}: {len(data):,} bytes, over the {MAX_RECORD_BYTES:,} a record may be"
        )
    _write_atomically(Path(path), data)


def save_records(run_dir: str | Path, dest: str | Path) -> list[Path]:
    """Copies ``run_dir``'s records into ``dest`` (same relative paths); returns the ones
    written (a record already there with the same bytes is left as it is).

    ``dest`` then mirrors the run: a ``failed.json`` there that the run no longer has (the
    job was retried and finished) is removed. Nothing else in ``dest`` is touched.

    Raises:
        RecordError: ``run_dir`` holds no record, or a record is over
            :data:`MAX_RECORD_BYTES` (nothing is written then).
    """
    run_dir, dest = Path(run_dir), Path(dest)
    files = record_files(run_dir)
    if not files:
        raise RecordError(
            f"{run_dir} holds no run record ({', '.join(RECORD_PATTERNS)}): is it a run folder?"
        )
    for relative in files:
        size = (run_dir / relative).stat().st_size
        if size > MAX_RECORD_BYTES:
            raise RecordError(
                f"{run_dir / relative} is {size:,} bytes, over the {MAX_RECORD_BYTES:,} a record "
                "may be: records are a run's small files, not its data"
            )
    written = []
    for relative in files:
        data = (run_dir / relative).read_bytes()
        target = dest / relative
        if target.is_file() and target.read_bytes() == data:
            continue
        _write_atomically(target, data)
        written.append(relative)
    if not (run_dir / "failed.json").exists():
        (dest / "failed.json").unlink(missing_ok=True)
    return written


def read_json_object(path: str | Path) -> dict | None:
    """The JSON object in ``path``, or ``None`` when it is missing, unreadable, not JSON or
    not an object: for the readers that only summarise (a report line, a hint in an error
    message), where a damaged file is reported by whoever opens it for its contents."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def read_records(root: str | Path) -> list[tuple[Path, dict]]:
    """Every readable ``record.json`` under ``root`` with its contents, in path order; a
    damaged one is left out here (whoever reads that cell's record says so)."""
    records = []
    for path in sorted(Path(root).rglob(COMPLETE)):
        record = read_json_object(path)
        if record is not None:
            records.append((path, record))
    return records
