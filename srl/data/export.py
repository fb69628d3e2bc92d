"""Export a dataset's rows to other offline-RL libraries (d3rlpy), for side-by-side runs."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase


def to_d3rlpy(rows: TensorDictBase, observations: torch.Tensor | np.ndarray):
    """A d3rlpy ``MDPDataset`` of ``rows`` (a dataset's storage, one row per step).

    ``observations`` are what d3rlpy's networks read, one per row (a flat feature vector,
    or CHW images stacked on channels); actions, ``("next", "reward")`` and the episode
    ends (``terminated`` as terminals, ``truncated`` as timeouts) come from ``rows``.
    d3rlpy (a benchmark-only dependency, ``pip install -e ".[bench]"``) is imported here.

    Raises:
        KeyError: ``rows`` has no ``("next", "reward")`` (relabel the dataset first).
        ValueError: ``observations`` does not have one row per step.
    """
    if ("next", "reward") not in rows.keys(include_nested=True):
        raise KeyError("to_d3rlpy needs ('next', 'reward'): relabel the dataset first.")
    if len(observations) != rows.shape[0]:
        raise ValueError(f"to_d3rlpy: {len(observations)} observations for {rows.shape[0]} rows.")
    if isinstance(observations, torch.Tensor):
        observations = observations.numpy()
    import d3rlpy

    def flag(key: str) -> np.ndarray:
        return rows["next", key].reshape(-1).numpy().astype(np.float32)

    return d3rlpy.dataset.MDPDataset(
        observations=observations,
        actions=rows["action"].numpy(),
        rewards=rows["next", "reward"].numpy(),
        terminals=flag("terminated"),
        timeouts=flag("truncated"),
    )
