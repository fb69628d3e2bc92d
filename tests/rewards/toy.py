"""Toy datasets written with the real writer: chosen episode lengths and success steps.

Each state carries its own success in ``features[0]`` (plus noise in the rest), so a
learned reward can recover it and every label can be computed by hand.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from srl.data import ShardWriter

FEATURES_DIM = 4


def toy_episode(length: int, success_from: int | None, seed: int, pixels: bool = False) -> dict:
    """An episode of ``length`` rows whose states ``>= success_from`` (1-based: after row
    ``success_from - 1``) are successes; ``None``: a failure.

    State k (k = 0..length) follows row k - 1; row t's next state is t + 1, so
    ``gt_success[t] = (t + 1 >= success_from)``.
    """
    g = torch.Generator().manual_seed(seed)
    states = torch.arange(length + 1)
    success = (
        torch.zeros(length + 1, dtype=torch.bool)
        if success_from is None
        else states >= success_from
    )
    features = torch.randn(length + 1, FEATURES_DIM, generator=g) * 0.1
    features[:, 0] = success.float()
    obs = {"features": features, "proprio": torch.randn(length + 1, 36, generator=g)}
    if pixels:
        for key in ("pixels_front", "pixels_hand"):
            img = torch.randint(0, 50, (length + 1, 64, 64, 3), dtype=torch.uint8, generator=g)
            img[success] += 150
            obs[key] = img
    rows = TensorDict(
        {
            **{k: v[:-1] for k, v in obs.items()},
            "action": torch.zeros(length, 9), "expert_action": torch.zeros(length, 9),
            "step_count": torch.arange(length),
            "gt_success": success[1:].reshape(length, 1).clone(),
            "next": {"reward": torch.zeros(length, 1), "done": torch.zeros(length, 1, dtype=torch.bool),
                     "terminated": torch.zeros(length, 1, dtype=torch.bool),
                     "truncated": torch.zeros(length, 1, dtype=torch.bool)},
        },
        batch_size=[length],
    )  # fmt: skip
    rows.get(("next", "done"))[-1] = True
    rows.get(("next", "truncated" if success_from is None else "terminated"))[-1] = True
    final = TensorDict({k: v[-1:] for k, v in obs.items()}, batch_size=[1])
    solved = torch.tensor([success_from is not None])
    info = TensorDict({"length": torch.tensor([length]), "gt_solved": solved}, batch_size=[1])
    return {"steps": rows, "final": final, "episodes": info}


def write_toy_dataset(
    dest: Path, episodes: list[tuple[int, int | None]], *, pixels: bool = False
) -> Path:
    """Writes episodes ``(length, success_from)`` in order; returns ``dest``."""
    writer = ShardWriter(dest, shard_steps=10_000)
    for index, (length, success_from) in enumerate(episodes):
        writer.add(index, toy_episode(length, success_from, seed=index, pixels=pixels))
    writer.finalise(task="lift", obs="both" if pixels else "features", generator={"toy": True})
    return dest
