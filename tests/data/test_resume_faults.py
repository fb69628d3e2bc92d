"""Generation never deletes what is not its own, resumes past damaged shards to the bytes of
an uninterrupted run, and stops when a collector worker fails."""

from __future__ import annotations

import json
import logging
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from srl.data import TrajectoryDataset
from srl.data.generate import GenerateConfig, generate
from srl.data.writer import COMPLETE, ShardWriter
from tests.data.faults import plant_pickle

REPO = Path(__file__).resolve().parents[2]
# One in-process worker (unpinned: a pinned one is a spawned process, seconds more per run;
# tests/data/test_portable.py has those), short episodes, a shard every ~2 episodes.
CFG = GenerateConfig(
    task="lift", obs="features", episodes=8, workers=1, max_steps=40, shard_steps=70,
    frames_per_batch=40, portable=False,
)  # fmt: skip


class _Stop(Exception):
    pass


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted dataset, and a copy of its partial directory just before finalising."""
    root = tmp_path_factory.mktemp("faults")
    manifest = generate(CFG, root / "ref", progress=False)

    def stop(self, **kwargs):
        raise _Stop

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(ShardWriter, "finalise", stop)
        with pytest.raises(_Stop):
            generate(CFG, root / "ds", progress=False)
    partial = root / "ds.partial"
    assert len(list(partial.glob("shard_*"))) >= 4
    return manifest, partial


@pytest.fixture
def partial(reference, tmp_path):
    dest = tmp_path / "ds"
    shutil.copytree(reference[1], f"{dest}.partial")
    return dest, Path(f"{dest}.partial")


def _shard(partial: Path, index: int) -> Path:
    return sorted(partial.glob("shard_*"))[index]


def _resumes_to_the_reference(dest, reference, caplog, shard: Path | None = None):
    with caplog.at_level(logging.WARNING, logger="srl.data.writer"):
        manifest = generate(CFG, dest, progress=False)
    assert (manifest.episodes, manifest.steps) == (reference.episodes, reference.steps)
    assert manifest.content_hash == reference.content_hash
    TrajectoryDataset(dest, verify_hash=True)
    if shard is not None:
        assert shard.name in caplog.text  # the damaged shard, named
    # and a later run finds it complete
    assert generate(CFG, dest, progress=False).content_hash == reference.content_hash


def test_a_removed_shard_is_generated_again(partial, reference, caplog):
    dest, part = partial
    shutil.rmtree(_shard(part, 1))
    _resumes_to_the_reference(dest, reference[0], caplog)


def test_a_removed_complete_marker_redoes_its_shard(partial, reference, caplog):
    dest, part = partial
    (_shard(part, 1) / COMPLETE).unlink()
    _resumes_to_the_reference(dest, reference[0], caplog)


@pytest.mark.parametrize(
    "damage",
    ["empty marker", "bad marker", "truncated", "flipped bit", "appended bytes", "pickle"],
)
def test_a_damaged_shard_is_named_and_generated_again(partial, reference, caplog, damage):
    dest, part = partial
    shard = _shard(part, 2)
    memmap = shard / "steps" / "proprio.memmap"
    if damage == "empty marker":
        (shard / COMPLETE).write_text("")
    elif damage == "bad marker":
        (shard / COMPLETE).write_text(json.dumps({"episodes": [0, 1]}))
    elif damage == "truncated":
        with open(memmap, "r+b") as f:
            f.truncate(memmap.stat().st_size // 2)
    elif damage == "flipped bit":
        data = bytearray(memmap.read_bytes())
        data[17] ^= 4
        memmap.write_bytes(bytes(data))
    elif damage == "appended bytes":
        with open(memmap, "ab") as f:
            f.write(b"\0" * 16)
    else:
        plant_pickle(shard / "steps", dest.parent / "pwned")
    _resumes_to_the_reference(dest, reference[0], caplog, shard)
    assert not (dest.parent / "pwned").exists()


def test_a_folder_that_is_not_a_dataset_is_never_deleted(tmp_path):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "thesis.tex").write_text("years of work")
    with pytest.raises(FileExistsError, match=rf"{victim} exists and is not an srl dataset"):
        generate(CFG, victim, progress=False)
    assert (victim / "thesis.tex").read_text() == "years of work"
    assert not Path(f"{victim}.partial").exists()


def test_a_partial_folder_that_is_not_ours_is_never_deleted(tmp_path):
    foreign = tmp_path / "victim.partial"
    (foreign / "shard_00000").mkdir(parents=True)
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match=rf"{foreign} .*not an srl partial dataset"):
        generate(CFG, tmp_path / "victim", progress=False)
    assert (foreign / "notes.txt").read_text() == "mine" and (foreign / "shard_00000").is_dir()


def test_a_foreign_file_in_a_partial_dataset_is_refused_and_kept(partial):
    dest, part = partial
    (part / "notes.txt").write_text("mine")
    shards = sorted(p.name for p in part.glob("shard_*"))
    with pytest.raises(FileExistsError, match=r"unknown entries notes.txt"):
        generate(CFG, dest, progress=False)
    assert (part / "notes.txt").exists() and sorted(p.name for p in part.glob("shard_*")) == shards


def test_a_run_killed_before_writing_its_plan_resumes(reference, tmp_path, caplog):
    dest = tmp_path / "ds"
    Path(f"{dest}.partial").mkdir()
    Path(f"{dest}.partial", "generator.json.tmp").write_text('{"task": "li')
    _resumes_to_the_reference(dest, reference[0], caplog)


def test_a_partial_dataset_with_other_settings_is_refused_and_kept(partial):
    dest, part = partial
    before = sorted(p.name for p in part.iterdir())
    other = GenerateConfig(**{**vars(CFG), "seed": 1})
    with pytest.raises(ValueError, match=r"different configuration \(seed differ"):
        generate(other, dest, progress=False)
    assert sorted(p.name for p in part.iterdir()) == before


def test_a_parent_directory_is_never_a_destination(tmp_path):
    root = tmp_path / "outer" / "root"
    root.mkdir(parents=True)
    (root / "keep.txt").write_text("keep")
    with pytest.raises(ValueError, match=r"'\.\.' .*one folder name"):
        generate(CFG, root / "..", progress=False)
    assert (root / "keep.txt").exists()


def test_data_name_is_one_folder_name():
    from srl.config.groups import DataConfig

    for name in ("..", "a/b", "../x", "/abs", "a\\b", ""):
        with pytest.raises(ValueError, match="must be one folder name"):
            DataConfig(name=name)


# the same mechanism at two points; the default run keeps the worker that fails mid-episode
@pytest.mark.parametrize("fault", [pytest.param("init", marks=pytest.mark.slow), "step"])
def test_a_failing_worker_stops_the_parent_with_its_error(tmp_path, fault):
    """In a fresh interpreter: a hang would show at its exit, which pytest's would hide."""
    proc = subprocess.run(
        [sys.executable, "-m", "tests.data.faults", fault, str(tmp_path / "ds")],
        cwd=REPO, capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert proc.returncode != 0
    assert "WorkerError: a collector worker failed" in proc.stderr
    assert "(planted fault)" in proc.stderr  # the worker's own error
