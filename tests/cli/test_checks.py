"""Output folders that cannot be written stop every console script with exit code 2 and
what to do (before Hydra's traceback); so does a ``data.root`` srl-generate cannot write."""

from __future__ import annotations

from pathlib import Path

import pytest

import srl.cli.generate
import srl.cli.reward
import srl.cli.train
import srl.jobs.paths
from tests.cli.hydra_main import run_main

SCRIPTS = {"srl-train": srl.cli.train.main, "srl-reward": srl.cli.reward.main}
FAST = ["task=lift", "obs=features", "scale=tiny"]


@pytest.mark.parametrize("prog", SCRIPTS)
def test_an_output_dir_under_a_file_is_refused(tmp_path, monkeypatch, capsys, prog):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    run_dir = blocker / "run"
    code = run_main(SCRIPTS[prog], [*FAST, f"hydra.run.dir={run_dir}"], monkeypatch, prog=prog)
    assert code == 2
    err = capsys.readouterr().err
    assert (
        f"{prog}: error: the output folder {run_dir} (hydra.run.dir) cannot be written: "
        f"{blocker} is a file, not a folder. Give hydra.run.dir=<a writable folder>." in err
    )


def test_a_sweep_dir_that_is_a_file_is_refused(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    args = ["-m", *FAST, f"hydra.sweep.dir={blocker}", "seed=0,1"]
    assert run_main(srl.cli.train.main, args, monkeypatch, prog="srl-train") == 2
    assert f"the output folder {blocker} (hydra.sweep.dir) cannot be written" in (
        capsys.readouterr().err
    )


def read_only(monkeypatch, folder: Path) -> None:
    """``folder`` not writable to srl (the tests run as root, who may write anywhere)."""
    real = srl.jobs.paths.os.access
    monkeypatch.setattr(
        srl.jobs.paths.os, "access", lambda p, mode: Path(p) != folder and real(p, mode)
    )


def test_an_output_dir_that_is_not_writable_is_refused(tmp_path, monkeypatch, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    read_only(monkeypatch, locked)
    args = [*FAST, f"hydra.run.dir={locked}"]
    assert run_main(srl.cli.train.main, args, monkeypatch, prog="srl-train") == 2
    assert f"{locked} is not writable. Give hydra.run.dir=<a writable folder>" in (
        capsys.readouterr().err
    )


@pytest.mark.parametrize("kind", ["file", "read-only"])
def test_a_data_root_srl_generate_cannot_write_is_refused(tmp_path, monkeypatch, caplog, kind):
    root = tmp_path / "data"
    if kind == "file":
        root.write_text("")
        problem = f"{root} is a file, not a folder"
    else:
        root.mkdir()
        read_only(monkeypatch, root)
        problem = f"{root} is not writable"
    args = [*FAST, f"data.root={root}", f"hydra.run.dir={tmp_path / 'run'}"]
    assert run_main(srl.cli.generate.main, args, monkeypatch, prog="srl-generate") == 2
    assert (
        f"the dataset folder {root}/lift-features-tiny-seed0 (data.root/data.name) cannot be "
        f"written: {problem}. Give data.root=<a writable folder>." in caplog.text
    )
