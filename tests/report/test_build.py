"""build_report end to end on synthetic multiruns: table values, CSV, PNGs, notes, errors."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from matplotlib.image import imread

from srl.report import ResultError, build_report, load_runs
from srl.report.figures import _legend_columns, correlations, mean_band, reference_runs
from srl.report.stats import student_t_quantile
from tests.report.synthetic import result, write

T2 = student_t_quantile(0.975, 2)  # 4.3027: three seeds
T1 = student_t_quantile(0.975, 1)  # 12.706: two seeds

QUALITY = {
    0: {"auc_pr": 0.5, "precision": 0.6, "recall": 0.4, "f_score": 0.48, "roc_auc": 0.7},
    1: {"auc_pr": 0.7, "precision": 0.8, "recall": 0.5, "f_score": 0.62, "roc_auc": 0.8},
    2: {"auc_pr": 0.9, "precision": 0.9, "recall": 0.6, "f_score": 0.72, "roc_auc": 0.9},
}


def _tree(root):
    """box/episode: gt x3, bc x2, oril x1, tgr_i x3 with pinned finals; slide: tgr_i x2;
    box/timestep: sup_and_flat x2. Jobs are Hydra-style numbered dirs."""
    job = 0

    def put(**kwargs):
        nonlocal job
        write(root, str(job), result(**kwargs))
        job += 1

    for seed, (s, r) in enumerate([(0.8, 16.0), (0.9, 18.0), (1.0, 20.0)]):
        put(method="gt", seed=seed, final_success=s, final_return=r)
    for seed, (s, r) in enumerate([(0.3, 6.0), (0.5, 10.0)]):
        put(method="bc", seed=seed, final_success=s, final_return=r)
    put(method="oril", seed=0, final_success=0.55, final_return=11.0)
    for seed, (s, r) in enumerate([(0.6, 12.0), (0.7, 15.0), (0.8, 18.0)]):
        put(method="tgr_i", seed=seed, final_success=s, final_return=r, quality=QUALITY[seed])
    for seed in (0, 1):
        put(task="slide", method="tgr_i", seed=seed, final_success=0.4 + 0.2 * seed)
    for seed in (0, 1):
        put(method="sup_and_flat", supervision="timestep", seed=seed)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("multirun")
    _tree(root)
    return root, build_report(root)


def _row(report, **key):
    rows = [r for r in report["rows"] if all(r.key[k] == v for k, v in key.items())]
    assert len(rows) == 1, key
    return rows[0]


def test_table_means_and_intervals_by_hand(report):
    _, out = report
    gt = _row(out, task="box", method="gt", supervision="episode")
    assert gt.success.mean == pytest.approx(0.9)
    assert gt.success.half_width == pytest.approx(T2 * 0.1 / math.sqrt(3))
    assert gt.ret.mean == pytest.approx(18.0)
    assert gt.ret.half_width == pytest.approx(T2 * 2.0 / math.sqrt(3))
    bc = _row(out, task="box", method="bc")
    # two seeds: sd = |a - b| / sqrt(2), half = t_{0.975,1} * sd / sqrt(2) = t * |a - b| / 2
    assert bc.success.half_width == pytest.approx(T1 * 0.2 / 2)
    assert bc.ret.mean == pytest.approx(8.0)
    tgr_i = _row(out, task="box", method="tgr_i")
    assert tgr_i.quality["auc_pr"].mean == pytest.approx(0.7)
    assert tgr_i.quality["auc_pr"].half_width == pytest.approx(T2 * 0.2 / math.sqrt(3))
    assert tgr_i.quality["precision"].mean == pytest.approx((0.6 + 0.8 + 0.9) / 3)
    assert "auc_pr" not in gt.quality
    oril = _row(out, task="box", method="oril")
    assert (oril.success.mean, oril.success.half_width) == (0.55, None)


def test_rows_put_gt_and_bc_first_in_each_setup(report):
    _, out = report
    order = [(r.key["task"], r.key["supervision"], r.key["method"]) for r in out["rows"]]
    assert order == [
        ("box", "episode", "gt"),
        ("box", "episode", "bc"),
        ("box", "episode", "oril"),
        ("box", "episode", "tgr_i"),
        ("box", "timestep", "sup_and_flat"),
        ("slide", "episode", "tgr_i"),
    ]
    assert [len(r.runs) for r in out["rows"]] == [3, 2, 1, 3, 2, 2]


def test_markdown_table(report):
    root, out = report
    assert out["report_md"] == root / "report.md"
    text = out["report_md"].read_text()
    half = T2 * 0.1 / math.sqrt(3)
    assert f"| box | pixels | episode | 1 | crr | **gt** (ref.) | 3 | 0.900 ± {half:.3f} | " in text
    assert "| oril | 1 | 0.550 (n=1) | 11.00 (n=1) | " in text
    assert "| auc_pr |" in text.splitlines()[text.splitlines().index("## Final scores") + 4]
    lines = [line for line in text.splitlines() if line.startswith("| box")]
    assert lines[0].endswith("| - |")  # GT has no reward metric
    assert "scale `cpu`" in text  # constant keys are stated once, not as columns


def test_csv_parses_and_matches_the_rows(report):
    _, out = report
    with open(out["report_csv"], newline="") as f:
        records = list(csv.DictReader(f))
    assert len(records) == len(out["rows"])
    gt = records[0]
    assert (gt["task"], gt["method"], gt["n"], gt["seeds"]) == ("box", "gt", "3", "0 1 2")
    half = T2 * 0.1 / math.sqrt(3)
    assert float(gt["success_rate_mean"]) == pytest.approx(0.9)
    assert float(gt["success_rate_ci_low"]) == pytest.approx(0.9 - half)
    assert float(gt["success_rate_ci_high"]) == pytest.approx(0.9 + half)
    assert gt["auc_pr_mean"] == ""
    oril = next(r for r in records if r["method"] == "oril")
    assert oril["success_rate_ci_low"] == "" and float(oril["return_mean"]) == 11.0
    tgr_i = next(r for r in records if r["method"] == "tgr_i" and r["task"] == "box")
    assert float(tgr_i["f_score_mean"]) == pytest.approx((0.48 + 0.62 + 0.72) / 3)


def test_figures_are_written_and_non_trivial(report):
    root, out = report
    names = sorted(p.name for p in out["figures"])
    assert names == [
        "curves_return_episode_b1.png",
        "curves_return_timestep_b1.png",
        "curves_success_rate_episode_b1.png",
        "curves_success_rate_timestep_b1.png",
        "metric_vs_return_auc_pr.png",
        "tgr_i_iterations_auc_pr.png",
    ]
    text = out["report_md"].read_text()
    for path in out["figures"]:
        assert path.parent == root / "figures"
        assert path.stat().st_size > 20_000
        image = imread(path)
        height, width = image.shape[:2]
        assert 400 <= height <= 3000 and 500 <= width <= 4000
        assert np.asarray(image[..., :3]).std() > 0.05  # not a blank canvas
        assert f"](figures/{path.name})" in text


def test_pearson_r_in_the_report(report):
    root, out = report
    runs, _ = load_runs(root)
    r = correlations(runs, metric="auc_pr")
    assert set(r) == {"box", "slide"}
    box = [run for run in runs if run.task == "box" and run.reward_quality is not None]
    assert len(box) == r["box"][1] == 6  # oril, tgr_i x3, sup_and_flat x2; not GT or BC
    x = [run.reward_quality["auc_pr"] for run in box]
    y = [run.final["return"] for run in box]
    assert r["box"][0] == pytest.approx(np.corrcoef(x, y)[0, 1])
    text = out["report_md"].read_text()
    assert f"- box: r = {r['box'][0]:.3f} over 6 runs" in text


def test_mean_band_by_hand():
    x, mean, low, high = mean_band([[(0, 1.0), (10, 2.0)], [(0, 3.0), (10, 4.0)], [(10, 6.0)]])
    assert x.tolist() == [0.0, 10.0]
    assert mean.tolist() == pytest.approx([2.0, 4.0])
    assert high[0] - 2.0 == pytest.approx(T1 * math.sqrt(2) / math.sqrt(2))
    assert high[1] - 4.0 == pytest.approx(T2 * 2.0 / math.sqrt(3))
    _, _, low1, _ = mean_band([[(0, 1.0)]])
    assert math.isnan(low1[0])


def test_missing_figures_are_noted_not_drawn(tmp_path):
    for seed in (0, 1):
        write(tmp_path, f"{seed}", result(method="gt", seed=seed))
        write(tmp_path, f"{seed}", result(method="bc", seed=seed))
    out = build_report(tmp_path, tmp_path / "out")
    assert {p.name for p in out["figures"]} == {
        "curves_return_episode_b1.png",
        "curves_success_rate_episode_b1.png",
    }
    text = (tmp_path / "out" / "report.md").read_text()
    assert "No auc_pr-vs-return figure" in text
    assert "No TGR-i iteration figure" in text
    assert not (tmp_path / "report.md").exists()


def test_invalid_files_fail_listing_every_one(tmp_path):
    good = write(tmp_path, "0", result(method="tgr"))
    bad1 = write(tmp_path, "1", {**result(method="oril"), "schema": 0})
    data = result(method="sqil")
    del data["final"]
    bad2 = write(tmp_path, "2", data)
    with pytest.raises(ResultError) as info:
        build_report(tmp_path)
    message = str(info.value)
    assert "2 invalid result.json" in message
    assert f"{bad1}: key 'schema'" in message and f"{bad2}: key 'final' is missing" in message
    assert str(good) not in message
    assert not (tmp_path / "report.md").exists()

    out = build_report(tmp_path, skip_invalid=True)
    assert out["n_runs"] == 1 and len(out["skipped"]) == 2
    text = out["report_md"].read_text()
    assert f"Skipped (invalid): {bad1}: key 'schema'" in text


def test_an_empty_multirun_is_an_error_not_an_empty_report(tmp_path):
    (tmp_path / "0" / ".hydra").mkdir(parents=True)
    with pytest.raises(ResultError, match="no result.json found"):
        build_report(tmp_path)
    assert list(tmp_path.iterdir()) == [tmp_path / "0"]


def test_unknown_metric_is_refused(tmp_path):
    with pytest.raises(ValueError, match="metric must be one of"):
        build_report(tmp_path, metric="accuracy")


def test_shared_seeds_are_flagged(tmp_path):
    write(tmp_path, "0", result(method="tgr", seed=0))
    write(tmp_path, "1", result(method="tgr", seed=0, final_success=0.1))
    out = build_report(tmp_path)
    assert len(out["rows"]) == 1 and len(out["rows"][0].runs) == 2
    assert "2 runs share seeds [0]" in out["report_md"].read_text()


def test_budget_figures_when_a_method_spans_budgets(tmp_path):
    for budget in (1, 4):
        for seed in (0, 1):
            job = f"b{budget}-s{seed}"
            write(
                tmp_path,
                job,
                result(method="sup_demo", supervision="timestep", budget=budget, seed=seed),
            )
            write(
                tmp_path, job, result(method="gt", supervision="timestep", budget=budget, seed=seed)
            )
    write(tmp_path, "e", result(method="tgr", seed=0))  # one budget only: no episode figure
    out = build_report(tmp_path)
    names = {p.name for p in out["figures"]}
    assert "budget_return_timestep.png" in names
    assert "budget_return_episode.png" not in names
    assert {"curves_return_timestep_b1.png", "curves_return_timestep_b4.png"} <= names
    assert "curves_return_episode_b1.png" in names
    assert "No budget figure" not in out["report_md"].read_text()


def test_gt_reference_is_borrowed_across_setups_but_bc_is_not(tmp_path):
    for seed in (0, 1):
        write(tmp_path, f"e{seed}", result(method="gt", seed=seed))
        write(tmp_path, f"e{seed}", result(method="bc", seed=seed))
        write(tmp_path, f"e{seed}", result(method="tgr_i", seed=seed))
        write(tmp_path, f"t{seed}", result(method="sup_demo", supervision="timestep", seed=seed))
    runs, _ = load_runs(tmp_path)
    timestep = {"supervision": "timestep", "budget": 1}
    refs = reference_runs(runs, timestep, "box")
    assert sorted((r.method, r.supervision, r.seed) for r in refs) == [
        ("gt", "episode", 0),
        ("gt", "episode", 1),
    ]
    episode = reference_runs(runs, {"supervision": "episode", "budget": 1}, "box")
    assert sorted(r.method for r in episode) == ["bc", "bc", "gt", "gt"]
    assert reference_runs(runs, timestep, "slide") == []


def test_legend_columns_fit_the_width():
    assert _legend_columns([1.0] * 6, 8.8) == 6
    assert _legend_columns([1.0] * 6, 4.0) == 3  # 3 columns of 2 rows: 3.0 in
    assert _legend_columns([3.0, 1.0, 1.0, 1.0], 6.4) == 4  # 6.0 in of 6.08 usable
    assert _legend_columns([3.0, 1.0, 1.0, 1.0], 5.0) == 2  # 3 cols [3, 1] [1] [1]: 5.0 > 4.75
    assert _legend_columns([1.0, 1.0, 1.0, 3.0], 4.5) == 2  # [1, 1] [1, 3]: 4.0 in
    assert _legend_columns([5.0, 5.0], 6.4) == 1


def test_varying_observations_split_figures_and_add_columns(tmp_path):
    for obs in ("pixels", "features"):
        for seed in (0, 1):
            data = result(method="tgr", seed=seed)
            data["obs_reward"] = data["obs_policy"] = obs
            write(tmp_path / obs, str(seed), data)
    out = build_report(tmp_path)
    assert [(r.key["obs_policy"], len(r.runs)) for r in out["rows"]] == [
        ("features", 2),
        ("pixels", 2),
    ]
    header = next(
        line for line in out["report_md"].read_text().splitlines() if line.startswith("| task")
    )
    assert header.endswith("| obs_reward | n | success rate | return | auc_pr |")
    names = {p.name for p in out["figures"]}
    assert "curves_return_episode_b1_obs_policy-features_obs_reward-features.png" in names
    assert "curves_return_episode_b1_obs_policy-pixels_obs_reward-pixels.png" in names


def test_the_report_names_the_commits_of_its_records(tmp_path, report):
    from srl.report.build import provenance

    assert "commits not recorded" in provenance(tmp_path)
    for name, revision in (("a", "1111111"), ("b", "2222222"), ("c", "1111111")):
        folder = tmp_path / name
        folder.mkdir()
        code = {"version": "0.1.0", "revision": revision, "source_hash": "x"}
        (folder / "record.json").write_text(json.dumps({"code": code}))
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "record.json").write_text("{not json")  # damaged: left out
    line = provenance(tmp_path)
    assert line == (
        f"Provenance: `srl-report {tmp_path}`; the runs' code at commit `1111111`, `2222222`."
    )
    assert "Provenance: `srl-report" in report[1]["report_md"].read_text()


def test_the_report_names_the_data_of_its_records_and_says_when_it_differs(tmp_path):
    from srl.report.build import provenance

    records = (("a", "box-both-cpu-seed0", "ab" * 32), ("b", "box-both-cpu-seed0", "ab" * 32),
               ("c", "slide-both-cpu-seed0", "cd" * 32))  # fmt: skip
    for name, dataset, content in records:
        (tmp_path / name).mkdir()
        record = {"dataset": f"data/{dataset}", "dataset_hash": content}
        (tmp_path / name / "record.json").write_text(json.dumps(record))
    line = provenance(tmp_path)
    assert line.endswith(
        "Data (content hash: records): `box-both-cpu-seed0` `abababababab`: 2; "
        "`slide-both-cpu-seed0` `cdcdcdcdcdcd`: 1."
    )
    assert "different data" not in line
    (tmp_path / "d").mkdir()
    record = {"dataset": "/elsewhere/slide-both-cpu-seed0", "dataset_hash": "ef" * 32}
    (tmp_path / "d" / "record.json").write_text(json.dumps(record))
    assert (
        "`slide-both-cpu-seed0` `cdcdcdcdcdcd`: 1, `efefefefefef`: 1 (**records made on "
        "different data**)." in provenance(tmp_path)
    )


def test_a_method_without_a_reward_model_to_choose_joins_every_selection_figure(tmp_path):
    """constant (R = 1) has no reward model to select: it is drawn in each selection
    metric's curve figure of its set-up, not in a figure of its own."""
    from srl.report.figures import _panel_sets
    from srl.report.results import load_result

    runs = []
    for method, selected_by in [("tgr", "auc_pr"), ("tgr", "precision"), ("constant", None)]:
        data = result(method="tgr", final_success=0.1) | {"method": method}
        if selected_by:
            data |= {"selected_by": selected_by, "selection": {"setting": {"lr": 1e-4}}}
        runs.append(load_result(write(tmp_path, f"{method}-{selected_by}", data)))
    sets, keys = _panel_sets(runs)
    assert "selected_by" in keys and len(sets) == 2
    for values, members in sets.items():
        assert sorted(r.method for r in members) == ["constant", "tgr"]
        assert None not in values


def test_picks_that_share_their_policies_are_one_row(tmp_path):
    """Metrics that picked the same candidate on every seed trained the same policies: the
    table shows them as one row naming both; a pick that differs on any seed stays a row of
    its own, and the CSV keeps a row per metric."""
    from srl.report.results import load_result
    from srl.report.table import group_runs, markdown_table, merge_shared_picks

    picks = {0: {"auc_pr": "a", "f_score": "b", "precision": "b"},
             1: {"auc_pr": "c", "f_score": "c", "precision": "d"}}  # fmt: skip
    runs = []
    for seed, chosen in picks.items():
        for metric, candidate in chosen.items():
            data = result(method="tgr", seed=seed) | {
                "selected_by": metric,
                "selection": {"candidate": candidate, "setting": {"lr": 1e-4}},
                "train_dir": f"/runs/s{seed}/tgr/candidates/{candidate}/train",
            }
            runs.append(load_result(write(tmp_path / f"s{seed}", metric, data)))
    assert [r.key["selected_by"] for r in merge_shared_picks(group_runs(runs))] == [
        "auc_pr",
        "f_score",
        "precision",
    ]  # fmt: skip (seed 1 parts f_score from precision)
    seed0 = [r for r in runs if r.seed == 0]
    rows = merge_shared_picks(group_runs(seed0))
    assert [r.key["selected_by"] for r in rows] == ["auc_pr", "f_score, precision"]
    assert "| f_score, precision |" in markdown_table(group_runs(seed0))
    build_report(tmp_path / "s0", tmp_path / "out")
    with open(tmp_path / "out" / "report.csv") as f:
        assert [row["selected_by"] for row in csv.DictReader(f)] == [
            "auc_pr", "f_score", "precision"
        ]  # fmt: skip
    text = (tmp_path / "out" / "report.md").read_text()
    assert "3 runs" in text and "in 2 rows" in text and "picked the same reward model" in text


def test_curves_say_they_are_training_evaluations_where_finals_are_report_ones(tmp_path):
    """With report evaluations, the curves' last points and the table's finals come from
    other episodes: the page says so; without them (finals are the last training
    evaluation) it has nothing to add."""
    for seed in (0, 1):
        write(tmp_path / "a", f"{seed}", result(method="gt", seed=seed))
        data = result(method="gt", seed=seed) | {"report": {"episodes": 50, "seed": 3000}}
        write(tmp_path / "b", f"{seed}", data)
    phrase = "not the report evaluation of the table above"
    plain = build_report(tmp_path / "a", tmp_path / "out-a")["report_md"].read_text()
    reported = build_report(tmp_path / "b", tmp_path / "out-b")["report_md"].read_text()
    assert phrase not in plain
    curves = reported.split("## Training curves")[1].split("\n## ")[0]
    assert phrase in curves and "50 episodes of env seed 3000" in reported


def test_the_report_counts_the_precision_its_records_ran_in(tmp_path):
    from srl.report.build import arithmetic_text, provenance

    assert arithmetic_text(tmp_path) == ""
    cells = {  # name: (train summary, reward metrics)
        "gt-s0": ({"precision": "bf16"}, None),
        "gt-s1": ({"precision": "fp32"}, None),
        "tgr-s0": ({"precision": "bf16"}, {"obs": "pixels", "precision": "bf16", "models": [{}]}),
        # made before metrics.json said it: the config's choice, or unknown for auto
        "tgr-s1": ({}, {"obs": "pixels", "models": [{}], "config": {"pixel_precision": "fp32"}}),
        "tgr-s2": ({"precision": "bf16"},
                   {"obs": "pixels", "models": [{}], "config": {"pixel_precision": "auto"}}),
        "sqil-s0": ({"precision": "bf16"}, {"obs": "pixels", "precision": None, "models": []}),
        "oril-f": ({"precision": "bf16"}, {"obs": "features", "precision": "fp32"}),
        "damaged": (None, None),
    }  # fmt: skip
    for name, (summary, metrics) in cells.items():
        folder = tmp_path / name
        (folder / "train").mkdir(parents=True)
        (folder / "record.json").write_text("{}")
        (folder / "train" / "summary.json").write_text(
            "{not json" if summary is None else json.dumps(summary)
        )
        if metrics is not None:
            (folder / "reward").mkdir()
            (folder / "reward" / "metrics.json").write_text(json.dumps(metrics))
    text = arithmetic_text(tmp_path)
    assert text == (
        " Arithmetic (precision: records): policies bf16: 5, fp32: 1, unrecorded: 1; "
        "pixel reward nets bf16: 1, fp32: 1, unrecorded (auto): 1."
    )
    assert provenance(tmp_path).endswith(text)
