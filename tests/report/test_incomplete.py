"""A sweep's failed and missing jobs are listed by srl-report, not left out in silence."""

from __future__ import annotations

import os

import yaml

from srl.cli.report import main
from srl.report import build_report, find_incomplete
from tests.report.synthetic import result, write


def sweep(root):
    """Six jobs launched (seed=0,1,2 x two tasks): two finished, one with a failed method,
    one killed during training, one that never ran a stage, one with no folder at all."""
    root.mkdir(parents=True)
    (root / "multirun.yaml").write_text(
        yaml.safe_dump({"hydra": {"overrides": {"task": ["seed=0,1,2", "task=box,insertion"]},
                                  "sweeper": {"params": None}}})
    )  # fmt: skip
    for job in ("box-0", "insertion-0", "box-1", "insertion-1", "box-2"):
        (root / job / ".hydra").mkdir(parents=True)
    for job, task in (("box-0", "box"), ("insertion-0", "insertion")):
        for method in ("gt", "tgr_i"):
            write(root, job, result(task=task, method=method, seed=0))
    write(root, "box-1", result(task="box", method="gt", seed=1))
    failed = root / "box-1" / "tgr_i"
    (failed / "annotate").mkdir(parents=True)
    (failed / "annotate" / "done.json").write_text("{}")
    (failed / "error.txt").write_text("Traceback ...\nValueError: tgr_i: half B of D_E is empty\n")
    killed = root / "insertion-1" / "gt"
    for stage in ("annotate", "reward", "relabel", "train"):
        (killed / stage).mkdir(parents=True)
        (killed / stage / ("started.json" if stage == "train" else "done.json")).write_text("{}")


def test_srl_report_lists_failed_and_missing_jobs(tmp_path, capsys):
    sweep(tmp_path / "sweep")
    assert main([str(tmp_path / "sweep")]) == 0
    out = capsys.readouterr().out
    assert "5 runs, 4 rows; 1 failed, 3 missing" in out
    assert (
        f"failed:  {tmp_path}/sweep/box-1/tgr_i: ValueError: tgr_i: half B of D_E is empty" in out
    )
    assert f"missing: {tmp_path}/sweep/insertion-1/gt: no result.json (stage train started" in out
    assert f"missing: {tmp_path}/sweep/box-2: no result.json and no error.txt" in out
    assert f"missing: {tmp_path}/sweep: 1 of the sweep's 6 jobs have no folder" in out
    text = (tmp_path / "sweep" / "report.md").read_text()
    assert "**1 failed and 3 missing** (listed below" in text
    assert "## Failed and missing jobs" in text
    assert f"- **failed** `{tmp_path}/sweep/box-1/tgr_i`: ValueError: tgr_i: half B" in text


def test_a_complete_sweep_lists_nothing(tmp_path):
    root = tmp_path / "sweep"
    root.mkdir()
    (root / "multirun.yaml").write_text(
        yaml.safe_dump({"hydra": {"overrides": {"task": ["seed=0,1"]}}})
    )
    for seed in (0, 1):
        (root / f"job{seed}" / ".hydra").mkdir(parents=True)
        write(root, f"job{seed}", result(method="gt", seed=seed))
    report = build_report(root)
    assert report["incomplete"] == [] and "missing" not in report["report_md"].read_text()


def test_a_later_success_clears_an_older_failure(tmp_path):
    path = write(tmp_path, "job", result(method="gt"))
    error = path.parent / "error.txt"
    error.write_text("RuntimeError: old\n")
    os.utime(error, (1, 1))  # older than the result
    assert find_incomplete(tmp_path) == []
    os.utime(error, None)  # newer: the result is stale
    (item,) = find_incomplete(tmp_path)
    assert item.status == "failed" and "result.json is from an earlier run" in item.reason


def test_a_sweep_whose_only_job_failed_names_it(tmp_path, capsys):
    (tmp_path / "job" / "tgr" / "reward").mkdir(parents=True)
    (tmp_path / "job" / "tgr" / "error.txt").write_text("ValueError: no demonstrations\n")
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no result.json found" in err and "1 failed, 0 missing:" in err
    assert "failed: " + str(tmp_path / "job" / "tgr") + ": ValueError: no demonstrations" in err
