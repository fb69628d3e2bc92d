"""``MUJOCO_GL`` set to no backend: the console scripts exit 2 saying which values work
(mujoco, imported by TorchRL before any env is built, used to fail with a bare traceback)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _env(backend: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYOPENGL_PLATFORM",)}
    return {**env, "MUJOCO_GL": backend, "PYTHONWARNINGS": "ignore"}


@pytest.mark.parametrize("script", ["srl.cli.train", "srl.cli.demo"])
def test_a_bogus_backend_exits_2_with_the_fix(tmp_path, script):
    args = ["task=lift", "obs=features", "scale=tiny", f"hydra.run.dir={tmp_path}"]
    proc = subprocess.run(
        [sys.executable, "-m", script, *args], env=_env("bogus"), capture_output=True,
        text=True, timeout=300,
    )  # fmt: skip
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out[-3000:]
    assert "MUJOCO_GL='bogus' is not a MuJoCo rendering backend. Set MUJOCO_GL to one of" in out
    assert "Traceback" not in out


def test_worker_processes_refuse_it_too():
    code = (
        "import srl.envs, multiprocessing as mp\n"
        "from srl.envs.gl import check_backend\n"
        "if __name__ == '__main__':\n"
        "    with mp.get_context('spawn').Pool(1) as pool:\n"
        "        try:\n"
        "            pool.apply(check_backend)\n"
        "        except Exception as error:\n"
        "            print(type(error).__name__, error)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], env=_env("bogus"), capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert "RenderingUnavailableError MUJOCO_GL='bogus'" in proc.stdout, proc.stderr[-2000:]
