"""Active annotation (ours, issue 20.5): which episodes of D minus V the annotator is shown,
chosen round by round by the disagreement of a small reward ensemble, under a budget.

The annotator answers episode by episode whether it succeeded (:func:`srl.data.annotate.reveal_success`);
successes join D_E, shown failures stay in D_U (labelled 0, like every unlabelled row of
the episode-level methods). The result is ordinary episode-level :class:`Annotations`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import Tensor

from srl.data.annotate import (
    Annotations,
    SupervisionConfig,
    annotate,
    annotate_shown,
    reveal_success,
)
from srl.data.dataset import TrajectoryDataset
from srl.rewards.config import RewardConfig
from srl.rewards.methods import RewardMethod, make_reward_method

log = logging.getLogger(__name__)

__all__ = [
    "ActiveResult",
    "annotate_actively",
    "episode_disagreement",
    "make_annotations",
    "round_sizes",
    "top_episodes",
]

#: Seed offsets: the choice's draws (``annotate`` uses ``seed`` and ``seed + 1``), and the
#: step between the ensemble's models.
_CHOICE_SEED, _MEMBER_SEED = 2, 7919


def round_sizes(episodes: int, rounds: int) -> list[int]:
    """Episodes shown per round: ``episodes`` split as evenly as it goes, the first rounds
    taking one more.

    Examples:
        >>> round_sizes(10, 4)
        [3, 3, 2, 2]
    """
    if not 1 <= rounds <= episodes:
        raise ValueError(f"need 1 <= rounds <= episodes, got rounds={rounds}, episodes={episodes}.")
    base, extra = divmod(episodes, rounds)
    return [base + (r < extra) for r in range(rounds)]


def episode_disagreement(scores: Tensor, lengths: Tensor) -> Tensor:
    """How much an ensemble disagrees on each episode: the largest, over its rows, of the
    standard deviation of R across the models.

    The largest, not the mean: an episode's label is decided by a few states (TGR labels
    the late rows of a success, and a failure differs from a success near its end), while
    most of an episode's rows are early ones every model scores near 0; a mean would rank
    long episodes below short ones for those rows alone.

    Args:
        scores: ``(K, rows)``, R of each of the K >= 2 models on the rows of the episodes,
            one episode after another.
        lengths: ``(n,)`` rows per episode, summing to ``rows``.

    Returns:
        ``(n,)`` float, one per episode.

    Examples:
        >>> scores = torch.tensor([[0.0, 0.0, 1.0, 0.25], [0.0, 0.0, 0.0, 0.25]])
        >>> episode_disagreement(scores, torch.tensor([2, 2])).tolist()
        [0.0, 0.5]
    """
    if scores.ndim != 2 or scores.shape[0] < 2:
        raise ValueError(f"scores must be (K >= 2, rows), got shape {tuple(scores.shape)}.")
    lengths = lengths.reshape(-1).long()
    if int(lengths.sum()) != scores.shape[1] or bool((lengths < 1).any()):
        raise ValueError(
            f"lengths (sum {int(lengths.sum())}) must be positive and sum to the "
            f"{scores.shape[1]} rows of scores."
        )
    std = scores.float().std(dim=0, unbiased=False)  # (K, rows) -> (rows,)
    index = torch.repeat_interleave(torch.arange(len(lengths)), lengths)  # (rows,)
    out = torch.full((len(lengths),), -torch.inf)
    return out.scatter_reduce(0, index, std, reduce="amax")  # (rows,) -> (n,)


def top_episodes(ids: Tensor, disagreement: Tensor, k: int) -> Tensor:
    """The ``k`` episodes of ``ids`` the ensemble disagrees on most, most first; ties go to
    the earlier of ``ids``."""
    order = torch.sort(disagreement, descending=True, stable=True).indices
    return ids[order[:k]]


@dataclass
class ActiveResult:
    """The annotations after the last round, and what each round showed.

    Attributes:
        annotations: episode-level, D_E the shown successes (:func:`annotate_shown`).
        history: per round, ``{"round", "chooser", "shown", "successes", "demos",
            "annotated"}`` (``chooser`` is what chose: ``random`` in round 0 and while D_E
            is empty), plus ``"disagreement"`` (the chosen episodes', in order) where the
            ensemble chose.
    """

    annotations: Annotations
    history: list[dict] = field(default_factory=list)


def _members(base: Annotations, options: SupervisionConfig, device: str, progress: bool):
    config = RewardConfig(
        method=options.member, t0=options.member_t0, regularizer="none",
        steps=options.member_steps, batch_size=options.member_batch,
        eval_every=options.member_steps, patience=0, progress=progress,
    )  # fmt: skip
    # One method per model, kept over the rounds: each keeps its cache of D's inputs.
    return [
        make_reward_method(
            config,
            obs=options.member_obs,
            seed=base.seed + _MEMBER_SEED * (k + 1),
            progress=progress,
            device=device,
        )  # fmt: skip
        for k in range(options.ensemble)
    ]


def _disagreement(members: list[RewardMethod], current: Annotations, ids: Tensor) -> Tensor:
    rows = current.rows(ids)
    scores = torch.stack(
        [m.trainer.score(m.fit(current), current, rows) for m in members]
    )  # (K, rows)
    lengths = current.dataset.episodes.get("length")[ids].reshape(-1)
    return episode_disagreement(scores, lengths)


def annotate_actively(
    base: Annotations,
    *,
    episodes: int,
    rounds: int = 4,
    ensemble: int = 3,
    chooser: str = "disagreement",
    member: str = "tgr",
    member_t0: int = 150,
    member_steps: int = 300,
    member_batch: int = 128,
    member_obs: str = "features",
    device: str = "cpu",
    progress: bool = False,
) -> ActiveResult:
    """Shows the annotator ``episodes`` episodes of ``base``'s D minus V in ``rounds``
    rounds (:func:`round_sizes`), deterministically by ``base.seed``.

    Round 0 shows a random draw. Each later round trains ``ensemble`` models of the
    episode-level method ``member`` (TGR with t0 = ``member_t0``, or ORIL without a
    regulariser; ``member_steps`` steps each, no selection on V: the last state) on the
    annotations so far, differing in their seeds, and shows the episodes not yet shown
    whose :func:`episode_disagreement` is highest. ``chooser="random"`` shows random ones
    instead, drawn from the same stream: the same rounds and counts, the same round 0, so
    the two differ only in the choice. While no success has been shown the ensemble has
    nothing to learn from, and the round is random as well.

    Args:
        base: the draw of D, V and the policy's half (:func:`srl.data.annotate`'s, of any
            supervision: its D_E is not used).
        episodes: the budget, episodes shown. It and ``rounds``, ``ensemble``, ``chooser``,
            ``member``, ``member_t0``, ``member_steps``, ``member_batch`` and ``member_obs``
            are ``supervision``'s (:class:`~srl.data.annotate.SupervisionConfig`).
        device: where the ensemble trains.
        progress: tqdm bars while it trains.

    Returns:
        :class:`ActiveResult`; each round is logged.

    Raises:
        ValueError: an option out of range (naming its ``supervision.`` key), or a budget
            larger than D minus V.
    """
    options = SupervisionConfig(
        kind="active", episodes=episodes, rounds=rounds, ensemble=ensemble, chooser=chooser,
        member=member, member_t0=member_t0, member_steps=member_steps,
        member_batch=member_batch, member_obs=member_obs,
    )  # fmt: skip
    pool = base.reward[~torch.isin(base.reward, base.validation)].sort().values
    if episodes > len(pool):
        raise ValueError(
            f"supervision.episodes={episodes} is more than the {len(pool)} episodes of D "
            "minus V that can be shown."
        )
    g = torch.Generator().manual_seed(base.seed + _CHOICE_SEED)
    members = _members(base, options, device, progress) if chooser == "disagreement" else []
    shown = torch.zeros(0, dtype=torch.int64)
    history, demos = [], 0
    for r, size in enumerate(round_sizes(episodes, rounds)):
        remaining = pool[~torch.isin(pool, shown)]  # sorted
        entry = {"round": r, "chooser": "random"}
        if members and demos:
            disagreement = _disagreement(members, annotate_shown(base, shown, rounds=r), remaining)
            pick = top_episodes(remaining, disagreement, size)
            chosen = disagreement[torch.searchsorted(remaining, pick)]
            entry |= {"chooser": "disagreement", "disagreement": chosen.tolist()}
        else:
            pick = remaining[torch.randperm(len(remaining), generator=g)[:size]]
        successes = int(reveal_success(base, pick).sum())
        shown, demos = torch.cat([shown, pick]), demos + successes
        entry |= {"shown": pick.tolist(), "successes": successes, "annotated": len(shown),
                  "demos": demos}  # fmt: skip
        history.append(entry)
        log.info(
            "active annotation (%s, seed %d), round %d (%s): showed %d episodes, %d "
            "successful; %d of %d shown, D_E %d", chooser, base.seed, r, entry["chooser"],
            len(pick), successes, len(shown), episodes, demos,
        )  # fmt: skip
    annotations = annotate_shown(base, shown, rounds=rounds)
    return ActiveResult(annotations, history)


def make_annotations(
    dataset: TrajectoryDataset | str | Path,
    supervision: SupervisionConfig,
    *,
    seed: int,
    device: str = "cpu",
    progress: bool = False,
) -> ActiveResult:
    """The annotations ``supervision`` asks for on ``dataset``: :func:`srl.data.annotate`'s,
    or with ``kind=active`` :func:`annotate_actively`'s from its draw of D and V (then
    ``history`` says what each round showed; empty otherwise)."""
    base = annotate(dataset, seed=seed, **supervision.kwargs())
    if supervision.kind != "active":
        return ActiveResult(base)
    result = annotate_actively(
        base, **supervision.active_kwargs(), device=device, progress=progress
    )
    log.info("active annotations: %s", result.annotations.summary())
    return result
