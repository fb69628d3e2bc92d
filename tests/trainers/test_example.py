"""examples/train_crr.py runs to completion on a tiny relabelled dataset."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "train_crr.py"


def test_train_crr_example_runs(relabelled_dir):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--dataset", str(relabelled_dir), "--steps", "20",
         "--batch", "8", "--eval-episodes", "1"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "step 20: loss_actor" in proc.stdout and "success rate" in proc.stdout
