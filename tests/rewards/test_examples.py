"""examples/train_reward.py and examples/relabel_buffer.py run to completion on tiny data."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from srl.rewards import NetReward, RewardRelabel
from tests.rewards.conftest import SEED

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(script, *args):
    proc = subprocess.run([sys.executable, str(EXAMPLES / script), *map(str, args)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_train_reward_example(toy_dir, tmp_path):
    out = run("train_reward.py", "--dataset", toy_dir, "--t0", 3, "--steps", 60, "--batch-size", 30,
              "--eval-every", 30, "--probability", 1.0, "--reward-fraction", 1.0,
              "--validation-fraction", 0.0625, "--seed", SEED, "--out", tmp_path / "m.pt")  # fmt: skip
    assert "D_E=7 episodes" in out and "step    60" in out and "best V AUC-PR" in out
    assert isinstance(RewardRelabel.load(tmp_path / "m.pt").model, NetReward)


def test_relabel_buffer_example(tmp_path):
    model = NetReward("features", features_dim=5)
    RewardRelabel(model).save(tmp_path / "m.pt")
    out = run(
        "relabel_buffer.py", "--model", tmp_path / "m.pt", "--transitions", 300, "--threshold", 0.5
    )
    assert "('next', 'features'): float32 (..., 5)" in out
    assert "whole storage: 300 rewards, stored == returned: True" in out


def test_relabel_buffer_example_on_an_env():
    out = run("relabel_buffer.py", "--transitions", 100, "--env-task", "lift")
    assert "the model reads: ('next', 'features'): float32 (..., 22)" in out
    assert "env lift: 50 steps, model reward mean" in out


def test_train_reward_example_names_an_empty_unlabelled_set(tmp_path):
    from tests.rewards.toy import write_toy_dataset

    solved = write_toy_dataset(tmp_path / "solved", [(8, 5), (12, 9)] * 4)  # no failure: D_U empty
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "train_reward.py"), "--dataset", str(solved), "--t0", "3",
         "--steps", "10", "--probability", "1.0", "--reward-fraction", "1.0",
         "--validation-fraction", "0.125", "--out", str(tmp_path / "m.pt")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert f"train_reward.py: D_U empty in {solved}; try --reward-fraction or --probability" in (
        proc.stderr
    )
