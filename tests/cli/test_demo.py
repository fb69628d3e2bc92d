"""``srl-demo``, as ``make run`` calls it: a success line, a camera strip and a JSON."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
from PIL import Image


def test_demo_reports_success_and_writes_the_camera_strip(tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "srl.cli.demo", "task=lift", "scale=tiny", "demo.frames=4",
         f"hydra.run.dir={run_dir}"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "expert on lift (noise 0.0): solved 1/1 = 100%" in proc.stdout
    result = json.loads((run_dir / "demo.json").read_text())
    assert result["episodes"] == 1 and result["solved"] == 1
    strip = np.asarray(Image.open(run_dir / "cameras.png"))
    assert strip.shape == (2 * 64 * 3, 4 * 64 * 3, 3)  # front over hand, 4 frames, zoom 3
    assert strip.std() > 5


def test_demo_rejects_a_bad_task_before_running(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "srl.cli.demo", "task.name=stack", f"hydra.run.dir={tmp_path}"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2  # refused with the key and its options, no traceback
    assert "task.name='stack' is not allowed" in proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
