"""``resume=true`` loads checkpoints weights-only: a planted one runs no code, a real one
restores the run."""

from __future__ import annotations

import pickle

import pytest
import torch

from srl.jobs.train import build
from srl.trainers.hooks import Checkpoint
from tests.data.faults import Payload
from tests.trainers.test_trainer import make_cfg


def test_a_planted_checkpoint_is_refused_without_running_it(tmp_path, relabelled_dir):
    marker = tmp_path / "pwned"
    (tmp_path / "checkpoints").mkdir()
    torch.save(
        {"trainer": {"rng": Payload(marker)}, "step": 3}, tmp_path / "checkpoints" / "last.pt"
    )
    with pytest.raises(pickle.UnpicklingError, match=r"last.pt: refusing to load.*weights-only"):
        build(make_cfg(relabelled_dir, "resume=true"), tmp_path)
    assert not marker.exists()


def test_a_real_checkpoint_restores_weights_optimiser_and_rng(tmp_path, relabelled_dir):
    trainer, agent = build(make_cfg(relabelled_dir, "agent=crr_mc"), tmp_path)
    trainer.train()
    saved = {k: v.clone() for k, v in agent.loss.state_dict().items()}
    rng = torch.get_rng_state()

    torch.manual_seed(123)  # a fresh trainer starts elsewhere
    fresh, fresh_agent = build(make_cfg(relabelled_dir, "agent=crr_mc"), tmp_path / "other")
    assert Checkpoint.load(fresh, tmp_path / "checkpoints" / "last.pt") == 12
    for key, value in fresh_agent.loss.state_dict().items():
        assert torch.equal(value, saved[key]), key
    assert torch.equal(torch.get_rng_state(), rng)
    assert (
        fresh.optimizer.state_dict()["state"].keys()
        == trainer.optimizer.state_dict()["state"].keys()
    )
