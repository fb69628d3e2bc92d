"""result.json validation: every error names the file and the offending key."""

from __future__ import annotations

import json
import re

import pytest

from srl.report import ResultError, find_results, load_result
from tests.report.synthetic import result, write


def _write_raw(tmp_path, data) -> str:
    path = tmp_path / "job0" / "tgr_i" / "result.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def test_a_valid_result_round_trips(tmp_path):
    data = result(task="slide", method="tgr_i", seed=4, budget=2)
    run = load_result(write(tmp_path, "0", data))
    assert (run.task, run.method, run.seed, run.budget, run.agent) == (
        "slide",
        "tgr_i",
        4,
        2,
        "crr",
    )
    assert run.final == data["final"]
    assert run.reward_quality["auc_pr"] == data["reward_quality"]["auc_pr"]
    assert [it["iteration"] for it in run.reward_iterations] == [0, 1, 2]
    assert run.evaluations[-1]["step"] == 20000


def test_references_have_no_reward_quality(tmp_path):
    run = load_result(write(tmp_path, "0", result(method="gt")))
    assert run.reward_quality is None and run.reward_iterations is None and run.reward_dir is None


def _broken(mutate):
    data = result()
    mutate(data)
    return data


CASES = [
    (lambda d: d.update(schema=2), "schema", "must be 1"),
    (lambda d: d.pop("schema"), "schema", "is missing"),
    (lambda d: d.pop("task"), "task", "is missing"),
    (lambda d: d["final"].pop("return"), "final.return", "is missing"),
    (lambda d: d.update(budget="1"), "budget", "must be an integer"),
    (lambda d: d.update(seed=True), "seed", "must be an integer"),
    (lambda d: d.update(method="tgri"), "method", "must be one of"),
    (lambda d: d.update(agent="sac"), "agent", "must be one of"),
    (lambda d: d.update(supervision="step"), "supervision", "must be one of"),
    (lambda d: d["reward_quality"].pop("f_score"), "reward_quality.f_score", "is missing"),
    (lambda d: d["reward_quality"].update(auc_pr="high"), "reward_quality.auc_pr", "finite number"),
    (lambda d: d["evaluations"][2].pop("step"), "evaluations[2].step", "is missing"),
    (
        lambda d: d["evaluations"][0].update({"return": float("nan")}),
        "evaluations[0].return",
        "finite",
    ),
    (lambda d: d.update(evaluations={}), "evaluations", "must be a list"),
    (
        lambda d: d["reward_iterations"][1].pop("auc_pr"),
        "reward_iterations[1].auc_pr",
        "is missing",
    ),
    (lambda d: d.update(final=[0.5, 10.0]), "final", "must be an object"),
    (lambda d: d.update(reward_dir=3), "reward_dir", "string or null"),
]


@pytest.mark.parametrize("mutate,key,problem", CASES, ids=[c[1] + ":" + c[2] for c in CASES])
def test_bad_results_name_the_file_and_key(tmp_path, mutate, key, problem):
    path = _write_raw(tmp_path, _broken(mutate))
    with pytest.raises(ResultError) as info:
        load_result(path)
    message = str(info.value)
    assert str(path) in message
    assert f"key {key!r}" in message
    assert problem in message


def test_invalid_json_names_the_file(tmp_path):
    path = _write_raw(tmp_path, '{"schema": 1, "task": ')
    with pytest.raises(ResultError, match=re.escape(str(path)) + ".*not valid JSON"):
        load_result(path)


def test_a_top_level_list_is_rejected(tmp_path):
    path = _write_raw(tmp_path, "[1, 2]")
    with pytest.raises(ResultError, match="must be an object"):
        load_result(path)


def test_discovery_is_recursive_and_sorted(tmp_path):
    a = write(tmp_path / "multirun", "1", result(method="oril"))
    b = write(tmp_path / "multirun", "0", result(method="gt"))
    c = write(tmp_path / "multirun" / "deeper" / "still", "2", result(method="bc"))
    (tmp_path / "multirun" / "multirun.yaml").write_text("x: 1")
    assert find_results(tmp_path / "multirun") == sorted([a, b, c])


def test_an_empty_directory_is_an_error(tmp_path):
    (tmp_path / "0" / "tgr_i").mkdir(parents=True)
    (tmp_path / "0" / "tgr_i" / "metrics.json").write_text("{}")
    with pytest.raises(ResultError, match="no result.json found"):
        find_results(tmp_path)


def test_a_missing_directory_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="is not a directory"):
        find_results(tmp_path / "nope")


def test_the_report_knows_every_method_the_pipeline_runs():
    from srl.config import METHODS as PIPELINE_METHODS
    from srl.report.results import METHODS

    assert METHODS == PIPELINE_METHODS  # kept twice by the layer rules; one order
