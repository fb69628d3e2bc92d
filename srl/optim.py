"""The optimiser every srl learner uses (the offline trainer and the reward nets)."""

from __future__ import annotations

from collections.abc import Iterable

import torch

__all__ = ["adam"]


def adam(params: Iterable[torch.nn.Parameter], **kwargs) -> torch.optim.Adam:
    """``torch.optim.Adam``, fused into one kernel per step where every parameter is on the
    CPU or a CUDA device (the same update rule; on a CRR net's 32 tensors here a step took
    0.6 ms fused against 1.7-2.6 ms for the per-parameter loop).

    Examples:
        >>> net = torch.nn.Linear(3, 2)
        >>> adam(net.parameters(), lr=1e-3).defaults["fused"]
        True
    """
    params = list(params)
    fused = bool(params) and all(p.device.type in ("cpu", "cuda") for p in params)
    return torch.optim.Adam(params, fused=fused, **kwargs)
