"""After a SIGKILL, ``srl-train ... resume=true`` ends with the weights of an uninterrupted run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

WORKER = Path(__file__).with_name("resume_worker.py")
STEPS, EVERY, KILL_AT = 120, 25, 62


def srl_train(run_dir: Path, dataset: Path, *extra: str, kill_at: int = 0) -> int:
    overrides = [
        "task=lift", "obs=features", "scale=tiny", f"train.dataset={dataset}",
        f"train.steps={STEPS}", f"train.checkpoint_every={EVERY}", "train.batch=16",
        "train.eval_episodes=1", "train.progress=false", "train.logger=csv",
        "task.max_steps=10", "agent.model.hidden_dims=[16,16]", "agent.target_update=hard",
        "agent.hard_interval=7", f"hydra.run.dir={run_dir}", *extra,
    ]  # fmt: skip
    env = {**os.environ, "SRL_TEST_KILL_AT": str(kill_at), "PYTHONWARNINGS": "ignore"}
    return subprocess.run(
        [sys.executable, str(WORKER), *overrides], env=env, capture_output=True, text=True
    ).returncode


CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda", marks=CUDA)])
def test_sigkill_then_resume_gives_the_uninterrupted_weights(tmp_path, relabelled_dir, device):
    """On the CPU here; on a GPU machine ``pytest tests/trainers/test_resume.py`` also runs
    it with ``device=cuda`` (the GPU check of issue 18)."""
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    assert srl_train(straight, relabelled_dir, f"device={device}") == 0

    code = srl_train(killed, relabelled_dir, f"device={device}", kill_at=KILL_AT)
    assert code == -9  # SIGKILL, mid-run
    assert not (killed / "final.pt").exists()
    saved = torch.load(killed / "checkpoints" / "last.pt", weights_only=False, map_location="cpu")
    assert saved["step"] == (KILL_AT // EVERY) * EVERY  # the last checkpoint before the kill

    assert srl_train(killed, relabelled_dir, f"device={device}", "resume=true") == 0
    expected = torch.load(straight / "final.pt", map_location="cpu")
    got = torch.load(killed / "final.pt", map_location="cpu")
    assert expected.keys() == got.keys()
    for key in expected:
        assert torch.equal(expected[key], got[key]), key
    # and the run really trained: the weights moved from the resumed checkpoint's
    moved = saved["trainer"]["loss_module"]
    assert any(not torch.equal(moved[k], got[k]) for k in got if k.startswith("actor"))
