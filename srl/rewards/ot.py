"""Optimal-transport reward labelling (OTR, Luo et al. 2023), ours in this package: rewards
from the optimal coupling between each logged episode and the demonstrations, no reward net.

For an episode with observations x_0 .. x_{T-1} and a demonstration y_0 .. y_{S-1} (both
standardised rows of :data:`OT_INPUT_KEYS`: the features, or a frozen pixel encoder's
embedding of the cameras, with proprio), the cost is C_tj = 1 - cos(x_t, y_j); the entropic OT plan P
between the uniform weights of the two (POT's Sinkhorn, ``ot.sinkhorn``; log-domain where the
plain one underflows) moves
each step's mass 1/T onto the demonstration, and step t's transport cost is
c_t = T * sum_j C_tj P_tj (in [0, 2]). Its reward is R_t = exp(-beta * c_t), in (0, 1]:
OTR's squashing ``alpha * exp(beta * r)`` with alpha = 1 so that R reads like the learned
rewards' probabilities. Each episode takes the demonstration whose rewards sum highest
(OTR's choice among several); a demonstration is never compared with itself (leave one
out), so D_E's own steps are not rewarded for matching themselves.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import ot
import torch
from tensordict import TensorDictBase
from torch import Tensor

from srl.data import TrajectoryDataset
from srl.envs.layout import FEATURES_KEY, PIXEL_EMBEDDING_KEY, PROPRIO_KEY
from srl.rewards.models import RewardModel
from srl.rewards.pools import RowCache

__all__ = ["OT_INPUT_KEYS", "StepLookupReward", "ot_rewards", "ot_rows", "transport_rewards"]

#: The next-state keys OT compares, by ``reward.ot_input``, as the ``features`` and the
#: ``embedding`` policies read them: ``embedding`` is a frozen pixel encoder's, from the
#: dataset's cache (:class:`~srl.data.embeddings.EmbeddedDataset`).
OT_INPUT_KEYS: dict[str, tuple[str, ...]] = {
    "features": (FEATURES_KEY, PROPRIO_KEY),
    "embedding": (PIXEL_EMBEDDING_KEY, PROPRIO_KEY),
}


def ot_rows(dataset: TrajectoryDataset, ot_input: str) -> np.ndarray:
    """Every row's next observation as OT compares it: ``cat`` of ``OT_INPUT_KEYS[ot_input]``,
    each column standardised over the dataset, ``(rows, dim)`` float32.

    Raises:
        ValueError: ``dataset`` does not carry those keys, naming what to do: for
            ``embedding``, a dataset opened without an embedding cache; for ``features``,
            one generated without features.
    """
    keys = OT_INPUT_KEYS[ot_input]
    missing = [key for key in keys if key not in dataset.storage.obs_keys]
    if missing and ot_input == "embedding":
        raise ValueError(
            f"reward.ot_input=embedding compares each row's {PIXEL_EMBEDDING_KEY} and "
            f"{PROPRIO_KEY}, but {dataset.root} is opened without a frozen encoder's "
            "embeddings: give srl-reward obs.encoder (an srl-reward run's reward_model.pt with "
            "obs.reward=pixels, or an srl-encoder run's encoder.pt), or in Python fit on "
            "annotations whose dataset is srl.data.embeddings.EmbeddedDataset "
            "(srl.jobs.embeddings.embedding_cache computes its cache)."
        )
    if missing:
        raise ValueError(
            f"reward.ot_input={ot_input} compares each row's {' and '.join(keys)}, but "
            f"{dataset.root} has no {', '.join(missing)} (it was generated with "
            f"obs={dataset.manifest.obs}); use a dataset generated with obs=features or "
            "obs=both, or reward.ot_input=embedding with obs.encoder."
        )
    rows = torch.arange(len(dataset))
    cache = RowCache(dataset, rows, keys, preload_bytes=1 << 40)
    x = torch.cat([t.float().reshape(len(rows), -1) for t in cache.get(rows)], dim=1)
    return ((x - x.mean(0)) / (x.std(0) + 1e-6)).numpy()


def transport_rewards(
    episode: np.ndarray, demo: np.ndarray, *, reg: float, beta: float
) -> np.ndarray:
    """R_t of one episode's rows against one demonstration's (both ``(steps, dim)``)."""
    cost = ot.dist(episode, demo, metric="cosine")
    cost = np.clip(np.nan_to_num(cost, nan=1.0), 0.0, 2.0)  # a zero row has no direction
    a = np.full(len(episode), 1.0 / len(episode))
    b = np.full(len(demo), 1.0 / len(demo))
    # unconverged plans still meet the marginals closely enough to rank steps: no warning.
    # Plain Sinkhorn is ~40x faster than the log-domain one, which takes over only where
    # exp(-cost / reg) underflows (a small ot_reg) and the plain plan is not finite.
    plan = ot.sinkhorn(a, b, cost, reg, numItermax=1000, warn=False)
    if not np.all(np.isfinite(plan)) or plan.sum() < 0.5:
        plan = ot.sinkhorn(a, b, cost, reg, method="sinkhorn_log", numItermax=1000, warn=False)
    per_step = len(episode) * (cost * plan).sum(axis=1)
    return np.exp(-beta * per_step)


def ot_rewards(
    rows: np.ndarray,
    starts: Sequence[int],
    lengths: Sequence[int],
    demos: Sequence[int],
    *,
    reg: float = 0.05,
    beta: float = 5.0,
) -> np.ndarray:
    """Every row's OT reward: each episode against each demonstration in ``demos`` but
    itself, keeping the demonstration whose rewards sum highest.

    Args:
        rows: the dataset's observation rows, ``(rows, dim)``, standardised.
        starts, lengths: each episode's first row and length.
        demos: the episode ids of the demonstrations (D_E, or a subset of it).

    Raises:
        ValueError: no demonstration, or only one, which is then compared with nothing
            but itself: OT needs another episode to transport onto.
    """
    demos = [int(d) for d in demos]
    if not demos:
        raise ValueError("ot: D_E is empty; OT rewards need at least one demonstration.")
    out = np.zeros(len(rows), dtype=np.float32)
    for episode, (start, length) in enumerate(zip(starts, lengths)):
        others = [d for d in demos if d != episode]
        if not others:
            raise ValueError(
                f"ot: episode {episode} is the only demonstration; it cannot be compared with "
                "itself. OT rewards need at least two demonstrations: raise supervision.budget."
            )
        x = rows[start : start + length]
        best = max(
            (transport_rewards(x, rows[starts[d] : starts[d] + lengths[d]], reg=reg, beta=beta)
             for d in others),
            key=lambda r: float(r.sum()),
        )  # fmt: skip
        out[start : start + length] = best
    return out


class StepLookupReward(RewardModel):
    """A reward per stored row, looked up by the row's ``episode`` and ``step_count``
    (OT labelling's rewards: computed once for the dataset, so, like SQIL's lookup, it
    applies to the dataset it was made on).

    Args:
        episodes, rows: the dataset's episode and row counts (the tables' sizes; their
            values are this module's buffers, saved with it).
    """

    kind = "step_lookup"

    def __init__(self, episodes: int, rows: int) -> None:
        super().__init__()
        self.register_buffer("starts", torch.zeros(int(episodes), dtype=torch.long))
        self.register_buffer("lengths", torch.zeros(int(episodes), dtype=torch.long))
        self.register_buffer("values", torch.zeros(int(rows)))

    @classmethod
    def from_table(cls, starts: Tensor, lengths: Tensor, values: Tensor) -> StepLookupReward:
        model = cls(len(starts), len(values))
        model.starts.copy_(starts)
        model.lengths.copy_(lengths)
        model.values.copy_(values)
        return model

    @property
    def input_specs(self):
        return {"episode": ((), None), "step_count": ((), None)}

    def reward(self, td: TensorDictBase) -> Tensor:
        episode = td.get("episode").long()
        step = td.get("step_count").long()
        starts, lengths = self.starts.to(episode.device), self.lengths.to(episode.device)
        if bool(((episode < 0) | (episode >= len(starts))).any()) or bool(
            ((step < 0) | (step >= lengths[episode.clamp(0, len(starts) - 1)])).any()
        ):
            raise ValueError(
                "StepLookupReward: a row's episode or step_count is outside the dataset its "
                f"table was made on ({len(starts)} episodes); it rewards that dataset's rows only."
            )
        return self.values.to(episode.device)[starts[episode] + step].unsqueeze(-1)

    def config(self) -> dict:
        return {"episodes": len(self.starts), "rows": len(self.values)}
