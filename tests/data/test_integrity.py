"""Nothing from disk runs code, datasets open read-only, and a damaged file is refused by
default, naming it."""

from __future__ import annotations

import json
import shutil
import time

import pytest
import torch

from srl.data import DatasetError, TrajectoryDataset
from srl.data.schema import MANIFEST, SCHEMA_VERSION
from srl.data.storage import content_hash
from srl.rewards import RewardRelabel
from srl.rewards.ground_truth import GroundTruthReward
from srl.rewards.relabel import relabel_dataset
from tests.data.faults import flip_bit, plant_pickle, tree_digest


@pytest.fixture
def copy(dataset_dir, tmp_path):
    target = tmp_path / "copy"
    shutil.copytree(dataset_dir, target)
    return target


@pytest.mark.parametrize("part", ["steps", "final", "episodes"])
def test_a_planted_pickle_is_refused_without_running_it(copy, tmp_path, part):
    marker = tmp_path / "pwned"
    plant_pickle(copy / part, marker)
    with pytest.raises(DatasetError, match=rf"{part}.*unknown entr.*evil"):
        TrajectoryDataset(copy, verify=False)
    assert not marker.exists()


def test_an_unlisted_file_is_refused_naming_it(copy):
    (copy / "steps" / "next" / "bonus.memmap").write_bytes(b"\0" * 64)
    with pytest.raises(DatasetError, match=r"unknown entr.*next/bonus.memmap"):
        TrajectoryDataset(copy, verify=False)


def test_in_place_ops_on_what_a_dataset_returns_never_change_its_files(copy):
    before = tree_digest(copy)
    ds = TrajectoryDataset(copy, batch_size=16)
    ds.sample().get("proprio").add_(1)
    rows = ds.storage.get(slice(0, 10))  # the stored rows as views, no copy
    rows.get("proprio").add_(1)
    rows.get(("next", "reward")).fill_(7)
    ds.episodes.get("length").zero_()
    assert tree_digest(copy) == before
    again = TrajectoryDataset(copy, verify_hash=True)
    assert again.manifest.content_hash == ds.manifest.content_hash


def test_writing_into_the_storage_raises(copy):
    ds = TrajectoryDataset(copy)
    row = ds.storage.get(torch.arange(2))
    with pytest.raises(RuntimeError, match="read-only"):
        ds.storage.set(torch.arange(2), row)
    with pytest.raises(RuntimeError, match="read-only"):
        ds.storage[0:2] = row


def test_a_relabelled_copy_never_changes_its_source(copy, tmp_path):
    before = tree_digest(copy)
    relabelled = relabel_dataset(RewardRelabel(GroundTruthReward()), copy, tmp_path / "relabelled")
    rows = relabelled.storage.get(slice(None))
    rows.get("proprio").add_(1)  # hard-linked files
    rows.get(("next", "done")).bitwise_not_()
    assert tree_digest(copy) == before
    TrajectoryDataset(copy, verify_hash=True)


def test_one_flipped_bit_is_refused_by_default_naming_the_file(copy):
    flip_bit(copy / "steps" / "pixels_hand.memmap")
    with pytest.raises(DatasetError, match=r"steps/pixels_hand.memmap.*sha256.*'pixels_hand'"):
        TrajectoryDataset(copy)
    TrajectoryDataset(copy, verify=False)  # the option to skip it: opens


@pytest.mark.parametrize("verify", [True, False])
def test_appended_bytes_are_refused_even_without_verification(copy, verify):
    with open(copy / "final" / "proprio.memmap", "ab") as f:
        f.write(b"garbage")
    with pytest.raises(DatasetError, match=r"final/proprio.memmap: 7 bytes more than"):
        TrajectoryDataset(copy, verify=verify, verify_hash=True)


def test_a_file_changed_after_opening_is_verified_again(copy):
    TrajectoryDataset(copy)
    time.sleep(0.01)  # a new modification time
    flip_bit(copy / "episodes" / "length.memmap", offset=3)
    with pytest.raises(DatasetError, match=r"episodes/length.memmap.*sha256"):
        TrajectoryDataset(copy)


def test_a_dataset_of_the_previous_schema_says_regenerate(copy):
    manifest = json.loads((copy / MANIFEST).read_text())
    manifest["schema_version"] = SCHEMA_VERSION - 1
    manifest.pop("files", None)
    (copy / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(
        DatasetError,
        match=rf"schema version {SCHEMA_VERSION - 1}, but this srl reads version "
        rf"{SCHEMA_VERSION}; regenerate the dataset",
    ):
        TrajectoryDataset(copy)
    assert SCHEMA_VERSION >= 2  # the per-file checksums are version 2


def test_the_manifest_records_each_file_and_its_checksum(dataset_dir):
    manifest = json.loads((dataset_dir / MANIFEST).read_text())
    files = {p.relative_to(dataset_dir).as_posix() for p in dataset_dir.rglob("*") if p.is_file()}
    assert set(manifest["files"]) == files - {MANIFEST}
    for name, record in manifest["files"].items():
        assert record["bytes"] == (dataset_dir / name).stat().st_size
        assert len(record["sha256"]) == 64
    ds = TrajectoryDataset(dataset_dir)
    parts = [("steps", ds._steps), ("final", ds._storage.final), ("episodes", ds._episodes)]
    assert content_hash(parts) == ds.manifest.content_hash


def test_a_relabelled_copy_never_replaces_a_folder_that_is_not_a_dataset(dataset_dir, tmp_path):
    from srl.data.writer import DestinationError

    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "notes.txt").write_text("mine")
    with pytest.raises(DestinationError, match=rf"{victim} exists and is not a dataset"):
        relabel_dataset(RewardRelabel(GroundTruthReward()), dataset_dir, victim)
    assert (victim / "notes.txt").read_text() == "mine"
