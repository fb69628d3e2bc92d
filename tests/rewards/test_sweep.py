"""Selecting the best run of a sweep from the runs' metrics.json."""

from __future__ import annotations

import json

import pytest

from srl.rewards.sweep import best_run, read_quality, sweep_qualities


def write(dir_, precision, auc_pr):
    dir_.mkdir(parents=True)
    q = dict(precision=precision, recall=0.5, f_score=0.5, auc_pr=auc_pr, roc_auc=0.9,
             n_steps=100, n_positive=5)  # fmt: skip
    (dir_ / "metrics.json").write_text(json.dumps({"quality": q, "method": "tgr"}))


def test_best_run_per_metric(tmp_path):
    write(tmp_path / "reward.t0=100" / "reward=tgr,supervision=episode,budget=1", 0.9, 0.4)
    write(tmp_path / "reward.t0=150" / "reward=tgr,supervision=episode,budget=1", 0.6, 0.7)
    assert len(sweep_qualities(tmp_path)) == 2
    assert best_run(tmp_path, "precision").parent.name == "reward.t0=100"
    assert best_run(tmp_path, "auc_pr").parent.name == "reward.t0=150"
    with pytest.raises(FileNotFoundError, match="no srl-reward run"):
        sweep_qualities(tmp_path / "reward.t0=100" / "nothing")


@pytest.mark.parametrize(
    "text",
    ["{not json", json.dumps({"method": "tgr"}), json.dumps({"quality": {"precision": 2.0}}),
     json.dumps({"quality": [1, 2]})],
    ids=["not-json", "no-quality", "bad-quality", "not-a-dict"],
)  # fmt: skip
def test_a_damaged_metrics_file_is_refused_naming_it(tmp_path, text):
    write(tmp_path / "good", 0.9, 0.4)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "metrics.json").write_text(text)
    with pytest.raises(ValueError, match=r"bad/metrics\.json: not an srl-reward metrics\.json"):
        sweep_qualities(tmp_path)
    with pytest.raises(ValueError, match="metrics.json"):
        read_quality(tmp_path / "bad" / "metrics.json")
    assert read_quality(tmp_path / "good" / "metrics.json").precision == 0.9
