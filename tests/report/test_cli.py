"""``srl-report`` end to end: arguments, outputs, exit codes and error text."""

from __future__ import annotations

import csv
import subprocess
import sys

from srl.cli.report import main
from tests.report.synthetic import result, write


def _small_multirun(root):
    for seed in (0, 1):
        for task in ("box", "insertion"):
            job = f"{task}-{seed}"
            for method in ("gt", "bc", "oril", "tgr_i"):
                write(root, job, result(task=task, method=method, seed=seed))


def test_cli_writes_the_report_with_the_chosen_metric(tmp_path, capsys):
    _small_multirun(tmp_path / "multirun")
    out = tmp_path / "report"
    argv = [str(tmp_path / "multirun"), "--out", str(out), "--metric", "precision"]
    assert main([*argv, "--note", "SYNTHETIC DATA"]) == 0
    printed = capsys.readouterr().out
    assert "16 runs, 8 rows" in printed
    text = (out / "report.md").read_text()
    assert text.startswith("# srl report\n\n**SYNTHETIC DATA**\n")
    assert "| precision |" in text and "| auc_pr |" not in text
    assert (out / "figures" / "metric_vs_return_precision.png").is_file()
    # TGR-i iterations only carry AUC-PR here, so that figure falls back to it
    assert (out / "figures" / "tgr_i_iterations_auc_pr.png").is_file()
    with open(out / "report.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 8
    assert not (tmp_path / "multirun" / "report.md").exists()


def test_cli_writes_over_its_own_report_only(tmp_path, capsys):
    _small_multirun(tmp_path / "multirun")
    out = tmp_path / "report"
    assert main([str(tmp_path / "multirun"), "--out", str(out)]) == 0
    assert main([str(tmp_path / "multirun"), "--out", str(out)]) == 0  # its own: again
    for name, text in (("report.md", "# The report guide\n"), ("report.csv", "a,b\n1,2\n")):
        docs = tmp_path / f"docs-{name}"  # e.g. --out docs, beside the guide docs/report.md
        docs.mkdir()
        (docs / name).write_text(text)
        assert main([str(tmp_path / "multirun"), "--out", str(docs)]) == 2
        assert (docs / name).read_text() == text and not (docs / "figures").exists()
        err = capsys.readouterr().err
        assert f"refusing to write over {docs / name}: srl-report did not write it" in err


def test_cli_on_an_empty_directory_exits_2_with_a_message(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("srl-report: ") and "no result.json found" in err
    assert not (tmp_path / "report.md").exists()


def test_cli_on_a_missing_directory_exits_2(tmp_path, capsys):
    assert main([str(tmp_path / "absent")]) == 2
    assert "is not a directory" in capsys.readouterr().err


def test_cli_names_the_bad_file_and_can_skip_it(tmp_path, capsys, caplog):
    _small_multirun(tmp_path)
    bad = write(tmp_path, "extra", {**result(method="tgr"), "budget": 1.5})
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: key 'budget' must be an integer" in err and "--skip-invalid" in err
    assert main([str(tmp_path), "--skip-invalid"]) == 0
    assert [r.levelname for r in caplog.records] == ["WARNING"]
    assert caplog.records[0].getMessage().startswith(f"skipped {bad}: key 'budget'")
    assert f"Skipped (invalid): {bad}" in (tmp_path / "report.md").read_text()


def test_module_entry_point_runs(tmp_path):
    write(tmp_path, "0", result(method="tgr", seed=0))
    done = subprocess.run(
        [sys.executable, "-m", "srl.cli.report", str(tmp_path), "--metric", "f_score"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "1 runs, 1 rows" in done.stdout
    assert "| tgr | 1 |" in (tmp_path / "report.md").read_text()
