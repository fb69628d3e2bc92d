"""pipeline.select: reward-model candidates per grid setting, the best per V metric, one
policy per distinct pick, and what srl-report and the records make of them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from srl.config.pipeline import SelectConfig, SelectGrid
from srl.pipeline import run_pipeline
from srl.pipeline.records import cell_key
from srl.pipeline.run import setting_tag
from srl.report import build_report, find_incomplete, load_result
from tests.pipeline.conftest import make, tiny

METRICS = ["auc_pr", "precision", "f_score"]
SELECT = [f"pipeline.select.metrics=[{','.join(METRICS)}]", "pipeline.select.grid.t0=[1,3]"]


def test_candidates_are_the_product_of_the_options_each_method_reads():
    select = SelectConfig(metrics=["auc_pr"], grid={"lr": [1e-4, 3e-4], "t0": [5, 9]})
    assert select.candidates("tgr") == [
        {"lr": 1e-4, "t0": 5}, {"lr": 1e-4, "t0": 9}, {"lr": 3e-4, "t0": 5}, {"lr": 3e-4, "t0": 9}
    ]  # fmt: skip
    assert select.candidates("oril") == [{"lr": 1e-4}, {"lr": 3e-4}]  # ORIL has no t0
    assert SelectConfig(metrics=["auc_pr"], grid={"t0": [5]}).candidates("sqil") == [{}]
    # SQIL memorises D_E and OT solves transport problems: no net, so no lr grid to train
    assert select.candidates("sqil") == [{}] and select.candidates("ot") == [{}]
    assert select.candidates("sup_demo") == [{"lr": 1e-4}, {"lr": 3e-4}]
    assert select.selects("tgr_i") and not select.selects("gt") and not select.selects("bc")
    assert not SelectConfig().active and SelectConfig().candidates("tgr") == [{}]
    assert setting_tag({"lr": 1e-4, "t0": 5}) == "lr=0.0001,t0=5"
    assert setting_tag({}) == "as-configured"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"metrics": ["accuracy"]}, "pipeline.select.metrics: 'accuracy' is not allowed"),
        ({"metrics": ["auc_pr", "auc_pr"]}, "lists a name twice"),
        ({"grid": {"lr": [1e-4, 3e-4]}}, "pipeline.select.metrics is empty"),
        ({"metrics": ["auc_pr"], "grid": {"t0": []}}, "grid.t0 is empty"),
        ({"metrics": ["auc_pr"], "grid": {"t0": [5, 5]}}, "grid.t0 lists a value twice"),
        ({"metrics": ["auc_pr"], "grid": {"t0": [-1]}}, "grid.t0: reward.t0 must be >= 0"),
        ({"metrics": ["auc_pr"], "grid": {"regularizer": ["pux"]}}, "'pux' is not allowed"),
        ({"metrics": ["auc_pr"], "grid": {"lr": [0.0]}}, "reward.lr must be a positive"),
    ],
)
def test_bad_selections_are_refused_naming_the_key(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SelectConfig(**kwargs)


def test_an_unknown_grid_option_is_refused_at_composition(data_root):
    with pytest.raises(Exception, match="pipeline.select.grid.lrr"):
        make(tiny(data_root) + ["pipeline.select.metrics=[auc_pr]", "pipeline.select.grid.lrr=[1]"])
    assert SelectGrid(lr=[1e-3]).items() == [("lr", [1e-3])]


def test_each_metric_picks_the_best_candidate_and_each_pick_trains_once(data_root, tmp_path):
    records = tmp_path / "records"
    overrides = tiny(data_root) + SELECT + [
        "pipeline.methods=[bc,tgr]", f"pipeline.records={records}", "pipeline.report_episodes=2",
    ]  # fmt: skip
    job = tmp_path / "job"
    out = run_pipeline(make(overrides), job, overrides=overrides)
    assert not out["failed"]
    # one reward model per t0, nothing else trained in the candidates' folders before the picks
    tags = ["t0=1", "t0=3"]
    scores = {}
    for tag in tags:
        metrics = job / "tgr" / "candidates" / tag / "reward"
        (found,) = metrics.glob("*/metrics.json")
        scores[tag] = json.loads(found.read_text())["quality"]
    selection = json.loads((job / "tgr" / "selection.json").read_text())
    assert selection["scores"] == scores
    for metric in METRICS:  # the best on V by each metric; ties to the first tag
        best = max(tags, key=lambda t: (scores[t][metric], -tags.index(t)))
        assert selection["picks"][metric] == best
        result = load_result(job / "tgr" / f"best-{metric}" / "result.json")
        assert result.selected_by == metric and result.setting == {"t0": int(best[3:])}
        assert result.reward_quality == pytest.approx(
            {k: scores[best][k] for k in result.reward_quality}
        )
        assert Path(result.train_dir) == (job / "tgr" / "candidates" / best / "train").resolve()
        assert result.report == {"episodes": 2, "seed": 3000}
    # a policy per distinct pick, not per metric; the losing candidate trains none
    picked = set(selection["picks"].values())
    trained = sorted(label for label in out["ran"] if label.endswith(":train"))
    firsts = {tag: next(m for m in METRICS if selection["picks"][m] == tag) for tag in picked}
    assert trained == sorted(["bc:train"] + [f"tgr/best-{m}:train" for m in firsts.values()])
    for tag in set(tags) - picked:
        assert not (job / "tgr" / "candidates" / tag / "train").exists()
    # BC learns no reward: no selection, its result where it always was
    bc = load_result(job / "bc" / "result.json")
    assert bc.selected_by is None and bc.setting is None
    # the report: a row per pick, the candidates not listed as missing
    report = build_report(job, tmp_path / "report")
    text = report["report_md"].read_text()
    assert "selected_by" in text and "auc_pr" in text
    assert report["n_runs"] == 1 + len(METRICS)
    assert not find_incomplete(job)
    # compute: every candidate's reward seconds once, each policy's train seconds once
    recorded = {m: json.loads((records / "job" / "tgr" / f"best-{m}" / "record.json").read_text())
                for m in METRICS}  # fmt: skip
    reward_total = sum(r["stage_seconds"].get("reward", 0.0) for r in recorded.values())
    candidate_reward = sum(
        json.loads((job / "tgr" / "candidates" / t / "reward" / "done.json").read_text())["seconds"]
        for t in tags
    )
    assert reward_total == pytest.approx(candidate_reward)
    assert sum("train" in r["stage_seconds"] for r in recorded.values()) == len(picked)
    assert (records / "job" / "tgr" / "best-auc_pr" / "selection.json").is_file()
    # the same cell on a fresh machine (another job folder): every pick recorded, no compute
    again = run_pipeline(make(overrides), tmp_path / "elsewhere" / "job", overrides=overrides)
    assert not [label for label in again["ran"] if label != "report"]
    assert sorted(again["skipped"]) == sorted(
        ["bc:recorded"] + [f"tgr/best-{m}:recorded" for m in METRICS]
    )


def _pick_key(overrides, metric: str, job_dir: Path) -> str:
    from srl.config import validate
    from srl.pipeline.run import selection_runs
    from srl.pipeline.stages import Job, MethodRun

    cfg = make(overrides)
    select = validate(cfg)["pipeline"].select
    job = Job(cfg=cfg, dir=job_dir, dataset=job_dir / "data")
    _, picks = selection_runs(MethodRun("tgr", cfg, job_dir / "tgr", job), select)
    return cell_key(next(p for p in picks if p.selected_by == metric))[0]


def test_a_picks_record_is_keyed_on_its_metric_and_grid(data_root, tmp_path):
    base = tiny(data_root) + [
        "pipeline.methods=[tgr]",
        "pipeline.select.metrics=[auc_pr,precision]",
    ]
    key = _pick_key(base + ["pipeline.select.grid.t0=[1,3]"], "auc_pr", tmp_path)
    assert key == _pick_key(base + ["pipeline.select.grid.t0=[1,3]"], "auc_pr", tmp_path / "x")
    assert key != _pick_key(base + ["pipeline.select.grid.t0=[1,2]"], "auc_pr", tmp_path)
    assert key != _pick_key(base + ["pipeline.select.grid.t0=[1,3]"], "precision", tmp_path)
    # an option the method does not read leaves its candidates, and so its key, as they were
    assert key == _pick_key(
        base + ["pipeline.select.grid.t0=[1,3]", "pipeline.select.grid.eta=[0.3,0.6]"],
        "auc_pr", tmp_path,
    )  # fmt: skip


def test_choose_gives_each_metric_its_own_best_and_shares_a_policy_between_ties(tmp_path):
    from srl.config import validate
    from srl.pipeline.run import choose, selection_runs
    from srl.pipeline.stages import Job, MethodRun, RewardStage

    overrides = tiny(tmp_path) + ["pipeline.select.metrics=[auc_pr,precision,f_score]",
                                  "pipeline.select.grid.lr=[1e-4,3e-4,1e-3]"]  # fmt: skip
    cfg = make(overrides)
    job = Job(cfg=cfg, dir=tmp_path / "job", dataset=tmp_path / "data")
    base = MethodRun("oril", cfg, job.dir / "oril", job)
    candidates, picks = selection_runs(base, validate(cfg)["pipeline"].select)
    assert [c.selection["candidate"] for c in candidates] == ["lr=0.0001", "lr=0.0003", "lr=0.001"]
    scores = {  # AUC-PR picks the second, precision the third, F-score ties the first two
        "lr=0.0001": (0.5, 0.6, 0.7), "lr=0.0003": (0.8, 0.5, 0.7), "lr=0.001": (0.4, 0.9, 0.6),
    }  # fmt: skip
    for candidate in candidates:
        auc_pr, precision, f_score = scores[candidate.selection["candidate"]]
        quality = {"precision": precision, "recall": 0.5, "f_score": f_score, "auc_pr": auc_pr,
                   "roc_auc": 0.5, "n_steps": 10, "n_positive": 2}  # fmt: skip
        folder = RewardStage.reward_dir(candidate)
        folder.mkdir(parents=True)
        (folder / "metrics.json").write_text(json.dumps({"quality": quality}))
    summary = choose(base, candidates, picks)
    assert summary["picks"] == {
        "auc_pr": "lr=0.0003",
        "precision": "lr=0.001",
        "f_score": "lr=0.0001",
    }
    by_metric = {p.selected_by: p for p in picks}
    for metric, tag in summary["picks"].items():
        pick = by_metric[metric]
        assert pick.stage_dir("train") == job.dir / "oril" / "candidates" / tag / "train"
        assert pick.stage_dir("evaluate") == job.dir / "oril" / f"best-{metric}" / "evaluate"
        assert float(pick.cfg.reward.lr) == float(tag.removeprefix("lr="))
        assert pick.selection["setting"] == {"lr": float(tag.removeprefix("lr="))}
    assert json.loads((base.dir / "selection.json").read_text())["picks"] == summary["picks"]


def test_a_selection_without_the_reward_stage_stops_after_its_candidates(data_root, tmp_path):
    """``pipeline.stages=[annotate]`` under selection: the candidates are annotated, and
    with no reward model to pick from, no pick runs and nothing fails."""
    overrides = tiny(data_root) + SELECT + ["pipeline.methods=[tgr]", "pipeline.stages=[annotate]"]
    out = run_pipeline(make(overrides), tmp_path, overrides=overrides)
    assert not out["failed"] and not out["results"]
    assert sorted(out["ran"]) == ["tgr/candidates/t0=1:annotate", "tgr/candidates/t0=3:annotate"]
    assert not (tmp_path / "tgr" / "selection.json").exists()


def test_a_plan_leaves_out_a_method_whose_selection_fails_and_keys_the_rest(
    data_root, monkeypatch, caplog
):
    from srl.pipeline import run as pipeline_run
    from srl.pipeline.plan import planned_keys

    overrides = tiny(data_root) + SELECT + ["pipeline.methods=[bc,tgr]"]
    cfg = make(overrides)
    assert set(planned_keys(cfg, overrides)) == {"bc", *(f"tgr/best-{m}" for m in METRICS)}

    def refused(base, select):
        raise pipeline_run.PipelineError(f"{base.method}: candidate {{'t0': 3}}: refused")

    monkeypatch.setattr(pipeline_run, "selection_runs", refused)
    caplog.set_level("INFO")
    assert set(planned_keys(cfg, overrides)) == {"bc"}  # the plan is still written
    assert "no planned key for tgr" in caplog.text and "refused" in caplog.text
