"""``result.json``'s TGR-i rows: the combined model's scores per iteration, the heads beside."""

from __future__ import annotations

import pytest

from srl.pipeline.stages import reward_iterations

KEYS = ("precision", "recall", "f_score", "auc_pr", "roc_auc")


def head(name: str, value: float) -> dict:
    scores = {k: value for k in KEYS}
    return {"name": name, "best_step": 10, "history": [{"step": 10, **scores}]}


def test_iterations_take_the_combined_models_scores_and_keep_the_heads():
    models = [head("tgr_i-A0", 0.2), head("tgr_i-B0", 0.4), head("tgr_i-A1", 0.6),
              head("tgr_i-B1", 0.8), head("tgr_i-distilled", 0.7), {"name": "other"}]  # fmt: skip
    combined = [
        {"iteration": 0, **{k: 0.9 for k in KEYS}},
        {"iteration": 1, **{k: 0.1 for k in KEYS}},
    ]
    rows = reward_iterations(models, combined)
    assert [r["iteration"] for r in rows] == [0, 1]
    assert rows[0]["auc_pr"] == 0.9 and rows[1]["auc_pr"] == 0.1
    assert rows[1]["heads"]["A"]["auc_pr"] == 0.6 and rows[1]["heads"]["B"]["auc_pr"] == 0.8
    # metrics.json written before "iterations" existed: the mean of the heads
    assert reward_iterations(models)[0]["auc_pr"] == pytest.approx(0.3)
    assert reward_iterations([{"name": "oril"}]) is None
