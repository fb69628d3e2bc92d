"""The checkpointed RNG state holds the CUDA generators too (exact resume on a GPU)."""

from __future__ import annotations

import pytest
import torch

from srl.trainers import RNGState


class FakeCuda:
    """Two CUDA devices' generator states, as torch.cuda keeps them."""

    def __init__(self):
        self.states = [
            torch.tensor([1, 2], dtype=torch.uint8),
            torch.tensor([3], dtype=torch.uint8),
        ]

    def get_rng_state_all(self):
        return [s.clone() for s in self.states]

    def set_rng_state(self, state, device):
        self.states[device] = state.clone()


def test_the_cuda_generators_are_saved_and_restored(monkeypatch):
    fake = FakeCuda()
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "is_initialized", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    monkeypatch.setattr(torch.cuda, "get_rng_state_all", fake.get_rng_state_all)
    monkeypatch.setattr(torch.cuda, "set_rng_state", fake.set_rng_state)
    saved = RNGState().state_dict()
    assert [s.tolist() for s in saved["cuda"]] == [[1, 2], [3]]
    fake.states = [torch.tensor([9], dtype=torch.uint8)] * 2  # training moved them on
    RNGState().load_state_dict(saved)
    assert [s.tolist() for s in fake.states] == [[1, 2], [3]]


def test_a_cpu_checkpoint_loads_anywhere(monkeypatch):
    saved = RNGState().state_dict()
    del saved["cuda"]  # a checkpoint from before the CUDA state was saved
    RNGState().load_state_dict(saved)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_the_real_cuda_generator_resumes():
    saved = RNGState().state_dict()
    expected = torch.rand(3, device="cuda")
    RNGState().load_state_dict(saved)
    assert torch.equal(torch.rand(3, device="cuda"), expected)
