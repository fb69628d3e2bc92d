"""``srl-generate``: a finished run, and one killed with SIGKILL then resumed, agree byte for byte."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from srl.data import TrajectoryDataset

ARGS = ["task=lift", "obs=features", "scale=tiny", "scale.episodes=8", "generate.shard_steps=300"]


def run(root, *, wait=True, extra=()):
    cmd = [sys.executable, "-m", "srl.cli.generate", *ARGS, *extra, f"data.root={root}"]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    if wait:
        out, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err[-3000:]
        return out
    return proc


def test_sigkill_then_resume_gives_the_same_dataset(tmp_path):
    reference = tmp_path / "reference"
    out = run(reference)
    assert "8 episodes" in out
    full = TrajectoryDataset(reference / "lift-features-tiny-seed0", with_ground_truth=True)
    # The behaviour mix keeps the success fraction inside the default 30-70% band.
    assert 0.3 <= full.manifest.success_fraction <= 0.7
    solved = full.episodes.get("gt_solved").reshape(-1).float()
    assert solved[:4].mean() <= solved[4:].mean()  # later episodes are no worse

    killed = tmp_path / "killed"
    partial = killed / "lift-features-tiny-seed0.partial"
    proc = run(killed, wait=False)
    deadline = time.time() + 300
    while not list(partial.glob("shard_*/COMPLETE")):
        assert proc.poll() is None and time.time() < deadline, "no shard was written"
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the parent and its collector workers
    proc.wait()
    assert not (killed / "lift-features-tiny-seed0").exists()
    written = len(list(partial.glob("shard_*/COMPLETE")))
    assert 0 < written

    out = run(killed)
    resumed = TrajectoryDataset(killed / "lift-features-tiny-seed0", verify_hash=True)
    assert resumed.manifest.content_hash == full.manifest.content_hash
    assert resumed.manifest.steps == full.manifest.steps
    assert not partial.exists()
    # A finished dataset is reused, not regenerated.
    assert "8 episodes" in run(killed)


def test_ray_backend_writes_the_same_dataset(tmp_path):
    """``generate=ray`` (TorchRL's RayCollector on a local Ray) gives the local backend's data.

    In the default suite (about a minute on 2 cores); skipped without the ``ray`` extra.
    """
    pytest.importorskip("ray", reason="the ray extra is not installed (pip install -e .[ray])")
    args = ["scale.episodes=6", "scale.workers=2"]
    local, ray = tmp_path / "local", tmp_path / "ray"
    run(local, extra=args)
    run(ray, extra=[*args, "generate=ray", "+generate.ray.init.num_cpus=2"])
    a = TrajectoryDataset(local / "lift-features-tiny-seed0").manifest
    b = TrajectoryDataset(ray / "lift-features-tiny-seed0", verify_hash=True).manifest
    assert (b.episodes, b.steps, b.content_hash) == (a.episodes, a.steps, a.content_hash)


def test_unknown_backend_fails_before_any_work(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "srl.cli.generate", *ARGS, "generate.backend=slurm",
         f"data.root={tmp_path}"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode != 0
    # Hydra refuses the named option while composing, naming the key and the choices
    assert "Invalid value 'slurm', expected one of [local, ray]" in proc.stderr
    assert "full_key: generate.backend" in proc.stderr
    assert not any(tmp_path.iterdir())
