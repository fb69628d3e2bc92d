"""A damaged or edited manifest, an id out of range and a hash mismatch are clear errors,
naming the manifest (or file), the key and what to do, through the public API:
``TrajectoryDataset(...)`` and ``srl-dataset-info``'s ``main()``."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
import torch

from srl.cli.dataset_info import main
from srl.data import DatasetError, TrajectoryDataset
from srl.data.schema import MANIFEST, SCHEMA_VERSION, key_file
from srl.data.storage import file_record
from tests.data.faults import flip_bit


@pytest.fixture
def copy(dataset_dir, tmp_path):
    target = tmp_path / "copy"
    shutil.copytree(dataset_dir, target)
    return target


def _edit(copy, change) -> None:
    manifest = json.loads((copy / MANIFEST).read_text())
    change(manifest)
    (copy / MANIFEST).write_text(json.dumps(manifest))


def _drop_key(copy, part: str, key: str) -> None:
    """Removes ``key`` of ``part`` consistently: from the manifest's keys and files, and its file."""

    def change(manifest):
        del manifest["keys"][part][key]
        del manifest["files"][key_file(part, key)]

    _edit(copy, change)
    (copy / key_file(part, key)).unlink()


# ---------------------------------------------------------------- key sections
@pytest.mark.parametrize("part", ["steps", "final", "episodes"])
def test_a_missing_key_section_names_the_manifest_and_the_section(copy, part):
    _edit(copy, lambda m: m["keys"].pop(part))
    with pytest.raises(DatasetError) as error:
        TrajectoryDataset(copy)
    message = str(error.value)
    assert str(copy / MANIFEST) in message and f"keys.{part}" in message
    assert "regenerate" in message


def test_a_renamed_key_section_names_both_names(copy):
    _edit(copy, lambda m: m["keys"].__setitem__("step", m["keys"].pop("steps")))
    with pytest.raises(DatasetError, match=r"manifest.json: .*keys\.steps.*missing.*'step'"):
        TrajectoryDataset(copy)


def test_a_manifest_without_keys_names_the_field(copy):
    _edit(copy, lambda m: m.pop("keys"))
    with pytest.raises(DatasetError, match=r"manifest.json: no field 'keys'.*regenerate"):
        TrajectoryDataset(copy)


def test_a_key_spec_that_is_not_a_dtype_and_shape_names_the_key(copy):
    _edit(copy, lambda m: m["keys"]["steps"].__setitem__("proprio", "float32"))
    with pytest.raises(DatasetError, match=r"manifest.json: keys\.steps\.proprio .*dtype.*shape"):
        TrajectoryDataset(copy)


def test_counts_that_are_not_integers_name_the_field(copy):
    _edit(copy, lambda m: m.__setitem__("episodes", "5"))
    with pytest.raises(DatasetError, match=r"manifest.json: 'episodes' must be .*integer.*'5'"):
        TrajectoryDataset(copy)


@pytest.mark.parametrize(("part", "key"), [("steps", "episode"), ("steps", "next.done"),
                                           ("episodes", "start"), ("episodes", "length")])  # fmt: skip
def test_a_required_key_removed_everywhere_is_named(copy, part, key):
    _drop_key(copy, part, key)  # manifest, files and file agree: only the key is missing
    with pytest.raises(DatasetError, match=rf"manifest.json: keys\.{part} has no {key!r}"):
        TrajectoryDataset(copy)


# ---------------------------------------------------------------- obs
@pytest.mark.parametrize("obs", ["features", "pixels"])
def test_a_changed_obs_names_it_and_the_keys_the_files_hold(copy, obs):
    _edit(copy, lambda m: m.__setitem__("obs", obs))  # the files are an obs=both dataset's
    with pytest.raises(DatasetError) as error:
        TrajectoryDataset(copy)
    message = str(error.value)
    assert f"obs is {obs!r}" in message and "'both'" in message, message
    extra = "pixels_front" if obs == "features" else "features"
    assert extra in message


def test_an_unknown_obs_names_the_known_ones(copy):
    _edit(copy, lambda m: m.__setitem__("obs", "rgb"))
    with pytest.raises(DatasetError, match=r"obs 'rgb' is unknown.*'pixels', 'features', 'both'"):
        TrajectoryDataset(copy)


def test_observation_keys_missing_for_obs_are_named(copy):
    for part in ("steps", "final"):
        _drop_key(copy, part, "pixels_front")
    with pytest.raises(DatasetError, match=r"obs is 'both'.*missing 'pixels_front'"):
        TrajectoryDataset(copy)


# ---------------------------------------------------------------- dtypes
FLIPS = [
    ("steps", "step_count", "float64"),  # int64 -> float64: same item size
    ("steps", "episode", "float64"),
    ("episodes", "start", "float64"),
    ("steps", "proprio", "int32"),  # float32 -> int32
    ("final", "features", "int32"),
    ("steps", "action", "int32"),
    ("steps", "next.reward", "int32"),
    ("steps", "pixels_hand", "int8"),  # uint8 -> int8
    ("steps", "next.done", "uint8"),  # bool -> uint8
    ("episodes", "gt_solved", "int8"),
]


@pytest.mark.parametrize(("part", "key", "dtype"), FLIPS)
def test_a_dtype_flipped_to_one_of_the_same_size_is_refused_naming_the_key(copy, part, key, dtype):
    _edit(copy, lambda m: m["keys"][part][key].__setitem__("dtype", dtype))
    pattern = rf"manifest.json: key {re.escape(repr(key))} of {part}/ is {dtype}, but .* {key} is "
    with pytest.raises(DatasetError, match=pattern):
        TrajectoryDataset(copy)


def test_a_flipped_dtype_is_a_clear_error_of_srl_dataset_info(copy, capsys):
    _edit(copy, lambda m: m["keys"]["steps"]["step_count"].__setitem__("dtype", "float64"))
    assert main([str(copy), "--out", str(copy.parent / "m.png")]) == 2
    err = capsys.readouterr().err
    assert "'step_count' of steps/ is float64" in err and "int64" in err
    assert "Traceback" not in err


def test_a_flipped_dtype_of_an_unknown_key_is_left_to_the_file_sizes(copy):
    """Keys srl does not know (added by a user) keep whatever dtype the manifest says."""
    rows = json.loads((copy / MANIFEST).read_text())["steps"]
    path = copy / "steps" / "user_score.memmap"
    np.zeros(rows, dtype=np.float64).tofile(path)

    def change(manifest):
        manifest["keys"]["steps"]["user_score"] = {"dtype": "float64", "shape": []}
        manifest["files"][key_file("steps", "user_score")] = file_record(path)

    _edit(copy, change)
    assert TrajectoryDataset(copy).sample(4).get("user_score").dtype == torch.float64


# ---------------------------------------------------------------- ids at sample time
def test_an_episode_out_of_range_names_the_id_and_the_range(dataset_dir):
    ds = TrajectoryDataset(dataset_dir)
    with pytest.raises(IndexError, match=r"episode id 1000000 .*5 episodes, ids 0 to 4"):
        ds.episode(10**6)
    with pytest.raises(IndexError, match=r"episode id -1 .*ids 0 to 4"):
        ds.episode_rows([-1])
    with pytest.raises(IndexError, match=r"episode ids 5, 9 .*ids 0 to 4"):
        ds.subset_sampler([0, 5, 9])


def test_a_storage_row_out_of_range_is_refused_not_wrapped(dataset_dir):
    ds = TrajectoryDataset(dataset_dir)
    n = len(ds)
    with pytest.raises(IndexError, match=rf"storage row -1 .*rows 0 to {n - 1}"):
        ds.storage.get(torch.tensor([0, -1]))  # numpy would wrap it to the last row
    with pytest.raises(IndexError, match=rf"storage row {n} .*rows 0 to {n - 1}"):
        ds.storage.get([n])


def test_a_subset_sampler_of_bad_rows_fails_naming_them(dataset_dir):
    from srl.data.dataset import EpisodeSubsetSampler

    n = len(TrajectoryDataset(dataset_dir))
    sampler = EpisodeSubsetSampler(torch.tensor([n + 3]))
    ds = TrajectoryDataset(dataset_dir, batch_size=4, sampler=sampler)
    with pytest.raises(IndexError, match=rf"storage row {n + 3} "):
        ds.sample()


# ---------------------------------------------------------------- hashes
def test_a_content_hash_mismatch_names_the_file_and_the_key(copy):
    flip_bit(copy / "final" / "proprio.memmap", offset=8)
    with pytest.raises(
        DatasetError, match=r"content hash differs.*final/proprio.memmap.*key 'proprio' of final/"
    ):
        TrajectoryDataset(copy, verify=False, verify_hash=True)


def test_an_edited_content_hash_says_the_manifest_changed(copy):
    _edit(copy, lambda m: m.__setitem__("content_hash", "0" * 64))
    with pytest.raises(DatasetError, match=r"manifest.json: content hash differs.*every file"):
        TrajectoryDataset(copy, verify_hash=True)


def test_srl_dataset_info_verify_names_the_file_and_the_key(copy, capsys):
    flip_bit(copy / "steps" / "next" / "reward.memmap", offset=0)
    assert main([str(copy), "--verify", "--out", str(copy.parent / "m.png")]) == 2
    err = capsys.readouterr().err
    assert "steps/next/reward.memmap" in err and "key 'next.reward' of steps/" in err


# ---------------------------------------------------------------- schema version
@pytest.mark.parametrize("version", [str(SCHEMA_VERSION), "1", 2.0, True, None])
def test_a_schema_version_of_another_type_says_its_type(copy, version):
    _edit(copy, lambda m: m.__setitem__("schema_version", version))
    with pytest.raises(DatasetError) as error:
        TrajectoryDataset(copy)
    message = str(error.value)
    assert type(version).__name__ in message and "an integer" in message, message
    assert f"version {version}, but this srl reads version {version}" not in message


# ---------------------------------------------------------------- shapes
RESHAPES = [
    ("steps", "proprio", [6, 6]),  # the same bytes per row, read as another shape
    ("final", "proprio", [72]),
    ("steps", "next.done", []),
    ("steps", "step_count", [1]),
    ("episodes", "length", [1]),
    ("steps", "pixels_front", [64, 192, 1]),
    ("steps", "features", [2, 11]),
]


@pytest.mark.parametrize(("part", "key", "shape"), RESHAPES)
def test_a_shape_that_srl_fixes_is_checked_naming_the_key(copy, part, key, shape):
    _edit(copy, lambda m: m["keys"][part][key].__setitem__("shape", shape))
    pattern = rf"manifest.json: key {re.escape(repr(key))} of {part}/ has the shape "
    with pytest.raises(DatasetError, match=pattern + re.escape(str(shape))):
        TrajectoryDataset(copy)
