"""Every script in examples/ runs to completion with tiny settings.

train_reward.py and relabel_buffer.py are run by tests/rewards/test_examples.py, and
train_crr.py by tests/trainers/test_example.py, next to the fixtures they need.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run(script: str, *args, timeout: int = 300) -> str:
    proc = subprocess.run([sys.executable, str(EXAMPLES / script), *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_expert_rollout_example(tmp_path):
    out = tmp_path / "lift.png"
    stdout = run("expert_rollout.py", "--task", "lift", "--out", out)
    assert "lift:" in stdout and "solved: True" in stdout
    assert out.stat().st_size > 1000


def test_python_api_example(tmp_path):
    """generate_dataset -> learn_reward -> train_policy, at tiny scale, into tmp_path."""
    stdout = run(
        "python_api.py", "--root", tmp_path / "data", "--out", tmp_path / "runs", "--steps", 20,
        timeout=600,
    )  # fmt: skip
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["steps"] == 20 and 0.0 <= summary["final_success_rate"] <= 1.0
    assert "tgr: V AUC-PR" in stdout
    train = tmp_path / "runs" / "train"
    assert (train / "final.pt").is_file() and (train / "config.yaml").is_file()


@pytest.mark.slow  # 45-100 s here: generating the tiny dataset is half of it
def test_run_sweep_example(tmp_path):
    """Two methods x two seeds of srl-pipeline at tiny scale, one dataset, then srl-report."""
    stdout = run(
        "run_sweep.py", "--scale", "tiny", "--methods", "sqil,tgr", "--seeds", "0,1",
        "--out", tmp_path, "supervision.probability=1.0", "supervision.validation_fraction=0.2",
        "scale.train_steps=50", "scale.reward_steps=20", timeout=600,
    )  # fmt: skip
    results = sorted((tmp_path / "sweep").rglob("result.json"))
    assert len(results) == 4
    assert {(r["method"], r["seed"]) for r in map(json.loads, map(Path.read_text, results))} == {
        ("sqil", 0), ("sqil", 1), ("tgr", 0), ("tgr", 1),
    }  # fmt: skip
    assert len(list((tmp_path / "data").glob("*/manifest.json"))) == 1  # data.seed=0: one dataset
    table = (tmp_path / "report" / "report.md").read_text()
    for method in ("sqil", "tgr"):
        assert f"| crr | {method} | 2 |" in table, table
    assert "| crr | tgr | 2 |" in stdout
    assert list((tmp_path / "report" / "figures").glob("*.png"))
