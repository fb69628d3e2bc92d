"""``make bench`` from a fresh clone: the bench extra installs d3rlpy, and crr_updates
makes its own small lift dataset when there is none."""

from __future__ import annotations

import importlib.util
import json
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_make_bench_installs_the_bench_extra():
    proc = subprocess.run(
        ["make", "-n", "bench"], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert 'pip install -q -e ".[bench]"' in proc.stdout


def load_crr_updates(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))  # its `from common import ...`
    spec = importlib.util.spec_from_file_location(
        "crr_updates", ROOT / "benchmarks" / "crr_updates.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow  # a benchmark's set-up (make bench runs the benchmarks themselves)
def test_crr_updates_generates_a_lift_dataset_when_none_exists(tmp_path, monkeypatch, capsys):
    bench = load_crr_updates(monkeypatch)
    monkeypatch.chdir(tmp_path)  # a fresh clone: no data/, no runs/
    monkeypatch.setattr(bench, "GENERATED_EPISODES", 4)
    path, generated = bench.features_dataset()
    assert generated and (tmp_path / path / "manifest.json").is_file()
    assert "no lift features dataset" in capsys.readouterr().out
    manifest = json.loads((tmp_path / path / "manifest.json").read_text())
    assert (
        manifest["task"] == "lift" and manifest["obs"] == "features" and manifest["episodes"] == 4
    )
    assert bench.features_dataset() == (path, False)  # reused next time
