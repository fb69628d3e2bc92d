"""A pipeline study's records (``pipeline.records=DIR``): each finished method's small files,
kept in a folder version control holds, so that a study spans sittings on fresh machines.

A study here outlives its machine: ``runs/``, ``multirun/`` and ``data/`` may be empty when
the next sitting starts. With ``pipeline.records=results/study/fig3`` each method that
finishes copies its records (:mod:`srl.records`: ``result.json``, the train stage's config,
summary and evaluations, the reward's ``metrics.json``; never weights or data) into
``DIR/<job folder name>/<method>/`` with ``record.json``, which holds the method's *cell
key*: a hash of what decides its result (the generator settings, the annotate, reward,
train and evaluate stages' configurations), without the code version the stage cache also
keys on. A later run of the same cell finds its record and skips the method, on any
machine and after code changes that leave those settings as they were (``record.json`` says
which commit made it); a job whose every method is recorded does not even generate its
dataset. ``srl-report DIR`` makes the tables from the records alone.

A method that fails leaves its ``error.txt`` there instead (no ``record.json``, so the next
run tries it again), and ``srl-report DIR`` lists it as failed, not dropped.

A record made with other settings is not used: the method runs and its new record replaces
the old one (version control keeps the old; a warning names it).
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path

from srl.jobs.generate import generate_config
from srl.pipeline.cache import code_version, read_marker
from srl.records import save_records, write_record
from srl.report.results import ResultError, load_result

log = logging.getLogger(__name__)

__all__ = [
    "RECORD",
    "cell_key",
    "read_record",
    "record_dir",
    "save_method_failure",
    "save_method_records",
    "stage_seconds",
]

#: The file that says a method's records are complete, and for which settings.
RECORD = "record.json"


def cell_key(run) -> tuple[str, dict]:
    """``(key, settings)`` of a :class:`~srl.pipeline.stages.MethodRun`: the sha256 of the
    settings that decide its result (no code version), and those settings."""
    from srl.pipeline.stages import METHOD_STAGES

    settings = {
        "method": run.method,
        "generate": generate_config(run.cfg).content(),
        **{stage.name: stage.config(run) for stage in METHOD_STAGES if stage.applies(run)},
    }
    blob = json.dumps(settings, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest(), json.loads(blob)


def record_dir(records: str | Path, run) -> Path:
    """Where ``run``'s records go: ``<records>/<job folder name>/<method>``."""
    return Path(records) / run.job.dir.name / run.method


def read_record(records: str | Path, run) -> Path | None:
    """The recorded ``result.json`` of ``run``'s cell, or ``None`` when there is none for
    its current settings (no record, an incomplete one, other settings, or a result file
    srl-report cannot read: each said in the log)."""
    folder = record_dir(records, run)
    marker, result = folder / RECORD, folder / "result.json"
    if not marker.is_file():
        return None
    try:
        saved = json.loads(marker.read_text())
        load_result(result)
    except (OSError, ValueError) as error:  # ResultError and JSONDecodeError are ValueErrors
        log.warning("%s: unreadable record (%s); the method runs again", folder, error)
        return None
    key, _ = cell_key(run)
    if saved.get("key") != key:
        log.warning(
            "%s: recorded with other settings (commit %s); the method runs again and its "
            "record replaces this one", folder, saved.get("code", {}).get("revision"),
        )  # fmt: skip
        return None
    return result


def save_method_records(records: str | Path, run) -> Path:
    """Copies ``run``'s records into :func:`record_dir`, ``record.json`` last; returns the
    folder."""
    from srl.pipeline.stages import AnnotateStage, RewardStage

    folder = record_dir(records, run)
    (folder / RECORD).unlink(missing_ok=True)  # incomplete until the new one is written
    (folder / "error.txt").unlink(missing_ok=True)  # an earlier failure of this cell
    save_records(run.stage_dir("train"), folder / "train")
    if run.reads_reward:
        save_records(RewardStage.reward_dir(run), folder / "reward")
    summary = AnnotateStage.annotations(run).with_name("summary.txt")
    if summary.is_file():
        write_record(folder / "annotate" / "summary.txt", summary.read_bytes())
    result = run.dir / "result.json"
    try:
        load_result(result)
    except ResultError as error:
        raise ValueError(f"{run.method}: its result.json cannot be recorded: {error}") from None
    write_record(folder / "result.json", result.read_bytes())
    key, settings = cell_key(run)
    record = {
        "key": key, "settings": settings, "code": code_version(), "time": time.time(),
        "job": str(run.job.dir), "dataset": str(run.job.dataset),
        "dataset_hash": run.job.content_hash, "stage_seconds": stage_seconds(run),
    }  # fmt: skip
    write_record(folder / RECORD, json.dumps(record, indent=1).encode())
    return folder


def stage_seconds(run) -> dict[str, float]:
    """Wall seconds of each of ``run``'s stages as its ``done.json`` says (the time of the
    run that made the output: a stage the cache skipped keeps its first run's), for a
    study's compute table."""
    out = {}
    for stage in ("annotate", "reward", "relabel", "train", "evaluate"):
        marker = read_marker(run.stage_dir(stage))
        if marker is not None and "seconds" in marker:
            out[stage] = float(marker["seconds"])
    return out


def save_method_failure(records: str | Path, run, error_text: str) -> Path:
    """Writes ``run``'s failure (its traceback, the last 64 kB) as ``error.txt`` into
    :func:`record_dir`, where ``srl-report`` lists it as failed; returns the file."""
    path = record_dir(records, run) / "error.txt"
    write_record(path, error_text.encode()[-(64 << 10) :])
    return path
