"""srl-study: the study's multiruns in order with records, then each figure's report;
a second run skips every recorded cell."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from srl.cli.study import FIGURES, main, study_commands
from tests.pipeline.conftest import tiny

ROOT = Path(__file__).resolve().parents[2]


def test_every_figure_has_its_experiments_and_a_report():
    commands = study_commands(list(FIGURES), records=Path("rec"), report_dir=Path("out"))
    experiments = [c[4] for _, c in commands if c[2] == "srl.cli.pipeline"]
    for experiment in experiments:
        assert (ROOT / "conf" / "experiment" / f"{experiment.split('=')[1]}.yaml").is_file()
    assert len(experiments) == sum(len(v) for v in FIGURES.values())
    fig3 = [c for f, c in commands if f == "fig3"]
    assert [c[4] for c in fig3[:2]] == [
        "experiment=fig3_episode_level",
        "experiment=fig3_paper_crr",
    ]
    assert {"scale=cpu", "obs=both", "hydra/launcher=parallel", "pipeline.records=rec/fig3"} <= set(
        fig3[0]
    )
    assert fig3[-1][2:] == ["srl.cli.report", "rec/fig3", "--out", "out/fig3", "--skip-invalid"]
    # last, the claims over Figs. 3 and 4 together, whichever of them ran
    assert commands[-1][0] == "claims" and commands[-1][1][2:] == [
        "srl.cli.report", "--claims", "rec/fig3", "rec/fig4", "--out", "out/claims.md",
    ]  # fmt: skip
    assert study_commands(["fig4"])[-1][0] == "claims"
    assert all(f != "claims" for f, _ in study_commands(["fig5", "fig6"]))
    paper = study_commands(["fig4"], scale="paper")[0][1]
    assert "scale=paper" in paper and "obs=both" not in paper  # the experiments' pixels


def test_dry_run_prints_the_commands_and_runs_nothing(tmp_path, capsys):
    assert main(["--figures", "fig4", "--dry-run", "--records", str(tmp_path / "r"),
                 "--", "task=box"]) == 0  # fmt: skip
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("srl-study: srl.cli.pipeline -m experiment=fig4_timestep_level")
    assert lines[0].endswith("task=box") and "srl.cli.report" in lines[1]
    assert not (tmp_path / "r").exists()


def test_an_unknown_figure_is_refused():
    proc = subprocess.run([sys.executable, "-m", "srl.cli.study", "--figures", "fig9"],
                          capture_output=True, text=True, cwd=ROOT)  # fmt: skip
    assert proc.returncode == 2 and "invalid choice: 'fig9'" in proc.stderr


def test_a_study_runs_records_reports_and_skips_what_is_recorded(data_root, tmp_path):
    records, pages = tmp_path / "results", tmp_path / "pages"
    extra = tiny(data_root) + [
        "obs=features", "task=lift", "pipeline.methods=[gt]", "seed=0",
        f"hydra.sweep.dir={tmp_path / 'multirun'}",
    ]  # fmt: skip
    argv = [sys.executable, "-m", "srl.cli.study", "--figures", "fig4", "--scale", "tiny",
            "--launcher", "basic", "--records", str(records), "--report-dir", str(pages),
            "--", *extra]  # fmt: skip
    first = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert first.returncode == 0, first.stderr[-3000:]
    (result,) = records.joinpath("fig4").rglob("result.json")
    assert json.loads(result.read_text())["method"] == "gt"
    # the plan is fig4's whole sweep (4 tasks x 4 methods x 3 seeds); task=lift is not in it
    assert len(json.loads((records / "fig4" / "plan.json").read_text())["cells"]) == 48
    page = (pages / "fig4" / "report.md").read_text()
    assert "0 of the plan's 48 method runs are recorded, 0 failed, 48 not recorded yet" in page
    assert "Recorded outside the plan (run with settings" in page and ": `task=lift" in page
    claims = (pages / "claims.md").read_text()  # fig3 has no records: said, fig4's read
    assert f"`{records / 'fig3'}`: no records yet; `{records / 'fig4'}`: 1 run" in claims
    again = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "gt: recorded in" in again.stderr + again.stdout


@pytest.mark.parametrize("figure", ["fig5"])
def test_a_figure_without_a_finished_cell_gets_no_report(figure, tmp_path, capsys):
    assert main(["--figures", figure, "--report-only", "--records", str(tmp_path)]) == 0
    assert "no finished cell" in capsys.readouterr().out
