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

The cell key holds the generator's settings, not the dataset's content: a fresh machine
regenerates the dataset from them. If it generates other content (another MuJoCo build or
CPU can), new cells would sit beside ones made on other data, so :func:`check_dataset`
refuses the job before any method runs, naming the records and what to do.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path

from srl.data.portable import LEVEL
from srl.data.schema import MANIFEST
from srl.jobs.generate import generate_config
from srl.pipeline.cache import code_version, read_marker
from srl.records import COMPLETE, read_json_object, read_records, save_records, write_record
from srl.report.results import ResultError, load_result

log = logging.getLogger(__name__)

__all__ = [
    "RECORD",
    "cell_key",
    "check_dataset",
    "read_record",
    "record_dir",
    "save_method_failure",
    "save_method_records",
    "stage_seconds",
]

#: The file that says a method's records are complete, and for which settings.
RECORD = COMPLETE


def cell_key(run) -> tuple[str, dict]:
    """``(key, settings)`` of a :class:`~srl.pipeline.stages.MethodRun`: the sha256 of the
    settings that decide its result (no code version), and those settings."""
    from srl.config import validate
    from srl.pipeline.stages import METHOD_STAGES

    source = run.base if run.base is not None else run  # a pick: its method before selection
    settings = {
        "method": run.method,
        "generate": generate_config(source.cfg).content(),
        **{stage.name: stage.config(source) for stage in METHOD_STAGES if stage.applies(source)},
    }
    if run.selected_by is not None:  # the grid and the metric decide which model it gets
        select = validate(source.cfg)["pipeline"].select
        settings["select"] = {
            "metric": run.selected_by,
            "candidates": select.candidates(run.method),
        }
    blob = json.dumps(settings, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest(), json.loads(blob)


def record_dir(records: str | Path, run) -> Path:
    """Where ``run``'s records go: ``<records>/<job folder name>/<method>`` (a selection's
    pick: ``.../<method>/best-<metric>``)."""
    return Path(records) / run.job.dir.name / run.dir.relative_to(run.job.dir)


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
    if run.base is not None:  # a pick: its method's earlier failure is not this run's
        (record_dir(records, run.base) / "error.txt").unlink(missing_ok=True)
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
        raise ValueError(f"{run.label}: its result.json cannot be recorded: {error}") from None
    write_record(folder / "result.json", result.read_bytes())
    if run.selected_by is not None:  # every candidate's V scores: what the pick was made from
        write_record(folder / "selection.json", (run.base.dir / "selection.json").read_bytes())
    key, settings = cell_key(run)
    record = {
        "key": key, "settings": settings, "code": code_version(), "time": time.time(),
        "job": str(run.job.dir), "dataset": str(run.job.dataset),
        "dataset_hash": run.job.content_hash, "stage_seconds": stage_seconds(run),
    }  # fmt: skip
    write_record(folder / RECORD, json.dumps(record, indent=1).encode())
    return folder


def _seconds(folder: Path) -> float | None:
    marker = read_marker(folder)
    return float(marker["seconds"]) if marker is not None and "seconds" in marker else None


def stage_seconds(run) -> dict[str, float]:
    """Wall seconds of each of ``run``'s stages as its ``done.json`` says (the time of the
    run that made the output: a stage the cache skipped keeps its first run's), for a
    study's compute table.

    A selection's picks share work, and each second is counted once over them: the first
    metric's pick holds every candidate's annotate and reward seconds, the first pick of a
    candidate its relabel and train seconds, every pick its own evaluate seconds."""
    stages = ("annotate", "reward", "relabel", "train", "evaluate")
    if run.selected_by is None:
        found = {stage: _seconds(run.stage_dir(stage)) for stage in stages}
        return {stage: seconds for stage, seconds in found.items() if seconds is not None}
    from srl.config import validate
    from srl.report.results import CANDIDATES_DIR

    metrics = validate(run.base.cfg)["pipeline"].select.metrics
    picks = json.loads((run.base.dir / "selection.json").read_text())["picks"]
    owner = next(m for m in metrics if picks[m] == picks[run.selected_by])
    owned = ["evaluate"] + (["relabel", "train"] if owner == run.selected_by else [])
    out = {}
    for stage in owned:
        if (seconds := _seconds(run.stage_dir(stage))) is not None:
            out[stage] = seconds
    if run.selected_by == metrics[0]:
        for stage in ("annotate", "reward"):
            found = [_seconds(c / stage) for c in sorted((run.base.dir / CANDIDATES_DIR).iterdir())]
            out[stage] = sum(s for s in found if s is not None)
    return out


def check_dataset(records: str | Path, job) -> None:
    """Refuses ``job`` when ``records`` holds cells made with its generator settings on a
    dataset of other content than ``job.dataset``'s (``job.content_hash``).

    Raises:
        ValueError: naming the dataset, both content hashes, a record made on the other
            one, and the two ways on (the dataset those records were made on, or another
            records folder).
    """
    if job.content_hash is None:
        return
    generate = json.loads(json.dumps(generate_config(job.cfg).content(), default=str))
    others: dict[str, list[Path]] = {}
    for marker, saved in read_records(records):  # a damaged one: read_record says so
        if saved.get("settings", {}).get("generate") != generate:
            continue
        recorded = saved.get("dataset_hash")
        if recorded and recorded != job.content_hash:
            others.setdefault(recorded, []).append(marker.parent)
    if not others:
        return
    recorded, folders = max(others.items(), key=lambda item: len(item[1]))
    raise ValueError(
        f"{job.dataset}: its content hash {job.content_hash[:12]} is not the one that "
        f"{len(folders)} record(s) in {records} with the same generator settings were made "
        f"on ({recorded[:12]}, e.g. {folders[0]}): this machine generated other data from "
        "those settings (another CPU's arithmetic, another MuJoCo build, or a change to the "
        "generator), and new cells would be compared with cells on other data. Nothing was "
        "run. Run on the dataset those records were made on (data.root=...), or keep this "
        f"study's records in another folder (pipeline.records=...).{unpinned_hint(job.dataset)}"
    )


def unpinned_hint(dataset: Path) -> str:
    """What to add to a refusal when ``dataset`` was generated with its CPU's own arithmetic
    (a manifest without a pinned level, :mod:`srl.data.portable`), else ``""``."""
    manifest = read_json_object(Path(dataset) / MANIFEST)
    if manifest is None:
        return ""
    arithmetic = manifest.get("arithmetic") or {}  # an older srl's manifest: none
    if not isinstance(arithmetic, dict) or arithmetic.get("pinned"):
        return ""
    return (
        f" {dataset} was generated with its CPU's own arithmetic (its manifest names no "
        "pinned level): generated again into another data.root by this srl, whose workers "
        f"are pinned to {LEVEL} (generate.portable), it holds the bytes that the same "
        "settings give on any x86-64 CPU with AVX2."
    )


def save_method_failure(records: str | Path, run, error_text: str) -> Path:
    """Writes ``run``'s failure (its traceback, the last 64 kB) as ``error.txt`` into
    :func:`record_dir`, where ``srl-report`` lists it as failed; returns the file."""
    path = record_dir(records, run) / "error.txt"
    write_record(path, error_text.encode()[-(64 << 10) :])
    return path
