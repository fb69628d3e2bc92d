"""A tiny real lift dataset (features) shared by the pipeline tests, and their overrides."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

import srl.config  # noqa: F401  (registers the schemas and the run-name resolvers)

torch.set_num_threads(1)

CONF = Path(__file__).resolve().parents[2] / "conf"


def tiny(data_root: Path) -> list[str]:
    """scale=tiny with 12 episodes, all of D annotated (D_E gets every success outside V)."""
    return [
        "scale=tiny", "scale.episodes=12", f"data.root={data_root}", "reward=tgr_i",
        "supervision.probability=1.0", "supervision.reward_fraction=1.0",
        "supervision.validation_fraction=0.1", "reward.t0=3", "reward.progress=false",
        "train.progress=false", "train.steps=60", "train.checkpoint_every=30",
    ]  # fmt: skip


def make(overrides, config_name: str = "pipeline"):
    if GlobalHydra.instance().is_initialized():  # inside a module's initialize context
        return compose(config_name, overrides=list(overrides))
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name, overrides=list(overrides))


@pytest.fixture(scope="session")
def data_root(tmp_path_factory) -> Path:
    """``<tmp>/data/lift-features-tiny-seed0``: generated once through the pipeline's stage."""
    from srl.pipeline import run_pipeline

    root = tmp_path_factory.mktemp("pipeline") / "data"
    overrides = tiny(root) + ["pipeline.stages=[generate]"]
    run_pipeline(make(overrides), root.parent / "generate-job", overrides=overrides)
    return root


@pytest.fixture
def package_copies(tmp_path) -> tuple[Path, Path]:
    """Two copies of srl's package folder in different places, for the source hashes."""
    from srl.pipeline.cache import PACKAGE_DIR

    copies = (tmp_path / "a" / "srl", tmp_path / "b" / "srl")
    for copy in copies:
        shutil.copytree(PACKAGE_DIR, copy, ignore=shutil.ignore_patterns("__pycache__"))
    return copies
