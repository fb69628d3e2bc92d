"""The study's plan (srl-study's plan.json): every cell of a figure's sweeps, named as the
records name them, and the report's table of what is done, failed and not yet recorded."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from srl.pipeline import plan
from srl.pipeline.cache import source_hash
from srl.pipeline.plan import experiment_cells
from srl.report import build_report
from srl.report.plan import PLAN, PLAN_FORMAT, cell_status, read_plan
from tests.report.synthetic import result


def test_the_plan_is_the_whole_sweep_named_as_the_records_are():
    # task and seed are swept by the experiment: given here, they narrow a sitting's run,
    # not the plan; scale and obs name the folders
    cells = experiment_cells("fig3_paper_crr", ["scale=cpu", "obs=both", "task=box", "seed=0"])
    assert len(cells) == 4 * 3
    assert {c.value("task") for c in cells} == {"box", "insertion", "slide", "stack_banana"}
    first = cells[0]
    assert first.job == (
        "task=box,obs=both,method=gt,agent=crr,supervision=episode,budget=1,scale=cpu,seed=0"
    )
    assert first.methods == ("gt",) and first.value("seed") == "0"
    # each method's record key as the configs give it now; seeds are other cells
    assert set(first.keys) == {"gt"} and len(first.keys["gt"]) == 64
    assert len({c.keys["gt"] for c in cells}) == len(cells)


def _plan(root: Path, jobs: list[tuple[str, str, str]]) -> None:
    cells = [
        {"experiment": "fig3_episode_level", "job": job, "methods": [method],
         "overrides": [f"pipeline.methods=[{method}]", f"seed={seed}"]}
        for job, method, seed in jobs
    ]  # fmt: skip
    root.mkdir(parents=True, exist_ok=True)
    (root / PLAN).write_text(json.dumps({"format": PLAN_FORMAT, "cells": cells}))


def test_the_report_lists_every_planned_cell_done_failed_or_not_yet(tmp_path):
    root = tmp_path / "fig3"
    jobs = [("gt-0", "gt", "0"), ("gt-1", "gt", "1"), ("oril-0", "oril", "0"),
            ("oril-1", "oril", "1"), ("tgr-0", "tgr", "0"), ("tgr-1", "tgr", "1")]  # fmt: skip
    _plan(root, jobs)
    done = root / "gt-0" / "gt"
    done.mkdir(parents=True)
    (done / "result.json").write_text(json.dumps(result(method="gt", final_success=0.24)))
    (done / "record.json").write_text("{}")
    pick = root / "oril-0" / "oril" / "best-auc_pr"  # a selection: its AUC-PR pick
    pick.mkdir(parents=True)
    (pick / "result.json").write_text(json.dumps(result(method="oril", final_success=0.5)))
    (pick / "record.json").write_text("{}")
    (root / "oril-1" / "oril").mkdir(parents=True)
    (root / "oril-1" / "oril" / "error.txt").write_text("ValueError: half B of D_E is empty\n")
    # a result without its record.json is not recorded (save_method_records writes it last)
    (root / "gt-1" / "gt").mkdir(parents=True)
    (root / "gt-1" / "gt" / "result.json").write_text(json.dumps(result(method="gt")))
    # a selection still running: two of its three picks recorded, not the AUC-PR one
    picks = {"auc_pr": "lr=3e-4", "f_score": "lr=1e-4", "precision": "lr=1e-4"}
    for metric in ("f_score", "precision"):
        pick = root / "tgr-1" / "tgr" / f"best-{metric}"
        pick.mkdir(parents=True)
        data = result(method="tgr", seed=1, final_success=0.22)
        (pick / "result.json").write_text(json.dumps(data))
        (pick / "selection.json").write_text(json.dumps({"picks": picks, "scores": {}}))
        (pick / "record.json").write_text("{}")
    cells = read_plan(root)
    assert [cell_status(root, c)[c.methods[0]][0] for c in cells] == [
        "done", "not run", "done", "failed", "not run", "in part",
    ]  # fmt: skip
    text = build_report(root, tmp_path / "page", skip_invalid=True)["report_md"].read_text()
    section = text.split("## Planned cells")[1].split("\n## ")[0]
    assert (
        "2 of the plan's 6 method runs are recorded, 1 in part, 1 failed, 2 not recorded yet"
        in section
    )
    assert "| fig3_episode_level | pipeline.methods=[gt] | 24% | not run |" in section
    claims = text.split("## The paper's claims")[1].split("\n## ")[0]  # a study's figure:
    assert "on the study's claims page" in claims and "[claims.md](../claims.md)" in claims
    assert "| fig3_episode_level | pipeline.methods=[oril] | 50% | failed |" in section
    assert (
        "| fig3_episode_level | pipeline.methods=[tgr] | not run | "
        "22% (in part: f_score, precision picks) |" in section
    )
    # its last pick recorded, the cell is done and shows the AUC-PR pick
    pick = root / "tgr-1" / "tgr" / "best-auc_pr"
    pick.mkdir()
    (pick / "result.json").write_text(json.dumps(result(method="tgr", seed=1, final_success=0.3)))
    (pick / "record.json").write_text("{}")
    assert cell_status(root, cells[-1])["tgr"] == ("done", pick / "result.json")


def test_the_plan_says_what_its_unrecorded_runs_cost_at_the_recorded_costs(tmp_path):
    from srl.report.plan import method_hours

    root = tmp_path / "fig3"
    jobs = [(f"gt-{s}", "gt", str(s)) for s in range(3)] + [
        (f"tgr-{s}", "tgr", str(s)) for s in range(2)
    ]
    _plan(root, [*jobs, ("bc-0", "bc", "0")])
    for job, seconds in (
        ("gt-0", {"train": 1800.0, "evaluate": 1800.0}),
        ("gt-1", {"train": 10800.0}),
    ):
        done = root / job / "gt"
        done.mkdir(parents=True)
        (done / "result.json").write_text(json.dumps(result(method="gt")))
        (done / "record.json").write_text(json.dumps({"stage_seconds": seconds}))
    for metric, seconds in (
        ("auc_pr", {"reward": 5400.0, "train": 900.0}),
        ("f_score", {"train": 900.0}),
    ):
        pick = root / "tgr-0" / "tgr" / f"best-{metric}"  # the candidates' reward: one pick's
        pick.mkdir(parents=True)
        (pick / "result.json").write_text(json.dumps(result(method="tgr")))
        (pick / "record.json").write_text(json.dumps({"stage_seconds": seconds}))
    cells = read_plan(root)
    assert [method_hours(root, c, c.methods[0]) for c in cells] == [1.0, 3.0, None, 2.0, None, None]
    text = build_report(root, tmp_path / "page", skip_invalid=True)["report_md"].read_text()
    line = next(x for x in text.splitlines() if x.startswith("**To finish:**"))
    # gt: one cell left at the median of 1 h and 3 h; tgr: one at 2 h; bc: nothing to go by
    assert "3 method runs not recorded" in line and "about **4.0 core-hours**" in line
    assert "gt 1 × 2.00 h (median of 2); tgr 1 × 2.00 h (median of 1)" in line
    assert "no recorded cell to go by for bc (1 run, not counted)" in line
    # the study's claims page sums them over its folders
    from srl.report import claims_page

    page = claims_page([root])
    assert "## Compute" in page and "| all | 6.00 |" in page  # gt 1 + 3 h, tgr 1.75 + 0.25 h
    assert f"`{root}`: 3 runs to go, about 4.0 core-hours (and bc, with no recorded" in page


def test_a_record_of_other_settings_than_the_plans_is_shown_as_such(tmp_path):
    root = tmp_path / "fig3"
    _plan(root, [("gt-0", "gt", "0"), ("gt-1", "gt", "1"), ("tgr-0", "tgr", "0")])
    data = json.loads((root / PLAN).read_text())
    keys = [
        {"gt": "a" * 64},
        {"gt": "b" * 64},
        {f"tgr/best-{m}": m * 4 for m in ("auc_pr", "f_score")},
    ]
    for cell, planned in zip(data["cells"], keys):
        cell["keys"] = planned
    (root / PLAN).write_text(json.dumps(data))
    records = {"gt-0/gt": "a" * 64, "gt-1/gt": "c" * 64,  # the configs changed since
               "tgr-0/tgr/best-auc_pr": "auc_pr" * 4, "tgr-0/tgr/best-f_score": "old"}  # fmt: skip
    for folder, key in records.items():
        (root / folder).mkdir(parents=True)
        method = folder.split("/")[1]
        written = result(method=method, final_success=0.5)
        (root / folder / "result.json").write_text(json.dumps(written))
        (root / folder / "record.json").write_text(json.dumps({"key": key}))
    cells = read_plan(root)
    assert [cell_status(root, c)[c.methods[0]][0] for c in cells] == [
        "done", "other settings", "other settings",  # one of tgr's picks is stale
    ]  # fmt: skip
    (root / "tgr-0/tgr/best-f_score/record.json").write_text(json.dumps({"key": "f_score" * 4}))
    assert cell_status(root, cells[2])["tgr"][0] == "done"
    text = build_report(root, tmp_path / "page", skip_invalid=True)["report_md"].read_text()
    section = text.split("## Planned cells")[1].split("\n## ")[0]
    assert "2 of the plan's 3 method runs are recorded, 1 recorded with other settings" in section
    assert "| fig3_episode_level | pipeline.methods=[gt] | 50% | 50% (other settings) |" in section
    # a plan written before srl kept keys: every record counts as made with its settings
    for cell in data["cells"]:
        del cell["keys"]
    (root / PLAN).write_text(json.dumps(data))
    assert cell_status(root, read_plan(root)[1])["gt"][0] == "done"
    data["cells"][0]["keys"] = {"gt": 1}
    (root / PLAN).write_text(json.dumps(data))
    with pytest.raises(ValueError, match="its keys are not strings"):
        read_plan(root)


def test_a_damaged_plan_is_refused_naming_it(tmp_path):
    assert read_plan(tmp_path) is None  # no plan: the report has no such section
    (tmp_path / PLAN).write_text('{"format": "something else"}')
    with pytest.raises(
        ValueError, match=r"plan.json is not a study plan .*srl-study --report-only"
    ):
        read_plan(tmp_path)
    (tmp_path / PLAN).write_text("{not json")
    with pytest.raises(ValueError, match="is not a study plan"):
        read_plan(tmp_path)


def test_a_plan_of_the_same_inputs_is_kept_and_other_inputs_write_it_again(tmp_path, monkeypatch):
    made = []

    def cells(experiment, overrides):
        made.append((experiment, tuple(overrides)))
        return [plan.PlannedCell(experiment, ("seed=0",), f"{experiment}-job", ("gt",))]

    monkeypatch.setattr(plan, "experiment_cells", cells)
    first = plan.write_plan(tmp_path, "fig3", ["a", "b"], ["scale=cpu"])
    assert [c.job for c in first] == ["a-job", "b-job"] and len(made) == 2
    assert plan.write_plan(tmp_path, "fig3", ["a", "b"], ["scale=cpu"]) == first
    assert len(made) == 2  # kept: nothing composed
    plan.write_plan(tmp_path, "fig3", ["a", "b"], ["scale=paper"])
    assert len(made) == 4 and read_plan(tmp_path)[0].job == "a-job"
    # a kept plan whose cells are damaged (or not an object at all) is composed again
    path = tmp_path / "plan.json"
    data = json.loads(path.read_text())
    for damaged in ({**data, "cells": [{"job": "x"}]}, [data]):
        path.write_text(json.dumps(damaged))
        assert plan.write_plan(tmp_path, "fig3", ["a", "b"], ["scale=paper"])[0].job == "a-job"
    assert len(made) == 8


def test_the_plan_key_follows_the_configs_not_the_learners(package_copies):
    package, other = package_copies
    digest = source_hash.__wrapped__  # uncached: each call reads the files

    def key(folder):
        return digest(folder, plan.composes)

    assert key(package) == key(other)
    learner = package / "objectives" / "crr.py"
    learner.write_text(learner.read_text() + "\n# a faster update\n")
    assert key(package) == key(other)  # the plan, and its file, stay as they were
    assert digest(package) != digest(other)  # while every stage's key moves
    for edited, change in (
        (package / "conf" / "config.yaml", ("gamma: 0.99", "gamma: 0.9")),
        (package / "config" / "__init__.py", ("", "# a resolver\n")),
        (package / "pipeline" / "plan.py", ("", "# how cells are named\n")),
        (package / "pipeline" / "stages.py", ("", "# what a stage's key holds\n")),
    ):
        before = edited.read_text()
        edited.write_text(before.replace(*change, 1) if change[0] else change[1] + before)
        assert key(package) != key(other), edited
        edited.write_text(before)
        assert key(package) == key(other)
