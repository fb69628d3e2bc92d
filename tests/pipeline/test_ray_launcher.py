"""A two-job sweep of srl-pipeline through hydra-ray-launcher on a local Ray instance (the
``ray`` extra; skipped without it)."""

from __future__ import annotations

import importlib.util

import pytest

from tests.pipeline.test_multirun import check_sweep, multirun


@pytest.mark.slow
def test_a_ray_launcher_multirun_over_seeds(data_root, tmp_path):
    if importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None:
        pytest.skip("hydra-ray-launcher is not installed (pip install -e .[ray])")
    sweep = tmp_path / "sweep"
    proc = multirun(
        data_root, sweep, "hydra/launcher=ray_local", "agent=bc", "seed=0,4", "data.seed=0"
    )
    # seeds 0 and 4, as in the submitit test (seeds 1-3 leave a failed episode alone in V)
    check_sweep(sweep, [("bc", "bc", 0), ("bc", "bc", 4)])
    assert "Ray Launcher is launching 2 jobs" in proc.stdout + proc.stderr
