"""Multiruns of srl-pipeline: one method per job, a result.json in each job, and the sweep's
report once every job is done; with the basic, joblib and submitit_local launchers."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from srl.report import load_result
from tests.pipeline.conftest import tiny

ROOT = Path(__file__).resolve().parents[2]


def multirun(data_root: Path, sweep: Path, *extra: str, reward: str = "tgr_i", timeout: int = 900):
    args = [a if a != "reward=tgr_i" else f"reward={reward}" for a in tiny(data_root)]
    cmd = [
        sys.executable,
        "-m",
        "srl.cli.pipeline",
        "-m",
        *args,
        f"hydra.sweep.dir={sweep}",
        *extra,
    ]
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc


def job_dir(sweep: Path, method: str, agent: str, seed: int = 0) -> Path:
    # tiny()'s overrides beyond the groups are too long for a folder name: a hash names them
    (found,) = sweep.glob(
        f"task=lift,obs=features,method={method},agent={agent},supervision=episode,budget=8,"
        f"scale=tiny,seed={seed},overrides=*"
    )
    return found


def check_sweep(sweep: Path, jobs: list[tuple[str, str, int]]) -> None:
    for method, agent, seed in jobs:
        result = load_result(job_dir(sweep, method, agent, seed) / method / "result.json")
        assert (result.method, result.agent, result.seed) == (method, agent, seed)
    report = (sweep / "report.md").read_text()  # the SweepReport callback, over every job
    for method, agent, _ in jobs:
        assert (
            f"| {agent} | {'**' + method + '** (ref.)' if method in ('gt', 'bc') else method} |"
            in report
        )


def test_a_multirun_over_methods_with_the_bc_baseline(data_root, tmp_path):
    sweep = tmp_path / "sweep"
    multirun(data_root, sweep, "pipeline.methods=[sqil],[bc]")
    check_sweep(sweep, [("sqil", "crr_mc", 0), ("bc", "bc", 0)])


@pytest.mark.slow
def test_a_joblib_multirun_generates_one_shared_dataset(tmp_path):
    if importlib.util.find_spec("hydra_plugins.hydra_joblib_launcher") is None:
        pytest.skip("hydra-joblib-launcher is not installed")
    sweep = tmp_path / "sweep"
    # two parallel jobs, one dataset: the second waits for the first's generation (a lock)
    multirun(tmp_path / "data", sweep, "hydra/launcher=parallel", reward="gt,sqil")
    check_sweep(sweep, [("gt", "crr_mc", 0), ("sqil", "crr_mc", 0)])
    assert len(list((tmp_path / "data").iterdir())) == 2  # the dataset and its lock file
    logs = [(job_dir(sweep, m, "crr_mc") / "pipeline.log").read_text() for m in ("gt", "sqil")]
    assert sum("ready (" in log for log in logs) == 1  # one job generated it
    assert sum("cached (same generator configuration)" in log for log in logs) == 1


@pytest.mark.slow
def test_a_submitit_local_multirun_over_seeds(data_root, tmp_path):
    if importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is None:
        pytest.skip("hydra-submitit-launcher is not installed")
    sweep = tmp_path / "sweep"
    multirun(
        data_root, sweep, "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=20",
        "agent=bc", "seed=0,4", "data.seed=0",
    )  # fmt: skip
    # seeds 0 and 4 (seeds 1-3 put a failed episode alone into this dataset's tiny V)
    check_sweep(sweep, [("bc", "bc", 0), ("bc", "bc", 4)])
