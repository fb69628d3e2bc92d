"""``srl-dataset-info`` writes nothing into the dataset, and draws no montage without frames."""

from __future__ import annotations

import numpy as np
from PIL import Image

from srl.cli.dataset_info import main
from tests.rewards.conftest import EPISODES
from tests.rewards.toy import write_toy_dataset


def test_a_features_dataset_gets_statistics_and_no_empty_montage(tmp_path, monkeypatch, capsys):
    data = write_toy_dataset(tmp_path / "data" / "lift-features", EPISODES)
    before = sorted(p.relative_to(data) for p in data.rglob("*"))
    monkeypatch.chdir(tmp_path)
    assert main([str(data)]) == 0
    out = capsys.readouterr().out
    assert "montage: none (a features dataset has no camera frames)" in out
    assert sorted(p.relative_to(data) for p in data.rglob("*")) == before
    assert not list(tmp_path.glob("*.png"))


def test_a_pixel_montage_goes_to_the_current_folder_not_the_dataset(tmp_path, monkeypatch, capsys):
    data = write_toy_dataset(tmp_path / "data" / "lift-both", EPISODES[:4], pixels=True)
    before = sorted(p.relative_to(data) for p in data.rglob("*"))
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main([str(data)]) == 0
    montage = work / "lift-both-montage.png"
    assert f"montage: {montage}" in capsys.readouterr().out
    assert np.asarray(Image.open(montage)).std() > 0
    assert sorted(p.relative_to(data) for p in data.rglob("*")) == before
