"""The capacity study: ``studies/capacity.py``'s commands, skipping, failure records, and
``srl-report --capacity``'s table on fake run folders (one tiny real study, slow)."""

from __future__ import annotations

import csv
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from srl.cli.report import main as report_main
from srl.report.capacity import (
    CapacityRun,
    capacity_table,
    choose_net,
    failure_modes_name,
    failure_table,
    parse_net,
    report_eval_name,
)

REPO = Path(__file__).resolve().parents[2]


def _load_script(name: str):
    spec = importlib.util.spec_from_file_location(f"{name}_study", REPO / f"studies/{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


study = _load_script("capacity")


def fake_run(root, task, method, net, seed, *, report=None, selection=None, eval_seed=2000,
             failed=None):  # fmt: skip
    """A run folder as studies/capacity.py leaves it: summary.json and config.yaml after
    training, the report evaluation after srl-eval, failed.json after a failure."""
    run = Path(root) / task / f"{method}-{net}-s{seed}"
    run.mkdir(parents=True)
    if selection is not None:
        evaluations = [{"step": 100, "success_rate": 0.0, "return": 0.0},
                       {"step": 200, "success_rate": selection, "return": 1.0}]  # fmt: skip
        (run / "summary.json").write_text(json.dumps({"steps": 200, "evaluations": evaluations}))
        (run / "config.yaml").write_text(f"train:\n  eval_seed: {eval_seed}\n")
    if report is not None:
        (run / report_eval_name()).write_text(json.dumps({"success_rate": report, "seed": 1000}))
    if failed is not None:
        (run / "failed.json").write_text(
            json.dumps({"stage": failed, "reason": "exit status 2", "log": "train.log"})
        )
    return run


def _study_json(root, **extra):
    root.mkdir(parents=True, exist_ok=True)
    study_file = {"selection_seed": 2000, "report_seed": 1000, "report_episodes": 50,
                  "starts": [{"command": "python studies/capacity.py", "commit": "abc1234"}],
                  **extra}  # fmt: skip
    (root / "study.json").write_text(json.dumps(study_file))


def test_parse_net_and_its_errors():
    assert parse_net("512x3") == [512, 512, 512]
    for bad in ("512", "0x2", "512x0", "512-3"):
        with pytest.raises(ValueError, match="WIDTHxDEPTH"):
            parse_net(bad)


def _runs(figures):
    """CapacityRuns from (task, method, net, report, selection) tuples, seed 0."""
    return [CapacityRun(t, m, n, 0, "", "done", report=r, selection=s)
            for t, m, n, r, s in figures]  # fmt: skip


def test_the_rule_takes_the_best_crr_gt_among_nets_meeting_the_bar_on_the_selection_seed():
    runs = _runs([
        # the report figures favour 256x2; the selection figures 512x3
        ("box", "crr_gt", "512x3", 0.1, 0.6), ("box", "bc_solved", "512x3", 0.2, 0.5),
        ("box", "crr_gt", "256x2", 0.9, 0.45), ("box", "bc_solved", "256x2", 0.9, 0.5),
        ("lift", "crr_gt", "512x3", 0.1, 0.7), ("lift", "bc_solved", "512x3", 0.9, 0.7),
        ("lift", "crr_gt", "256x2", 0.9, 0.8), ("lift", "bc_solved", "256x2", 0.9, 0.4),
    ])  # fmt: skip
    chosen, scores = choose_net(runs)
    assert chosen == "512x3"
    assert scores == {"256x2": pytest.approx(0.625), "512x3": pytest.approx(0.65)}
    runs[0].selection = 0.4  # 512x3's box now 0.8x BC: under the bar, 256x2 meets it
    assert choose_net(runs)[0] == "256x2"
    runs[2].selection = 0.3  # neither meets it: the higher mean (0.55 against 0.55): smaller
    assert choose_net(runs)[0] == "256x2"


def test_the_rule_handles_a_bc_of_zero():
    runs = _runs([("box", "crr_gt", "256x2", 0, 0.0), ("box", "bc_solved", "256x2", 0, 0.0)])
    assert choose_net(runs) == ("256x2", {"256x2": 0.0})  # 0 >= 0.9 x 0: meets the bar


def test_a_net_without_both_methods_on_every_task_is_not_scored():
    runs = [
        *_runs([("box", "crr_gt", "512x3", 0, 0.9), ("box", "bc_solved", "512x3", 0, 0.5),
                ("box", "crr_gt", "256x2", 0, 0.2), ("box", "bc_solved", "256x2", 0, 0.5),
                ("lift", "crr_gt", "256x2", 0, 0.2), ("lift", "bc_solved", "256x2", 0, 0.5)]),
        CapacityRun("lift", "crr_gt", "512x3", 0, "", "failed"),
    ]  # fmt: skip
    assert choose_net(runs) == ("256x2", {"256x2": pytest.approx(0.2), "512x3": None})


def _study_tree(root):
    _study_json(root, tasks=["box", "lift"], nets=["256x2", "512x3"], seeds=[0, 1])
    for seed, (crr, bc) in enumerate([(0.6, 0.7), (0.8, 0.7)]):
        fake_run(root, "box", "crr_gt", "512x3", seed, report=crr, selection=0.6)
        fake_run(root, "box", "bc_solved", "512x3", seed, report=bc, selection=0.7)
        fake_run(root, "box", "bc_de", "512x3", seed, report=0.1, selection=0.1)
        fake_run(root, "box", "crr_gt", "256x2", seed, report=0.2, selection=0.2)
        fake_run(root, "lift", "crr_gt", "256x2", seed, report=0.5, selection=0.4)
    fake_run(root, "lift", "crr_gt", "512x3", 0, report=0.9, selection=0.9)
    fake_run(root, "lift", "bc_solved", "512x3", 0, failed="train")
    fake_run(root, "lift", "bc_solved", "512x3", 1, selection=0.8)  # trained, not evaluated
    fake_run(root, "lift", "bc_solved", "256x2", 0, selection=0.5)  # trained, not evaluated
    fake_run(root, "box", "bc_solved", "256x2", 0, report=0.5, selection=0.5, eval_seed=1000)


def test_the_table_cells_ratio_bar_and_what_is_missing(tmp_path):
    _study_tree(tmp_path)
    table = capacity_table(tmp_path)
    box = table.rows["box", "512x3"]
    assert box["crr_gt"].success.mean == pytest.approx(0.7)
    # two seeds: mean +- t(0.975, 1) * sd / sqrt(2) = 12.706 * 0.1414 / 1.414
    assert box["crr_gt"].success.half_width == pytest.approx(1.27062, rel=1e-4)
    assert table.ratio("box", "512x3") == pytest.approx(1.0)
    lift = table.rows["lift", "512x3"]
    assert lift["bc_solved"].failed == [0] and lift["bc_solved"].pending == [1]
    assert table.ratio("lift", "512x3") is None
    assert table.rows["lift", "256x2"]["bc_solved"].pending == [0]
    assert table.rows["lift", "256x2"]["bc_de"].text() == "not run"
    # 512x3: box 0.6 (0.86x BC: under the bar), lift 0.9 -> 0.75, the only net scored (256x2
    # has no box BC selection figure), so chosen though under the bar
    assert table.chosen == "512x3" and table.scores["512x3"] == pytest.approx(0.75)
    # a run evaluated during training on the report seed gives no selection figure
    leaked = next(r for r in table.runs if r.method == "bc_solved" and r.net == "256x2"
                  and r.task == "box")  # fmt: skip
    assert leaked.selection is None and "the report seed" in leaked.reason
    lines = table.markdown().splitlines()
    assert lines[0].startswith("| task | net | CRR-GT | BC-solved | BC-D_E | CRR-GT / BC-solved")
    box_line = next(line for line in lines if line.startswith("| box | **512x3** (chosen)"))
    assert "| 70% ± 127 (n=2) | 70% ± 0 (n=2) | 10% ± 0 (n=2) | 1.00 | yes | +60 pts | 100% |" in (
        box_line
    )
    lift_line = next(line for line in lines if line.startswith("| lift | **512x3**"))
    assert "| 90% (n=1); not run s1 | failed s0; pending s1 |" in lift_line
    assert "| – | – |" in lift_line


def test_the_ratio_under_the_bar_says_no(tmp_path):
    fake_run(tmp_path, "slide", "crr_gt", "256x2", 0, report=0.5, selection=0.5)
    fake_run(tmp_path, "slide", "bc_solved", "256x2", 0, report=0.6, selection=0.6)
    table = capacity_table(tmp_path)  # no study.json: the rows are what was found
    assert table.ratio("slide", "256x2") == pytest.approx(0.5 / 0.6)
    assert "| 0.83 | no |" in table.markdown()


def test_cli_writes_markdown_csv_and_json(tmp_path, capsys):
    root = tmp_path / "capacity"
    _study_tree(root)
    out = tmp_path / "report"
    assert report_main(["--capacity", str(root), "--out", str(out), "--note", "FAKE RUNS"]) == 0
    printed = capsys.readouterr().out
    assert "chosen net: 512x3" in printed and "1 failed" in printed
    page = (out / "capacity.md").read_text()
    assert page.startswith("# Capacity study\n\n**FAKE RUNS**\n")
    assert "**chosen: 512x3**" in page and "Width/depth rule: the net size" in page
    assert "## Failed runs" in page and "lift/bc_solved-512x3-s0`: train: exit status 2" in page
    assert "over the runs of `python studies/capacity.py` at commit `abc1234`" in page
    with open(out / "capacity.csv", newline="") as f:
        records = list(csv.DictReader(f))
    assert len(records) == 2 * 2 * 3  # tasks x nets x methods
    box = next(
        r for r in records if (r["task"], r["net"], r["method"]) == ("box", "512x3", "crr_gt")
    )
    assert float(box["mean"]) == pytest.approx(0.7) and box["chosen"] == "True"
    data = json.loads((out / "capacity.json").read_text())
    assert data["chosen"] == "512x3" and data["scores"]["512x3"] == pytest.approx(0.75)
    assert data["study"]["selection_seed"] == 2000 and len(data["runs"]) == 15


def test_cli_refuses_an_empty_folder_and_two_modes(tmp_path, capsys):
    assert report_main(["--capacity", str(tmp_path)]) == 2
    assert "no capacity run folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        report_main([str(tmp_path), "--capacity", str(tmp_path)])


def _args(tmp_path, *extra):
    return study.parse_args(
        ["--data-root", str(tmp_path / "data"), "--out", str(tmp_path / "cap"), *extra]
    )


def test_the_commands_of_each_method(tmp_path):
    args = _args(tmp_path, "--tasks", "lift", "--nets", "512x3", "--seeds", "1")
    jobs = {job.method: job for job in study.build_jobs(args)}
    assert sorted(jobs) == ["bc_de", "bc_solved", "crr_gt"]
    cap, data = tmp_path / "cap", tmp_path / "data"
    common = [
        "task=lift", "obs=features", "scale=cpu", "seed=1",
        f"train.dataset={data}/lift-features-cpu-seed0", "agent.model.hidden_dims=[512,512,512]",
        "train.eval_seed=2000", "train.threads=1", "train.progress=false", "resume=true",
    ]  # fmt: skip
    crr = jobs["crr_gt"]
    assert crr.run_dir == cap / "lift" / "crr_gt-512x3-s1"
    assert crr.train == [
        "srl-train", "agent=crr_mc", "reward=gt", f"train.gt_dir={cap}/lift/gt-dataset",
        *common, f"hydra.run.dir={crr.run_dir}",
    ]  # fmt: skip
    assert jobs["bc_solved"].train[1:3] == ["agent=bc", f"train.episodes={cap}/lift/solved.json"]
    assert jobs["bc_de"].train[2] == f"train.episodes={cap}/lift/annotations-s1.json"
    assert crr.evaluate == ["srl-eval", str(crr.run_dir), "--episodes", "50", "--seed", "1000"]


def test_the_default_study_and_its_order():
    args = study.parse_args([])
    jobs = study.build_jobs(args)
    assert len(jobs) == 5 * 2 * 3 * 3  # tasks x nets x methods x seeds
    assert [job.seed for job in jobs] == sorted(job.seed for job in jobs)  # seed-major
    assert jobs[0].name == "box/crr_gt-256x2-s0"


@pytest.mark.parametrize(
    "argv, message",
    [(["--nets", "512"], "WIDTHxDEPTH"), (["--selection-seed", "1000"], "must differ")],
)
def test_bad_options_are_refused(argv, message, capsys):
    with pytest.raises(SystemExit):
        study.parse_args(argv)
    assert message in capsys.readouterr().err


def _fake_job(tmp_path, name, train_code, eval_code=0):
    """A job whose commands are python one-liners: exit codes chosen, the eval writes the
    report file."""
    run_dir = tmp_path / "cap" / "lift" / name
    report = run_dir / report_eval_name()
    train = [sys.executable, "-c",
             f"import pathlib,sys; pathlib.Path({str(run_dir)!r}, 'summary.json').write_text('{{}}')"
             f" if {train_code} == 0 else print('boom'); sys.exit({train_code})"]  # fmt: skip
    evaluate = [sys.executable, "-c",
                f"import json,pathlib,sys; pathlib.Path({str(report)!r}).write_text(json.dumps(dict(success_rate=1.0))); "
                f"sys.exit({eval_code})"]  # fmt: skip
    method, net, seed = name.split("-")
    return study.Job("lift", method, net, int(seed[1:]), run_dir, train, evaluate)


def test_a_finished_job_is_skipped_and_a_trained_one_only_evaluated(tmp_path):
    report_file = report_eval_name()
    job = _fake_job(tmp_path, "crr_gt-8x1-s0", train_code=0)
    assert study.run_job(job, report_file) == "done"
    assert (job.run_dir / "summary.json").is_file() and (job.run_dir / report_file).is_file()
    assert study.run_job(job, report_file) == "skipped"
    (job.run_dir / report_file).unlink()
    job.train = [sys.executable, "-c", "raise SystemExit(9)"]  # must not run again
    assert study.run_job(job, report_file) == "done"
    assert (job.run_dir / "train.log").read_text().count("$ ") == 1  # the first training only


def test_a_failed_job_is_recorded_with_its_log_and_the_others_go_on(tmp_path, monkeypatch, capsys):
    (tmp_path / "data" / "lift-features-cpu-seed0").mkdir(parents=True)
    (tmp_path / "data" / "lift-features-cpu-seed0" / "manifest.json").write_text("{}")
    jobs = [_fake_job(tmp_path, "bc_solved-8x1-s0", train_code=3),
            _fake_job(tmp_path, "crr_gt-8x1-s0", train_code=0),
            _fake_job(tmp_path, "bc_de-8x1-s0", train_code=0)]  # fmt: skip
    monkeypatch.setattr(study, "build_jobs", lambda args: jobs)
    problems = {"lift/bc_de-8x1-s0": "AnnotationError: no successful episode drawn into D_E"}
    monkeypatch.setattr(study, "prepare_inputs", lambda todo, args: problems)
    argv = [
        "--tasks",
        "lift",
        "--nets",
        "8x1",
        "--seeds",
        "0",
        "--data-root",
        str(tmp_path / "data"),
        "--out",
        str(tmp_path / "cap"),
    ]
    assert study.main(argv) == 1
    printed = capsys.readouterr().out
    assert "1 done, 0 already finished, 2 failed" in printed
    failure = json.loads((jobs[0].run_dir / "failed.json").read_text())
    assert failure["stage"] == "train" and failure["returncode"] == 3
    assert "boom" in (jobs[0].run_dir / failure["log"]).read_text()
    assert (jobs[1].run_dir / report_eval_name()).is_file()
    assert json.loads((jobs[2].run_dir / "failed.json").read_text())["stage"] == "prepare"
    recorded = json.loads((tmp_path / "cap" / "study.json").read_text())
    assert (recorded["selection_seed"], recorded["report_seed"]) == (2000, 1000)
    table = capacity_table(tmp_path / "cap")
    assert table.rows["lift", "8x1"]["bc_solved"].text() == "failed s0"
    # a rerun retries the failed job; the finished one is skipped
    jobs[0].train[-1] = jobs[1].train[-1].replace("crr_gt", "bc_solved")
    monkeypatch.setattr(study, "prepare_inputs", lambda todo, args: {})
    assert study.main(argv) == 0
    assert not (jobs[0].run_dir / "failed.json").exists()
    assert "2 done, 1 already finished, 0 failed" in capsys.readouterr().out
    # another report seed in the same folder is refused
    with pytest.raises(SystemExit, match="other settings"):
        study.main([*argv, "--report-seed", "7"])


def test_dry_run_prints_the_commands_and_runs_nothing(tmp_path, capsys):
    argv = ["--tasks", "box", "--nets", "256x2", "--seeds", "0", "--out", str(tmp_path / "cap"),
            "--dry-run"]  # fmt: skip
    assert study.main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "# box/crr_gt-256x2-s0: todo"
    assert lines[1].startswith("srl-train agent=crr_mc reward=gt ")
    assert sum(line.startswith("srl-eval ") for line in lines) == 3
    assert not (tmp_path / "cap").exists()


@pytest.mark.slow
def test_a_tiny_study_end_to_end(tmp_path):
    data = tmp_path / "data"
    env = {"MUJOCO_GL": "egl"}
    subprocess.run(
        ["srl-generate", "task=lift", "obs=features", "scale=tiny", f"data.root={data}"],
        check=True, capture_output=True, env={**__import__("os").environ, **env},
    )  # fmt: skip
    out = tmp_path / "cap"
    argv = ["--tasks", "lift", "--nets", "8x1", "--seeds", "0", "--data-root", str(data),
            "--data-scale", "tiny", "--scale", "tiny", "--out", str(out),
            "--report-episodes", "1", "--override", "train.steps=10"]  # fmt: skip
    assert study.main(argv) == 0
    solved = json.loads((out / "lift" / "solved.json").read_text())
    assert solved and all(isinstance(i, int) for i in solved)
    assert (out / "lift" / "gt-dataset" / "manifest.json").is_file()
    crr = out / "lift" / "crr_gt-8x1-s0"
    assert "eval_seed: 2000" in (crr / "config.yaml").read_text()
    assert json.loads((crr / "eval_final_1ep_seed1000.json").read_text())["seed"] == 1000
    assert report_main(["--capacity", str(out)]) == 0
    table = capacity_table(out)
    assert table.chosen == "8x1"
    assert all(cell.done == [0] for cell in table.rows["lift", "8x1"].values())
    # the failure modes of the same report episodes: the same outcome, and the table's section
    failures = _load_script("failure_modes")
    assert failures.main([str(crr), "--episodes", "1"]) == 0
    found = json.loads((crr / failure_modes_name(1)).read_text())
    report = json.loads((crr / "eval_final_1ep_seed1000.json").read_text())
    assert [row["solved"] for row in found["per_episode"]] == report["successes"]
    assert sum(found["stages"].values()) == 1 and found["task"] == "lift"
    assert found["per_episode"][0]["closest"] >= 0
    # what CRR's binary filter keeps of the run's own batches, solved against failed steps
    assert _load_script("advantage_filter").main([str(crr), "--batches", "1"]) == 0
    kept = json.loads((crr / "advantage_filter.json").read_text())
    assert kept["solved"]["share"] + kept["failed"]["share"] == pytest.approx(1.0)
    assert 0 <= kept["kept"] <= 1 and kept["steps"] == 32  # scale=tiny's batch


def test_the_failure_table_sums_each_cell_over_seeds(tmp_path):
    runs = []
    for seed, stages in ((0, [3, 1, 4, 2]), (1, [5, 0, 5, 0])):
        run = fake_run(tmp_path, "box", "crr_gt", "512x3", seed, report=0.2, selection=0.2)
        found = {"episodes": 10, "touched": 8 + seed,
                 "stages": dict(zip(("solved", "near", "moved", "untouched"), stages))}  # fmt: skip
        (run / failure_modes_name()).write_text(json.dumps(found))
        runs.append(CapacityRun("box", "crr_gt", "512x3", seed, str(run), "done"))
    runs.append(CapacityRun("box", "bc_de", "512x3", 0, str(tmp_path / "none"), "done"))
    table = failure_table(runs)
    assert table.splitlines()[2] == "| box | 512x3 | CRR-GT | 0, 1 | 20 | 8 | 1 | 9 | 2 | 17 |"
    assert len(table.splitlines()) == 3  # the run without a file has no row
    assert failure_table(runs[2:]) == ""
    _study_json(tmp_path)
    assert report_main(["--capacity", str(tmp_path)]) == 0
    assert "## Where the episodes fail" in (tmp_path / "capacity.md").read_text()


def test_a_failure_stage_is_the_furthest_reached():
    stage = _load_script("failure_modes").stage
    assert stage({"closest": 0.5, "moved": 0.0}, True) == "solved"
    assert stage({"closest": 0.02, "moved": 0.2}, False) == "near"
    assert stage({"closest": 0.2, "moved": 0.05}, False) == "moved"
    assert stage({"closest": 0.2, "moved": 0.001}, False) == "untouched"


def test_stack_banana_s_goal_is_the_top_of_its_box():
    from srl.envs import make_env
    from srl.envs.tasks.base import body_frame

    goals = _load_script("failure_modes").GOALS
    env = make_env("stack_banana", obs="features", seed=0)
    try:
        env.reset()
        task, physics = env.task, env.physics
        centre, rotation = body_frame(physics, task.base)
        top = goals["stack_banana"](task, physics)
        assert top == pytest.approx(centre + rotation[:, 2] * task.BASE_HALF[2])
        assert top[2] > centre[2]
    finally:
        env.close()


def _manifest(tmp_path, content_hash="aaa", episodes=1000, **settings):
    data = tmp_path / "data" / "lift-features-cpu-seed0"
    data.mkdir(parents=True, exist_ok=True)
    generator = {"task": "lift", "episodes": episodes, "seed": 0, **settings}
    (data / "manifest.json").write_text(
        json.dumps({"content_hash": content_hash, "generator": generator})
    )


def _records_study(tmp_path, monkeypatch):
    """A one-job study whose fake job writes its summary and report, with --records."""
    _manifest(tmp_path)
    job = _fake_job(tmp_path, "crr_gt-8x1-s0", train_code=0)
    monkeypatch.setattr(study, "build_jobs", lambda args: [job])
    monkeypatch.setattr(study, "prepare_inputs", lambda todo, args: {})
    argv = ["--tasks", "lift", "--nets", "8x1", "--seeds", "0", "--data-root",
            str(tmp_path / "data"), "--out", str(tmp_path / "cap"), "--records",
            str(tmp_path / "records")]  # fmt: skip
    return job, argv


def test_records_outlive_the_run_folder_and_a_regenerated_dataset_is_said(
    tmp_path, monkeypatch, capsys
):
    import shutil

    job, argv = _records_study(tmp_path, monkeypatch)
    assert study.main(argv) == 0
    saved = tmp_path / "records" / "lift" / "crr_gt-8x1-s0"
    assert (saved / "summary.json").is_file() and (saved / report_eval_name()).is_file()
    assert (
        json.loads((tmp_path / "records" / "study.json").read_text())["datasets"]["lift"][
            "content_hash"
        ]
        == "aaa"
    )
    # a fresh machine: --out is gone, the records say the job finished, nothing runs
    shutil.rmtree(tmp_path / "cap")
    job.train = [sys.executable, "-c", "raise SystemExit(9)"]
    assert study.main(argv) == 0
    assert "1 jobs, 1 finished, 0 to run" in capsys.readouterr().out
    assert not job.run_dir.exists()
    assert len(json.loads((tmp_path / "records" / "study.json").read_text())["starts"]) == 2
    # the records alone make the report
    assert report_main(["--capacity", str(tmp_path / "records")]) == 0
    # regenerated with the same settings (another machine): said, and both hashes kept
    _manifest(tmp_path, content_hash="bbb")
    assert study.main(argv) == 0
    said = capsys.readouterr().err
    assert "has content hash bbb, not the aaa" in said
    assert "own arithmetic" in said  # its manifest names no pinned level
    recorded = json.loads((tmp_path / "records" / "study.json").read_text())["datasets"]["lift"]
    assert recorded["content_hashes"] == ["aaa", "bbb"] and recorded["content_hash"] == "bbb"
    # bytes the study has seen are its dataset, whatever the generator says
    _manifest(tmp_path, content_hash="aaa", workers=7)
    assert study.main(argv) == 0
    # other generator settings are another dataset: refused, naming the manifest
    _manifest(tmp_path, content_hash="ccc", episodes=300)
    with pytest.raises(SystemExit, match=r"manifest.json was generated with other settings"):
        study.main(argv)


def test_save_records_copies_what_out_holds_and_needs_a_records_folder(
    tmp_path, monkeypatch, capsys
):
    job, argv = _records_study(tmp_path, monkeypatch)
    no_records = argv[: argv.index("--records")]
    assert study.main(no_records) == 0  # trained without records
    (job.run_dir / failure_modes_name()).write_text("{}")  # e.g. studies/failure_modes.py
    assert study.main([*argv, "--save-records"]) == 0
    saved = tmp_path / "records" / "lift" / "crr_gt-8x1-s0"
    assert (saved / failure_modes_name()).is_file() and (saved / report_eval_name()).is_file()
    assert (tmp_path / "records" / "study.json").is_file()
    with pytest.raises(SystemExit):
        study.parse_args([*no_records, "--save-records"])
    assert "--save-records needs --records" in capsys.readouterr().err


def test_generate_makes_the_missing_datasets_first(tmp_path, monkeypatch, capsys):
    import srl.jobs

    made = []

    def fake_generate(task, *, obs, scale, root):
        made.append((task, obs, scale))
        _manifest(tmp_path)

    monkeypatch.setattr(srl.jobs, "generate_dataset", fake_generate)
    job, argv = _records_study(tmp_path, monkeypatch)
    (tmp_path / "data" / "lift-features-cpu-seed0" / "manifest.json").unlink()
    assert study.main(argv) == 2  # without --generate: refused, naming the folder
    assert "no dataset at" in capsys.readouterr().err and made == []
    assert study.main([*argv, "--generate"]) == 0
    assert made == [("lift", "features", "cpu")]


# --- pixel policies: CRR-GT on a frozen encoder's embedding (crr_gt_embedding, _keypoints, _state) ---


def test_the_pixel_policy_commands_read_the_both_dataset_through_the_encoder(tmp_path):
    args = _args(tmp_path, "--tasks", "box", "--nets", "256x2", "--seeds", "2",
                 "--methods", "crr_gt", "crr_gt_embedding", "crr_gt_keypoints",
                 "crr_gt_state")  # fmt: skip
    jobs = {job.method: job for job in study.build_jobs(args)}
    cap, data = tmp_path / "cap", tmp_path / "data"
    pixels = jobs["crr_gt_embedding"]
    encoder = cap / "box" / "encoder" / "reward=gt,supervision=episode,budget=1"
    assert pixels.run_dir == cap / "box" / "crr_gt_embedding-256x2-s2"
    assert pixels.inputs == {"gt": cap / "box" / "gt-both-dataset", "encoder": encoder}
    assert pixels.train[:7] == [
        "srl-train", "agent=crr_mc", "reward=gt", f"train.gt_dir={cap}/box/gt-both-dataset",
        f"obs.encoder='{encoder}'", "obs.env=both", "task=box",
    ]  # fmt: skip
    assert "obs=embedding" in pixels.train
    assert f"train.dataset={data}/box-both-cpu-seed0" in pixels.train
    assert "obs=features" in jobs["crr_gt"].train  # the features twin is unchanged
    # both datasets are the study's, each checked and recorded under its own key
    assert [(t, o) for t, o, _ in study.study_datasets(args)] == [
        ("box", "features"),
        ("box", "both"),
    ]
    command = study.ENCODERS["crr_gt_embedding"].command("box", args)
    assert command[:3] == ["srl-reward", "task=box", "obs=both"]
    assert {"reward=gt", "reward.learned=true", "reward.relabel=false", "seed=0",
            f"data.root={data}", "data.name=box-both-cpu-seed0",
            f"hydra.run.dir={cap}/box/encoder"} <= set(command)  # fmt: skip
    # the label-free encoder: srl-encoder on the same frames, its own folder and runs
    keypoints = jobs["crr_gt_keypoints"]
    assert keypoints.run_dir == cap / "box" / "crr_gt_keypoints-256x2-s2"
    assert keypoints.inputs["encoder"] == cap / "box" / "encoder-keypoints"
    assert f"obs.encoder='{cap}/box/encoder-keypoints'" in keypoints.train
    assert study.ENCODERS["crr_gt_keypoints"].command("box", args) == [
        "srl-encoder", f"{data}/box-both-cpu-seed0", "--method", "keypoints",
        "--out", f"{cap}/box/encoder-keypoints", "--seed", "0", "--threads", "1",
    ]  # fmt: skip
    # the state-regression encoder: the same command with its method, in its own folder
    state = jobs["crr_gt_state"]
    assert state.inputs["encoder"] == cap / "box" / "encoder-state"
    assert f"obs.encoder='{cap}/box/encoder-state'" in state.train
    assert "obs=embedding" in state.train
    assert study.ENCODERS["crr_gt_state"].command("box", args)[2:6] == [
        "--method",
        "state",
        "--out",
        f"{cap}/box/encoder-state",
    ]


def test_a_failed_encoder_fails_the_pixel_jobs_only_and_is_tried_once(tmp_path, monkeypatch):
    args = _args(tmp_path, "--tasks", "lift", "--nets", "8x1", "--seeds", "0", "1",
                 "--methods", "crr_gt", "crr_gt_embedding")  # fmt: skip
    jobs = study.build_jobs(args)
    for job in jobs:  # the ground-truth copies exist: only the encoder is made here
        job.inputs["gt"].mkdir(parents=True, exist_ok=True)
        (job.inputs["gt"] / "manifest.json").write_text("{}")
    calls = []

    def failing_run(command, log, env):
        calls.append(command)
        assert env["OMP_NUM_THREADS"] == "1"
        return 3

    monkeypatch.setattr(study, "_run", failing_run)
    problems = study.prepare_inputs(jobs, args)
    assert sorted(problems) == ["lift/crr_gt_embedding-8x1-s0", "lift/crr_gt_embedding-8x1-s1"]
    assert "exit status 3" in problems["lift/crr_gt_embedding-8x1-s0"]
    assert "encoder/reward.log" in problems["lift/crr_gt_embedding-8x1-s0"]
    assert len(calls) == 1 and calls[0][0] == "srl-reward"  # once a task: the failure is kept
    study.prepare_inputs(jobs, args)  # the next start tries it again
    assert len(calls) == 2


def test_the_pixel_table_compares_the_embedding_with_features(tmp_path):
    _study_json(tmp_path, tasks=["lift", "box"], nets=["256x2"], seeds=[0, 1],
                encoders={"crr_gt_embedding": {"description": "the learned gt"},
                          "crr_gt_keypoints": {"description": "the points"}})  # fmt: skip
    for seed, (features, pixels) in enumerate([(0.8, 0.6), (0.6, 0.6)]):
        fake_run(tmp_path, "lift", "crr_gt", "256x2", seed, report=features, selection=0.5)
        fake_run(tmp_path, "lift", "crr_gt_embedding", "256x2", seed, report=pixels)
    fake_run(tmp_path, "lift", "crr_gt_keypoints", "256x2", 0, report=0.35)
    fake_run(tmp_path, "box", "crr_gt", "256x2", 0, report=0.3, selection=0.3)
    table = capacity_table(tmp_path)
    assert table.pixel_ratio("lift", "256x2", "crr_gt_embedding") == pytest.approx(0.6 / 0.7)
    assert table.pixel_ratio("lift", "256x2", "crr_gt_keypoints") == pytest.approx(0.5)
    assert "crr_gt_embedding" not in table.rows["box", "256x2"]  # no pixel run, no pixel cell
    assert table.pixel_ratio("box", "256x2", "crr_gt_embedding") is None
    lines = table.pixel_markdown().splitlines()
    assert len(lines) == 4  # the header, its rule and lift's two rows only
    assert lines[2] == (
        "| lift | 256x2 | reward-net encoder | 70% ± 127 (n=2) | 60% ± 0 (n=2) | 0.86 | yes |"
    )
    assert lines[3] == (
        "| lift | 256x2 | keypoint encoder | 70% ± 127 (n=2) | 35% (n=1); not run s1 | 0.50 | no |"
    )
    assert table.scores == {"256x2": None}  # the rule reads CRR-GT and BC on features only
    assert "CRR-GT, pixels" not in table.markdown()  # the capacity table keeps its columns
    record = next(r for r in table.records() if r["method"] == "crr_gt_embedding")
    assert record["ratio_to_crr_gt_features"] == pytest.approx(0.6 / 0.7)
    assert report_main(["--capacity", str(tmp_path)]) == 0
    page = (tmp_path / "capacity.md").read_text()
    assert "## Pixel policies" in page
    assert "- *reward-net encoder* (`crr_gt_embedding`): the learned gt." in page
    assert "- *keypoint encoder* (`crr_gt_keypoints`): the points." in page


def test_no_pixel_run_no_pixel_table(tmp_path):
    fake_run(tmp_path, "lift", "crr_gt", "256x2", 0, report=0.5, selection=0.5)
    assert capacity_table(tmp_path).pixel_markdown() == ""


@pytest.mark.slow
def test_a_tiny_pixel_policy_study_end_to_end(tmp_path):
    import os

    data, out, records = tmp_path / "data", tmp_path / "cap", tmp_path / "records"
    argv = ["--tasks", "lift", "--nets", "8x1", "--seeds", "0", "--methods", "crr_gt",
            "crr_gt_embedding", "crr_gt_keypoints", "--data-root", str(data), "--data-scale",
            "tiny", "--scale", "tiny", "--out", str(out), "--records", str(records),
            "--report-episodes", "1", "--override", "train.steps=10", "--generate",
            "--encoder-steps", "3"]  # fmt: skip
    os.environ.setdefault("MUJOCO_GL", "egl")
    assert study.main(argv) == 0
    assert (data / "lift-both-tiny-seed0" / "manifest.json").is_file()  # --generate made both
    run = out / "lift" / "crr_gt_embedding-8x1-s0"
    summary = json.loads((run / "summary.json").read_text())
    assert summary["encoder_hash"] and "gt-both-dataset" in summary["dataset"]
    assert (out / "lift" / "embeddings").is_dir()  # the cache beside the ground-truth copy
    encoder_records = records / "lift" / "encoder" / "reward=gt,supervision=episode,budget=1"
    assert (encoder_records / "metrics.json").is_file()
    assert not (encoder_records / "reward_model.pt").exists()  # records, never weights
    saved = json.loads((records / "study.json").read_text())
    assert {"lift", "lift-both"} <= set(saved["datasets"])
    assert {"crr_gt_embedding", "crr_gt_keypoints"} <= set(saved["encoders"])
    keypoints = json.loads((out / "lift" / "crr_gt_keypoints-8x1-s0" / "summary.json").read_text())
    assert keypoints["encoder_hash"] != summary["encoder_hash"]  # its own encoder and cache
    assert (records / "lift" / "encoder-keypoints" / "encoder.json").is_file()
    assert not (records / "lift" / "encoder-keypoints" / "encoder.pt").exists()
    ratio = capacity_table(records).pixel_ratio("lift", "8x1", "crr_gt_embedding")
    assert ratio is None  # 0% on features: no ratio
    assert "| lift | 8x1 |" in capacity_table(records).pixel_markdown()
