"""``srl-dataset-info``: statistics and the montage, and a clear error on a bad path."""

from __future__ import annotations

import json

import numpy as np
from PIL import Image

from srl.cli.dataset_info import main
from tests.data.conftest import LENGTHS


def test_prints_statistics_and_writes_the_montage(dataset_dir, tmp_path, capsys):
    out, stats = tmp_path / "montage.png", tmp_path / "stats.json"
    assert main([str(dataset_dir), "--out", str(out), "--json", str(stats), "--verify"]) == 0
    printed = capsys.readouterr().out
    assert "episodes: 5" in printed and f"steps: {sum(LENGTHS)}" in printed
    data = json.loads(stats.read_text())
    assert data["length_min"] == min(LENGTHS) and data["length_max"] == max(LENGTHS)
    assert 0.0 <= data["success_fraction"] <= 1.0 and len(data["success_by_quarter"]) == 4
    image = np.asarray(Image.open(out))
    assert image.shape[0] > 300 and image.std() > 10


def test_bad_path_is_a_clear_error(tmp_path, capsys):
    assert main([str(tmp_path / "missing")]) == 2
    assert "no such dataset directory" in capsys.readouterr().err
