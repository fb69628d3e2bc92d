"""TrajectoryStorage.sample_only: a training batch gathers only what its loss reads."""

from __future__ import annotations

import pytest
import torch

from srl.data import TrajectoryDataset
from srl.jobs.train import stored_keys


def test_sample_only_gathers_the_named_keys_and_next_observations(dataset_dir):
    ds = TrajectoryDataset(dataset_dir, batch_size=16)
    rows = torch.arange(0, len(ds.storage), 7)
    full = ds.storage.get(rows)
    ds.storage.sample_only(["action", "features", ("next", "reward"), ("next", "features")])
    part = ds.storage.get(rows)
    assert set(part.keys(True, True)) == {
        "action", "features", ("next", "reward"), ("next", "features")
    }  # fmt: skip
    for key in part.keys(True, True):
        assert torch.equal(part[key], full[key]), key  # same rows, episode ends included
    ds.storage.sample_only(["action", ("next", "done")])  # no next observation at all
    assert set(ds.storage.get(rows).keys(True, True)) == {"action", ("next", "done")}
    assert "pixels_front" in ds.storage[:2].keys()  # slice reads keep every key
    ds.storage.sample_only(None)
    assert set(ds.storage.get(rows).keys(True, True)) == set(full.keys(True, True))


def test_sample_only_refuses_a_key_the_dataset_does_not_hold(dataset_dir):
    ds = TrajectoryDataset(dataset_dir, batch_size=16)
    with pytest.raises(KeyError, match="hand_frame"):
        ds.storage.sample_only(["action", "hand_frame"])


def test_stored_keys_replace_what_the_batch_transforms_write():
    keys = stored_keys(
        ["action", "hand_frame", ("next", "reward"), "return_to_go"],
        {"hand_frame": ("features", "proprio"), "return_to_go": ()},
    )
    assert keys == ["action", "features", "proprio", ("next", "reward")]
