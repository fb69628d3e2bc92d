"""``srl-dataset-info``: statistics and the montage, the behaviour-variant table, and clear
errors on a bad path or a dataset without behaviour variants."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from PIL import Image

from srl.cli.dataset_info import main
from srl.data import ShardWriter, TrajectoryDataset
from srl.data.behaviour import VARIANT_IDS
from srl.data.info import VariantCount, behaviour_table, variant_counts
from tests.data.conftest import LENGTHS
from tests.rewards.toy import toy_episode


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


def _behaviour_dataset(dest, task, episodes):
    """A toy dataset whose episodes ``(variant, length, solved)`` log ``behaviour_variant``."""
    writer = ShardWriter(dest, shard_steps=10_000)
    for index, (name, length, solved) in enumerate(episodes):
        record = toy_episode(length, length if solved else None, seed=index)
        record["steps"].set("behaviour_variant", torch.full((length, 1), VARIANT_IDS[name]))
        writer.add(index, record)
    writer.finalise(task=task, obs="features", generator={"toy": True})
    return dest


LIFT = [("expert", 30, True), ("slow", 10, True), ("expert", 20, False), ("high_grasp", 5, False)]
BOX = [("expert", 40, True), ("slip", 10, True), ("slip", 10, False)]


def test_variant_counts_and_the_behaviour_table(tmp_path):
    lift = TrajectoryDataset(
        _behaviour_dataset(tmp_path / "l", "lift", LIFT), with_ground_truth=True
    )
    box = TrajectoryDataset(_behaviour_dataset(tmp_path / "b", "box", BOX), with_ground_truth=True)
    counts = variant_counts(lift)
    assert list(counts) == ["expert", "slow", "high_grasp"]  # VARIANTS order
    assert counts["expert"] == VariantCount(solved=1, episodes=2, solved_steps=30)
    assert counts["high_grasp"] == VariantCount(solved=0, episodes=1, solved_steps=0)
    assert behaviour_table([lift, box]).splitlines() == [
        "| variant | group | lift: solved/episodes (share) | box: solved/episodes (share) |",
        "| --- | --- | --- | --- |",
        "| `expert` | expert | 1/2 (75.0%) | 1/1 (80.0%) |",
        "| `slow` | suboptimal | 1/1 (25.0%) | - |",
        "| `slip` | suboptimal | - | 1/2 (20.0%) |",
        "| `high_grasp` | failure | 0/1 | - |",
    ]
    # two datasets of one task are told apart by their directories
    assert behaviour_table([lift, lift]).splitlines()[0].startswith("| variant | group | l: ")


def test_cli_behaviour_prints_the_table(tmp_path, capsys):
    paths = [
        str(_behaviour_dataset(tmp_path / t, t, rows)) for t, rows in (("lift", LIFT), ("box", BOX))
    ]
    assert main(["--behaviour", *paths]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].endswith("| box: solved/episodes (share) |") and len(printed) == 6
    assert "| `slip` | suboptimal | - | 1/2 (20.0%) |" in printed
    assert not (tmp_path / "lift" / "montage.png").exists()


def test_behaviour_of_a_dataset_without_the_mix_is_a_clear_error(dataset_dir, capsys):
    assert main(["--behaviour", str(dataset_dir)]) == 2
    assert "no behaviour_variant (not made with a BehaviourMix)" in capsys.readouterr().err


def test_behaviour_or_path_one_of_the_two(dataset_dir, capsys):
    for argv in ([], [str(dataset_dir), "--behaviour", str(dataset_dir)]):
        with pytest.raises(SystemExit):
            main(argv)
        assert "one of the two" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--behaviour", str(dataset_dir), "--json", "x.json"])
    assert "--out and --json go with PATH" in capsys.readouterr().err
