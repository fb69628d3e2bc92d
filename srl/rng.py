"""torch's global generators, as a checkpoint saves and restores them (the offline trainer's
and the reward nets' checkpoints both use it)."""

from __future__ import annotations

import torch

__all__ = ["set_torch_rng_state", "torch_rng_state"]


def torch_rng_state() -> dict:
    """The CPU generator's state and every CUDA device's (none where this process never
    initialised CUDA: asking would start it, and an unused device's state changes nothing).

    Examples:
        >>> state = torch_rng_state()
        >>> expected = torch.rand(2)
        >>> set_torch_rng_state(state)
        >>> torch.equal(torch.rand(2), expected)
        True
    """
    cuda = torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else []
    return {"cpu": torch.get_rng_state(), "cuda": cuda}


def set_torch_rng_state(state: dict) -> None:
    """Restores :func:`torch_rng_state`'s ``state``: the CUDA generators of as many devices
    as it saved and this machine has (a checkpoint without ``"cuda"`` restores the CPU's)."""
    torch.set_rng_state(state["cpu"])
    if torch.cuda.is_available():
        for device, cuda in enumerate(state.get("cuda", [])[: torch.cuda.device_count()]):
            torch.cuda.set_rng_state(cuda, device)
