"""Every script in examples/ runs to completion with tiny settings."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_expert_rollout_example(tmp_path):
    out = tmp_path / "lift.png"
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "expert_rollout.py"), "--task", "lift", "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "lift:" in proc.stdout and "solved: True" in proc.stdout
    assert out.stat().st_size > 1000
