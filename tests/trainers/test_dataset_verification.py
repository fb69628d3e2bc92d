"""srl-train and srl-reward check the files they read against the manifest by default;
``data.verify=false`` skips it."""

from __future__ import annotations

import shutil

import pytest
from hydra import compose, initialize_config_dir

import srl.jobs.reward
from srl.data import DatasetError
from srl.jobs.train import build
from tests.trainers.test_trainer import CONF, make_cfg


@pytest.fixture
def flipped(relabelled_dir, tmp_path):
    """A copy of the relabelled dataset with one bit of one action flipped."""
    copy = tmp_path / "flipped"
    shutil.copytree(relabelled_dir, copy)
    path = copy / "steps" / "action.memmap"
    data = bytearray(path.read_bytes())
    data[41] ^= 1
    path.write_bytes(bytes(data))
    return copy


def test_training_refuses_a_flipped_bit_unless_told_not_to_verify(flipped, tmp_path):
    with pytest.raises(DatasetError, match=r"steps/action.memmap: its sha256 differs"):
        build(make_cfg(flipped), tmp_path / "run")
    trainer, _ = build(make_cfg(flipped, "data.verify=false"), tmp_path / "unverified")
    assert trainer.dataset.root == flipped


class _Opened(Exception):
    pass


def test_reward_learning_refuses_a_flipped_bit_unless_told_not_to_verify(
    flipped, tmp_path, monkeypatch
):
    def stop(dataset, **kwargs):
        raise _Opened

    monkeypatch.setattr(srl.jobs.reward, "annotate", stop)  # what comes after the opening
    base = [
        "task=lift", "obs=features", "scale=tiny", "reward=tgr",
        f"data.root={flipped.parent}", f"data.name={flipped.name}",
    ]  # fmt: skip
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        checked = compose("config", overrides=base)
        unchecked = compose("config", overrides=[*base, "data.verify=false"])
    with pytest.raises(DatasetError, match=r"steps/action.memmap: its sha256 differs"):
        srl.jobs.reward.run_reward(checked, tmp_path / "checked")
    with pytest.raises(_Opened):
        srl.jobs.reward.run_reward(unchecked, tmp_path / "unchecked")
