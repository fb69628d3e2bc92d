"""srl-pipeline end to end at tiny scale: every stage, result.json schema 1, the report,
stage caching, stages alone, and failures that name what to do."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from srl.pipeline import PipelineError, run_pipeline
from srl.pipeline.plan import planned_keys
from srl.report import build_report, find_incomplete, load_result
from tests.pipeline.conftest import make, tiny

ROOT = Path(__file__).resolve().parents[2]
FOUR = "pipeline.methods=[gt,bc,tgr_i,sup_and_flat]"


def run(overrides, job_dir):
    return run_pipeline(make(overrides), job_dir, overrides=overrides)


def stage_times(job_dir: Path) -> dict[str, float]:
    return {str(p.relative_to(job_dir)): p.stat().st_mtime for p in job_dir.glob("*/*/done.json")}


def test_the_console_script_runs_every_stage_of_four_methods(data_root, tmp_path):
    job = tmp_path / "job"
    args = tiny(data_root) + [FOUR, f"hydra.run.dir={job}"]
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.run(
        [sys.executable, "-m", "srl.cli.pipeline", *args], capture_output=True, text=True,
        timeout=600, cwd=ROOT, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    for method, agent, supervision in [("gt", "crr_mc", "episode"), ("bc", "bc", "episode"),
                                       ("tgr_i", "crr_mc", "episode"),
                                       ("sup_and_flat", "crr_mc", "timestep")]:  # fmt: skip
        result = load_result(job / method / "result.json")  # srl-report's schema check
        assert (result.method, result.agent, result.supervision) == (method, agent, supervision)
        assert (result.task, result.scale, result.budget, result.seed) == ("lift", "tiny", 8, 0)
        assert result.evaluations[-1]["step"] == 60 and 0 <= result.final["success_rate"] <= 1
        assert Path(result.train_dir, "summary.json").is_file()
        assert (result.reward_quality is None) == (method in ("gt", "bc"))
        assert (result.reward_dir is None) == (method == "bc")
    iterations = load_result(job / "tgr_i" / "result.json").reward_iterations
    assert [row["iteration"] for row in iterations] == [0, 1, 2]  # reward.iterations=2
    raw = json.loads((job / "tgr_i" / "result.json").read_text())["reward_iterations"]
    assert all(set(row["heads"]) == {"A", "B"} for row in raw)  # TGR-i's own report
    # BC reads no reward: no reward learned, no relabelled copy; it trains on the logged data
    assert not (job / "bc" / "reward").exists() and not (job / "bc" / "relabel").exists()
    summary = json.loads((job / "bc" / "train" / "summary.json").read_text())
    assert Path(summary["dataset"]).resolve() == (data_root / "lift-features-tiny-seed0").resolve()
    # BC cloned D_E: the annotate stage's demonstrations
    demos = json.loads((job / "bc" / "annotate" / "annotations.json").read_text())["demos"]
    assert demos and (job / "bc" / "train" / "summary.json").is_file()
    # the report: a table on stdout, report.md and curve PNGs
    assert "| lift | features | episode | 8 | crr_mc | tgr_i | 1 |" in proc.stdout
    assert "| lift | features | timestep | 8 | crr_mc | sup_and_flat | 1 |" in proc.stdout
    assert (job / "report" / "report.md").is_file()
    assert list((job / "report" / "figures").glob("curves_success_rate_*.png"))
    assert "gt, bc, tgr_i, sup_and_flat in" in proc.stdout


def test_a_second_run_skips_every_finished_stage(data_root, tmp_path):
    overrides = tiny(data_root) + ["pipeline.methods=[gt,tgr]"]
    first = run(overrides, tmp_path)
    assert first["skipped"] == ["generate"]  # the session's dataset, reused by its manifest
    before = stage_times(tmp_path)
    again = run(overrides, tmp_path)
    assert again["ran"] == ["report"] and len(again["skipped"]) == 1 + 2 * 5
    assert stage_times(tmp_path) == before
    # more updates: train and evaluate run again, the reward is kept
    more = run(overrides + ["train.steps=90"], tmp_path)
    assert sorted(more["ran"]) == sorted(
        ["gt:train", "gt:evaluate", "tgr:train", "tgr:evaluate", "report"]
    )
    assert load_result(tmp_path / "tgr" / "result.json").evaluations[-1]["step"] == 90
    forced = run(overrides + ["train.steps=90", "pipeline.force=[reward]"], tmp_path)
    assert "tgr:reward" in forced["ran"] and "tgr:train" not in forced["ran"]


def test_an_interrupted_reward_stage_resumes_from_its_models_checkpoints(
    data_root, tmp_path, monkeypatch, caplog
):
    """TGR-i killed while its second model trains: the re-run loads the first from its
    checkpoint, continues the second at its last evaluation, and ends where a run that
    was never stopped ends."""
    import srl.rewards.training as training

    overrides = tiny(data_root) + [
        "pipeline.methods=[tgr_i]", "pipeline.stages=[annotate,reward]", "reward.eval_every=10",
        "reward.patience=0",
    ]  # fmt: skip
    run(overrides, tmp_path / "straight")
    real_step, calls = training.train_step, []

    def killed(*args, **kwargs):  # SIGINT at the second model's 25th step (40 per model)
        calls.append(1)
        if len(calls) == 40 + 25:
            raise KeyboardInterrupt
        return real_step(*args, **kwargs)

    monkeypatch.setattr(training, "train_step", killed)
    with pytest.raises(KeyboardInterrupt):
        run(overrides, tmp_path / "stopped")
    monkeypatch.setattr(training, "train_step", real_step)
    with caplog.at_level("INFO"):
        again = run(overrides, tmp_path / "stopped")
    assert again["ran"] == ["tgr_i:reward"]  # annotate was done; reward continued
    assert "tgr_i: reward (resumed)" in caplog.text
    assert "tgr_i-A0: resumed from" in caplog.text and "at step 40" in caplog.text
    assert "tgr_i-B0: resumed from" in caplog.text and "at step 20" in caplog.text

    def models(job):
        (metrics,) = job.glob("tgr_i/reward/*/metrics.json")
        return json.loads(metrics.read_text())["models"]

    assert models(tmp_path / "stopped") == models(tmp_path / "straight")
    # a stage whose key changed starts afresh: its checkpoints are not reused
    caplog.clear()
    with caplog.at_level("INFO"):
        run(overrides + ["reward.lr=0.002"], tmp_path / "stopped")
    assert "resumed" not in caplog.text


def test_stages_run_alone_given_earlier_outputs(data_root, tmp_path):
    base = tiny(data_root) + ["pipeline.methods=[sqil]"]
    run(base + ["pipeline.stages=[generate,annotate,reward,relabel]"], tmp_path)
    assert not (tmp_path / "sqil" / "train").exists()
    out = run(base + ["pipeline.stages=[train]"], tmp_path)
    assert out["ran"] == ["sqil:train"] and not out["results"]
    out = run(base + ["pipeline.stages=[evaluate,report]"], tmp_path)
    assert out["ran"] == ["sqil:evaluate", "report"]
    assert load_result(tmp_path / "sqil" / "result.json").method == "sqil"


def test_a_stage_without_its_input_names_the_stage_to_run(data_root, tmp_path):
    overrides = tiny(data_root) + ["pipeline.methods=[sqil]", "pipeline.stages=[train]"]
    with pytest.raises(PipelineError, match=r"sqil: stage train needs stage relabel's output.*"
                       r"add relabel to pipeline.stages"):  # fmt: skip
        run(overrides, tmp_path)


def test_a_missing_dataset_with_generate_skipped_says_so(tmp_path):
    overrides = tiny(tmp_path / "nothing") + ["pipeline.skip=[generate]"]
    with pytest.raises(PipelineError, match="stage generate is skipped but .* holds no finished"):
        run(overrides, tmp_path / "job")


def test_a_failing_method_keeps_the_others_and_fails_the_job(data_root, tmp_path):
    # p = 0.1 draws one demonstration into D_E: enough for gt, not for TGR-i's two halves
    records = tmp_path / "records"
    overrides = tiny(data_root) + [
        "pipeline.methods=[gt,tgr_i]", "supervision.probability=0.1", "supervision.budget=1",
        f"pipeline.records={records}",
    ]  # fmt: skip
    with pytest.raises(PipelineError, match=r"1 of 2 methods failed: tgr_i: ValueError: tgr_i: "
                       r"half B of D_E is empty"):  # fmt: skip
        run(overrides, tmp_path)
    assert load_result(tmp_path / "gt" / "result.json").method == "gt"
    assert "half B of D_E is empty" in (tmp_path / "tgr_i" / "error.txt").read_text()
    assert (tmp_path / "report" / "report.md").is_file()
    # the records keep the failure, which srl-report over them lists, and no record.json
    recorded = records / tmp_path.name / "tgr_i"
    assert "half B of D_E is empty" in (recorded / "error.txt").read_text()
    assert not (recorded / "record.json").exists()
    (failed,) = [i for i in find_incomplete(records) if i.status == "failed"]
    assert failed.path == recorded and "half B of D_E is empty" in failed.reason


def test_an_unknown_method_fails_before_any_compute(tmp_path):
    overrides = tiny(tmp_path / "data") + ["pipeline.methods=[gt,gail]"]
    with pytest.raises(ValueError, match="'gail' is not allowed"):
        run(overrides, tmp_path / "job")
    assert not (tmp_path / "data").exists() and not (tmp_path / "job").exists()


def test_report_episodes_on_the_training_evaluations_seed_are_refused(data_root, tmp_path):
    overrides = tiny(data_root) + [
        "pipeline.methods=[gt]", "pipeline.report_episodes=2", "pipeline.report_seed=1000",
    ]  # fmt: skip
    with pytest.raises(PipelineError, match="pipeline.report_seed=1000 is train.eval_seed too"):
        run(overrides, tmp_path)
    assert not (tmp_path / "gt").exists()  # before any compute


def test_report_evaluation_and_records_of_a_cell_on_a_fresh_machine(data_root, tmp_path, caplog):
    records = tmp_path / "results"
    overrides = tiny(data_root) + [
        "pipeline.methods=[gt,bc]", f"pipeline.records={records}", "pipeline.report_episodes=2",
    ]  # fmt: skip
    run(overrides, tmp_path / "first" / "job")
    # the report evaluation: final weights on 2 episodes of env seed 3000 are the figure
    method_dir = tmp_path / "first" / "job" / "gt"
    reported = load_result(method_dir / "result.json")
    assert reported.report == {"episodes": 2, "seed": 3000}
    saved = json.loads((method_dir / "train" / "eval_final_2ep_seed3000.json").read_text())
    assert reported.final == {"success_rate": saved["success_rate"], "return": saved["return"]}
    text = (tmp_path / "first" / "job" / "report" / "report.md").read_text()
    assert "the final weights' report evaluation (2 episodes of env seed 3000" in text
    # the records: small files only, record.json last
    for method in ("gt", "bc"):
        folder = records / "job" / method
        assert {"result.json", "record.json", "train/summary.json", "train/config.yaml",
                "train/eval_final_2ep_seed3000.json"} <= {
            str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()
        }  # fmt: skip
        assert not list(folder.rglob("*.pt"))  # records, never weights
    assert (records / "job" / "gt" / "reward" / "metrics.json").is_file()
    assert not (records / "job" / "bc" / "reward").exists()  # BC learns no reward
    seconds = json.loads((records / "job" / "gt" / "record.json").read_text())["stage_seconds"]
    assert set(seconds) == {"annotate", "reward", "relabel", "train", "evaluate"}
    assert seconds["train"] > 0
    # a fresh machine: no dataset, no runs; the records say both cells are done
    empty = tiny(tmp_path / "no-data") + overrides[len(tiny(data_root)) :]
    out = run(empty, tmp_path / "second" / "job")
    assert out["skipped"] == ["gt:recorded", "bc:recorded"] and out["ran"] == ["report"]
    assert not (tmp_path / "no-data").exists()  # nothing generated
    again = load_result(tmp_path / "second" / "job" / "gt" / "result.json")
    assert again.final == reported.final
    assert (
        "| lift | features | episode | 8 | crr_mc | **gt** (ref.) | 1 |"
        in (tmp_path / "second" / "job" / "report" / "report.md").read_text()
    )
    on_records = build_report(records, tmp_path / "report")  # the records alone
    assert on_records["n_runs"] == 2 and "| train |" in on_records["report_md"].read_text()
    # the study's plan keys each method as the pipeline keys its record
    keys = lambda: {m: json.loads((records / "job" / m / "record.json").read_text())["key"]
                    for m in ("gt", "bc")}  # fmt: skip
    recorded = keys()
    assert planned_keys(make(overrides), overrides) == recorded
    # other settings: the cell runs again (here only its evaluation), its record replaced
    caplog.set_level("WARNING")
    changed = overrides[:-1] + ["pipeline.report_episodes=1"]
    planned = planned_keys(make(changed), changed)
    assert planned["gt"] != recorded["gt"] and planned["bc"] != recorded["bc"]
    out = run(changed, tmp_path / "first" / "job")
    assert "gt:evaluate" in out["ran"] and "gt:train" not in out["ran"]
    assert "recorded with other settings" in caplog.text
    assert load_result(records / "job" / "gt" / "result.json").report["episodes"] == 1
    assert keys() == planned


def test_records_made_on_other_data_refuse_the_job_before_any_method_runs(data_root, tmp_path):
    """The cell key names the generator's settings; the records also name the content hash
    of the data they were made on. A machine that generates other content from the same
    settings must not add cells beside them."""
    records = tmp_path / "results"
    overrides = tiny(data_root) + [f"pipeline.records={records}", "pipeline.report_episodes=2"]
    run(overrides + ["pipeline.methods=[gt]"], tmp_path / "job")
    marker = records / "job" / "gt" / "record.json"
    saved = json.loads(marker.read_text())
    assert len(saved["dataset_hash"]) == 64
    # the same data: another method runs beside the record
    out = run(overrides + ["pipeline.methods=[gt,bc]"], tmp_path / "job")
    assert "gt:recorded" in out["skipped"] and "bc:train" in out["ran"]
    # a record made on other content from the same generator settings
    saved["dataset_hash"] = "0" * 64
    marker.write_text(json.dumps(saved))
    (records / "job" / "bc").rename(tmp_path / "bc-record")  # bc pending again
    with pytest.raises(PipelineError, match="is not the one that 1 record") as refused:
        run(overrides + ["pipeline.methods=[gt,bc]"], tmp_path / "other" / "job")
    assert "Nothing was run" in str(refused.value) and "000000000000" in str(refused.value)
    assert str(records / "job" / "gt") in str(refused.value)
    assert "own arithmetic" not in str(refused.value)  # generated pinned: nothing to redo
    assert not (tmp_path / "other" / "job" / "bc").exists()
    assert json.loads(marker.read_text())["dataset_hash"] == "0" * 64  # records untouched
    # another records folder: the job runs
    elsewhere = tiny(data_root) + [
        f"pipeline.records={tmp_path / 'other-records'}", "pipeline.report_episodes=2",
    ]  # fmt: skip
    run(elsewhere + ["pipeline.methods=[bc]"], tmp_path / "job")
    assert (tmp_path / "other-records" / "job" / "bc" / "record.json").is_file()


def test_a_refusal_says_when_the_dataset_was_made_with_its_cpus_own_arithmetic(tmp_path):
    from srl.pipeline.records import unpinned_hint

    for arithmetic, said in (
        ({"pinned": "x86-64-v3", "cpu": "AMD EPYC"}, False),
        ({"pinned": None, "cpu": "AMD EPYC"}, True),  # generate.portable=false
        (None, True),  # made before srl recorded it
    ):
        (tmp_path / "manifest.json").write_text(
            json.dumps({"task": "box"} if arithmetic is None else {"arithmetic": arithmetic})
        )
        hint = unpinned_hint(tmp_path)
        assert bool(hint) is said and (not said or "generate.portable" in hint), arithmetic
    assert unpinned_hint(tmp_path / "absent") == ""
    (tmp_path / "manifest.json").write_text("{not json")  # refused where it is opened
    assert unpinned_hint(tmp_path) == ""


def test_records_in_a_file_are_refused_before_any_compute(data_root, tmp_path):
    blocker = tmp_path / "results"
    blocker.write_text("not a folder")
    overrides = tiny(data_root) + ["pipeline.methods=[gt]", f"pipeline.records={blocker}/fig3"]
    with pytest.raises(PipelineError, match=f"pipeline.records={blocker}/fig3: cannot keep"):
        run(overrides, tmp_path / "job")
    assert not (tmp_path / "job" / "gt").exists() and blocker.read_text() == "not a folder"


def test_a_threshold_relabels_the_same_reward_model_and_names_itself(data_root, tmp_path):
    """``reward.threshold`` is the relabel stage's: the reward model (and its V scores) stay
    R's and are not retrained, the copy holds [R >= 0.5], result.json says so and the report
    shows it as a row of its own; SQIL's {0, 1} reward takes no threshold and keeps its runs."""
    from srl.data.dataset import TrajectoryDataset
    from srl.rewards import RewardRelabel

    def rewards(job, method):
        data = TrajectoryDataset(job / method / "relabel" / "dataset")
        return data.storage.get(slice(None)).get(("next", "reward")).reshape(-1)

    base = tiny(data_root) + ["pipeline.methods=[sqil,tgr]"]
    run(base, tmp_path / "r")
    plain = rewards(tmp_path / "r", "tgr")
    out = run(base + ["reward.threshold=0.5"], tmp_path / "r")
    assert sorted(out["ran"]) == ["report", "tgr:evaluate", "tgr:relabel", "tgr:train"]
    (model,) = (tmp_path / "r" / "tgr" / "reward").glob("*/reward_model.pt")
    assert RewardRelabel.load(model).threshold is None  # the stage saved R's model
    assert not set(plain.unique().tolist()) <= {0.0, 1.0}
    assert torch.equal(rewards(tmp_path / "r", "tgr"), (plain >= 0.5).float())
    learned = load_result(tmp_path / "r" / "tgr" / "result.json")
    assert learned.threshold == 0.5 and learned.relabel == "[R>=0.5]"
    assert load_result(tmp_path / "r" / "sqil" / "result.json").threshold is None
    build_report(tmp_path / "r", tmp_path / "report")
    report = (tmp_path / "report" / "report.md").read_text()
    assert "| tgr | [R>=0.5] |" in report and "| sqil | R |" in report  # a column of its own


def test_a_shared_stage_is_copied_from_the_job_folder_that_made_it(data_root, tmp_path, caplog):
    """``pipeline.share``: a second job folder with the same stage hashes copies the first's
    annotate, reward, relabel and train outputs (the relabelled dataset hard-linked) and
    ends with the same result; a thresholded job shares the R job's reward model only; an
    entry whose folder no longer holds that output is ignored."""
    share = tmp_path / "shared"
    base = tiny(data_root) + ["pipeline.methods=[tgr]", f"pipeline.share={share}"]
    first = run(base, tmp_path / "a")
    assert first["shared"] == [] and "tgr:reward" in first["ran"]
    again = run(base, tmp_path / "b")
    assert again["shared"] == ["tgr:annotate", "tgr:reward", "tgr:relabel", "tgr:train"]
    assert sorted(again["ran"]) == ["report", "tgr:evaluate"]
    a, b = (load_result(tmp_path / job / "tgr" / "result.json") for job in "ab")
    assert (a.final, a.reward_quality, a.evaluations) == (b.final, b.reward_quality, b.evaluations)
    done = json.loads((tmp_path / "b" / "tgr" / "reward" / "done.json").read_text())
    assert done["shared_from"] == str((tmp_path / "a" / "tgr" / "reward").resolve())

    def inode(job, rel):
        (path,) = (tmp_path / job / "tgr").glob(rel)
        return path.stat().st_ino

    assert inode("a", "relabel/dataset/manifest.json") == inode(
        "b", "relabel/dataset/manifest.json"
    )
    assert inode("a", "train/final.pt") != inode("b", "train/final.pt")  # copied, not linked
    # the thresholded job: reward shared, relabel onward its own
    cut = run(base + ["reward.threshold=0.5"], tmp_path / "c")
    assert cut["shared"] == ["tgr:annotate", "tgr:reward"]
    assert "tgr:relabel" in cut["ran"] and "tgr:train" in cut["ran"]
    # a stale entry (its folder gone) is not trusted: the stage runs
    shutil.rmtree(tmp_path / "a")
    shutil.rmtree(tmp_path / "b" / "tgr" / "train")
    fresh = run(base, tmp_path / "b")
    assert "tgr:train" in fresh["ran"] and "tgr:train" not in fresh["shared"]


def test_tgr_i_after_more_iterations_reuses_the_heads_of_fewer_and_gets_the_same_model(
    data_root, tmp_path, caplog
):
    """``pipeline.share``: TGR-i after 2 refinement iterations copies the heads a finished
    TGR-i after 1 trained (A0, B0, A1, B1, and its distilled head, under a name of its own:
    not the head after 2), trains the rest, and ends with the reward a run without sharing
    gets."""
    share = tmp_path / "shared"
    base = tiny(data_root) + ["pipeline.methods=[tgr_i]", "pipeline.stages=[annotate,reward]"]
    run([*base, f"pipeline.share={share}", "reward.iterations=1"], tmp_path / "one")
    caplog.set_level("INFO")
    shared = run([*base, f"pipeline.share={share}", "reward.iterations=2"], tmp_path / "two")
    assert "tgr_i:reward" in shared["ran"]  # not the whole stage: another configuration
    (line,) = [r.getMessage() for r in caplog.records if "reward heads shared" in r.getMessage()]
    assert line.endswith("tgr_i-A0, tgr_i-A1, tgr_i-B0, tgr_i-B1, tgr_i-distilled1")
    alone = run([*base, "reward.iterations=2"], tmp_path / "alone")
    assert "tgr_i:reward" in alone["ran"]

    def metrics(job):
        (path,) = (tmp_path / job / "tgr_i" / "reward").glob("*/metrics.json")
        return json.loads(path.read_text())

    two, ref = metrics("two"), metrics("alone")
    assert two["quality"] == ref["quality"] and two["iterations"] == ref["iterations"]
    assert [m["name"] for m in two["models"]] == [m["name"] for m in ref["models"]]
    # the entry names the last stage of the key to finish; once its done.json no longer
    # holds the key (run again with other settings, say), it is not trusted
    (entry,) = (share / "reward-heads").glob("*.json")
    assert json.loads(entry.read_text())["out"] == str(
        (tmp_path / "two" / "tgr_i" / "reward").resolve()
    )
    done = tmp_path / "two" / "tgr_i" / "reward" / "done.json"
    marker = json.loads(done.read_text())
    done.write_text(json.dumps({**marker, "heads_key": "other"}))
    caplog.clear()
    run([*base, f"pipeline.share={share}", "reward.iterations=3"], tmp_path / "three")
    assert not [r for r in caplog.records if "reward heads shared" in r.getMessage()]
