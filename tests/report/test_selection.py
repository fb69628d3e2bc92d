"""The report's rank correlations of selection signals (V metrics, FQE) with success."""

from __future__ import annotations

import json

import pytest

from srl.report import ResultError, build_report, load_result
from srl.report.selection import rank_correlations, spearman
from tests.report.synthetic import result, write

SUCCESS = [0.2, 0.5, 0.6, 0.9]


def ranked_job(root, *, task="lift", fqe=(0.1, 0.3, 0.2, 0.4), auc=(0.9, 0.8, 0.7, 0.6)):
    """Four tgr runs of ``task`` whose success rates are SUCCESS, FQE estimates ``fqe`` and
    AUC-PR ``auc``; plus GT and BC runs, which have no reward model."""
    for seed, (success, value, a) in enumerate(zip(SUCCESS, fqe, auc)):
        quality = {"auc_pr": a, "precision": 0.5, "recall": 0.5, "f_score": 1 - a, "roc_auc": 0.5}
        data = result(task=task, method="tgr", seed=seed, final_success=success, quality=quality)
        data["ope"] = {"fqe": value, "signal": "learned", "held_out": "policy_only"}
        write(root, f"{task}_s{seed}", data)
    for method in ("gt", "bc"):
        data = result(task=task, method=method, final_success=1.0)
        data["ope"] = {"fqe": 0.0, "signal": "learned"}
        write(root, f"{task}_{method}", data)


def test_spearman_ranks_ties_and_refuses_what_is_undefined():
    assert spearman([1, 2, 3, 4], [10, 20, 40, 30]) == pytest.approx(0.8)
    assert spearman([1, 1, 2, 3], [1, 2, 3, 4]) == pytest.approx(0.9486833)  # a tie: mean rank
    assert spearman([1, 2], [2, 1]) is None
    assert spearman([1, 2, 3], [5, 5, 5]) is None
    with pytest.raises(ValueError, match="needs pairs"):
        spearman([1, 2, 3], [1, 2])


def test_rank_correlations_per_task_and_signal(tmp_path):
    ranked_job(tmp_path, task="lift")
    ranked_job(tmp_path, task="box", fqe=(0.4, 0.3, 0.2, 0.1), auc=(0.1, 0.2, 0.3, 0.4))
    out = build_report(tmp_path, tmp_path / "report")
    by = {(c.task, c.signal): c for c in out["rank_correlations"]}
    # lift: FQE ranks 1, 3, 2, 4 against success 1, 2, 3, 4; AUC-PR exactly backwards
    assert by["lift", "fqe (learned)"].rho == pytest.approx(0.8)
    assert by["lift", "auc_pr"].rho == pytest.approx(-1.0)
    assert by["lift", "f_score"].rho == pytest.approx(1.0)
    assert by["box", "fqe (learned)"].rho == pytest.approx(-1.0)
    assert by["box", "auc_pr"].rho == pytest.approx(1.0)
    # GT and BC learn no reward model: left out of every signal's ranking
    assert {c.n for c in out["rank_correlations"]} == {4}
    text = out["report_md"].read_text()
    assert "## Choosing reward models without rollouts (rank correlations)" in text
    assert "| task | AUC-PR on V | F-score on V | FQE (learned) |" in text
    assert "| lift | ρ = -1.00 (n=4) | ρ = 1.00 (n=4) | ρ = 0.80 (n=4) |" in text


def test_no_ope_no_table(tmp_path):
    write(tmp_path, "job", result(method="tgr"))
    out = build_report(tmp_path, tmp_path / "report")
    assert out["rank_correlations"] == []
    assert "without rollouts" not in out["report_md"].read_text()


def test_runs_without_ope_are_left_out_of_the_ranking(tmp_path):
    ranked_job(tmp_path)
    write(tmp_path, "extra", result(method="oril", final_success=0.0))  # no ope
    runs = [load_result(p) for p in tmp_path.rglob("result.json")]
    assert {c.n for c in rank_correlations(runs)} == {4}


def test_an_ope_entry_without_its_estimate_is_refused_naming_the_key(tmp_path):
    data = result(method="tgr")
    data["ope"] = {"signal": "learned"}
    path = write(tmp_path, "job", data)
    with pytest.raises(ResultError, match=r"key 'ope.fqe' is missing"):
        load_result(path)
    data["ope"] = {"fqe": float("nan"), "signal": "learned"}
    path.write_text(json.dumps(data))
    with pytest.raises(ResultError, match=r"key 'ope.fqe' must be a finite number"):
        load_result(path)
