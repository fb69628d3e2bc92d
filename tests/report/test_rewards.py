"""``srl-report --rewards``: srl-reward runs' metrics.json into a table of reward quality on V."""

from __future__ import annotations

import pytest

from srl.cli.report import WRITTEN_BY, main
from srl.report import ResultError, reward_label, reward_table
from tests.report.synthetic import reward_metrics, write_reward


def _sweep(root):
    for seed, auc in ((0, 0.60), (1, 0.72)):
        write_reward(root, f"pixels/{seed}", reward_metrics(seed=seed, auc_pr=auc))
    write_reward(root, "pixels/or", reward_metrics(method="oril", auc_pr=0.14))
    write_reward(
        root,
        "features/or",
        reward_metrics(
            method="oril",
            obs="features",
            auc_pr=0.32,
            config={"regularizer": "best"},
            chosen_regularizer="nnpu",
        ),
    )
    sup = reward_metrics(method="sup_and_flat", supervision="timestep", budget=8, auc_pr=0.71)
    write_reward(root, "pixels/sf", sup)


@pytest.mark.parametrize(
    ("method", "config", "label"),
    [
        ("tgr", {"t0_mode": "end", "t0": 25}, "tgr (end, t0=25)"),
        ("tgr_i", {"combine": "mean"}, "tgr_i (step, t0=150)"),
        ("tgr_i", {}, "tgr_i (step, t0=150) [distill]"),
        ("oril", {"regularizer": "nnpu"}, "oril [nnpu]"),
        ("sup_and_flat", {"flat_weight": 0.5}, "sup_and_flat (flat weight 0.5)"),
        ("sup_and_flat", {"flat_weight": 1.0}, "sup_and_flat"),
        ("gt", {"learned": True}, "gt (learned)"),
        ("sqil", {}, "sqil"),
    ],
)
def test_label_names_the_settings_that_change_the_reward(method, config, label):
    assert reward_label(reward_metrics(method=method, config=config)) == label


def test_table_has_a_row_per_setting_and_a_column_per_task_and_obs(tmp_path):
    _sweep(tmp_path)
    lines = reward_table([tmp_path / "pixels", tmp_path / "features"]).splitlines()
    assert lines[0] == "| method | supervision, budget | lift (features) | lift (pixels) |"
    assert lines[1] == "| --- | --- | --- | --- |"
    # episode level before timestep level, then by label; mean ± sd (count) over seeds
    assert lines[2:] == [
        "| oril [best] picked nnpu | episode, 1x | 0.32 (1) | – |",
        "| oril [nnpu] | episode, 1x | – | 0.14 (1) |",
        "| tgr (step, t0=150) | episode, 1x | – | 0.66 ± 0.08 (2) |",
        "| sup_and_flat | timestep, 8x | – | 0.71 (1) |",
    ]


def test_table_of_another_metric(tmp_path):
    _sweep(tmp_path)
    text = reward_table([tmp_path], metric="precision")
    assert "| tgr (step, t0=150) | episode, 1x | – | 0.33 ± 0.04 (2) |" in text


def test_two_runs_of_one_cell_and_seed_are_refused(tmp_path):
    _sweep(tmp_path)
    again = write_reward(tmp_path, "pixels/again", reward_metrics(seed=1, auc_pr=0.1))
    with pytest.raises(ResultError, match="a second run of tgr .*seed 1") as error:
        reward_table([tmp_path])
    assert str(error.value).startswith(f"{again}: ")


def test_a_missing_key_names_the_file_and_the_key(tmp_path):
    data = reward_metrics()
    del data["obs"]
    path = write_reward(tmp_path, "0", data)
    with pytest.raises(ResultError, match=f"{path}: key 'obs' is missing"):
        reward_table([tmp_path])


def test_cli_prints_the_table_or_writes_it(tmp_path, capsys):
    _sweep(tmp_path)
    assert main(["--rewards", str(tmp_path / "pixels"), str(tmp_path / "features")]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("| method | supervision, budget | lift (features) | lift (pixels) |")
    assert "| sup_and_flat | timestep, 8x | – | 0.71 (1) |" in printed
    out = tmp_path / "tables" / "v.md"
    argv = ["--rewards", str(tmp_path), "--metric", "precision", "--out", str(out), "--note", "N"]
    assert main(argv) == 0
    text = out.read_text()
    assert text.startswith(f"{WRITTEN_BY}\n\n**N**\n\n| method |") and "0.35 (1)" in text
    assert main(argv) == 0  # its own file: written again
    mine = tmp_path / "notes.md"  # a file srl-report did not write is never written over
    mine.write_text("my notes\n")
    assert main([*argv[:-4], "--out", str(mine)]) == 2
    assert mine.read_text() == "my notes\n"
    assert "refusing to write over" in capsys.readouterr().err


def test_cli_errors_exit_2_or_usage(tmp_path, capsys):
    assert main(["--rewards", str(tmp_path)]) == 2
    assert "no srl-reward run (no metrics.json)" in capsys.readouterr().err
    with pytest.raises(SystemExit) as usage:
        main([str(tmp_path), "--rewards", str(tmp_path)])
    assert usage.value.code == 2 and "not two" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([])
    assert "give one of MULTIRUN_DIR" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--rewards", str(tmp_path), "--skip-invalid"])
    assert "--skip-invalid reads result.json files" in capsys.readouterr().err
