"""``srl-train --info defaults`` prints each line once (dm_control's absl used to give the
root logger a second handler while srl imported it)."""

from __future__ import annotations

import os
import subprocess
import sys


def test_info_defaults_prints_each_line_once():
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONWARNINGS": "ignore"}
    proc = subprocess.run(
        [sys.executable, "-m", "srl.cli.train", "--info", "defaults"], env=env,
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    both = proc.stdout + proc.stderr
    assert both.count("Defaults List") == 1, both[:2000]
    assert both.count("| train/schema") == 1
