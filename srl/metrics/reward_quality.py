"""How well a reward model separates successful from failed steps of the validation set V.

The paper's Sec. 4.4 scores reward models on V's per-step labels to select among them.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Literal, get_args

import torch

from srl.metrics.classification import (
    ArrayLike,
    _check_inputs,
    _check_threshold,
    auc_pr,
    f_score,
    precision,
    recall,
    roc_auc,
)

Metric = Literal["precision", "recall", "f_score", "auc_pr", "roc_auc"]
METRICS: tuple[str, ...] = get_args(Metric)

__all__ = ["METRICS", "Metric", "RewardQuality", "reward_quality", "step_labels"]


@dataclass(frozen=True)
class RewardQuality:
    """A reward model's classification scores on a validation set, all in [0, 1].

    Attributes:
        precision: tp / (tp + fp) at the threshold (0.0 when nothing is predicted positive).
        recall: tp / (tp + fn) at the threshold.
        f_score: F1, the harmonic mean of precision and recall.
        auc_pr: area under the precision-recall curve (average precision).
        roc_auc: area under the ROC curve.
        n_steps: number of validation steps scored.
        n_positive: how many of them are labelled successful.
    """

    precision: float
    recall: float
    f_score: float
    auc_pr: float
    roc_auc: float
    n_steps: int
    n_positive: int

    def __post_init__(self) -> None:
        for name in METRICS:
            value = getattr(self, name)
            if not (isinstance(value, numbers.Real) and 0.0 <= value <= 1.0):
                raise ValueError(f"RewardQuality.{name} must be a number in [0, 1], got {value!r}.")
        if not 1 <= self.n_steps:
            raise ValueError(f"RewardQuality.n_steps must be >= 1, got {self.n_steps}.")
        if not 0 <= self.n_positive <= self.n_steps:
            raise ValueError(
                f"RewardQuality.n_positive must be in [0, n_steps={self.n_steps}], "
                f"got {self.n_positive}."
            )


def reward_quality(
    scores: ArrayLike, labels: ArrayLike, *, threshold: float = 0.5
) -> RewardQuality:
    """Scores per-step rewards against per-step success labels (paper Sec. 4.4).

    Precision, recall and F1 count a step as predicted successful when its reward is
    >= ``threshold``; AUC-PR and ROC-AUC rank the rewards and need no threshold. Each
    matches scikit-learn (see :mod:`srl.metrics.classification`).

    To score a trained reward model, run it under ``torch.no_grad()`` over every step of
    V and concatenate, keeping the labels aligned with the scores step for step. The label
    of a step is the ground-truth success of the state the reward is computed from: the
    relabelled ``("next", "reward")`` of a row is R of its next observation, and the
    dataset's ``gt_success`` *at the root of that row* is the success of the same next
    state (there is no ``("next", "gt_success")``). :func:`step_labels` reads them::

        rows = dataset.episode_rows(v_ids)
        with torch.no_grad():
            scores = RewardRelabel(model).relabel(dataset, rows=rows)  # (n, 1)
        quality = reward_quality(scores, step_labels(dataset, v_ids))

    (only ``srl.metrics`` and the annotation simulator may read the ground truth).

    Args:
        scores: per-step rewards R(s) in [0, 1], 1-D or ``(N, 1)``; pass probabilities,
            e.g. ``torch.sigmoid(logits)``, not logits.
        labels: per-step success, 0/1 or bool, same length.
        threshold: the reward at or above which a step counts as predicted successful.

    Returns:
        The :class:`RewardQuality` of the scores.

    Raises:
        ValueError: on mismatched lengths, empty input, non-binary labels, scores outside
            [0, 1] or not finite, and when the labels hold one class only (ROC-AUC, and the
            comparison between models, are then meaningless).

    Examples:
        >>> q = reward_quality([0.9, 0.8, 0.2, 0.6, 0.1], [1, 0, 1, 1, 0])
        >>> q.precision, q.n_steps, q.n_positive
        (0.6666666666666666, 5, 3)
        >>> q.roc_auc
        0.6666666666666666
    """
    s, y = _check_inputs(scores, labels)
    if not ((s >= 0) & (s <= 1)).all():
        raise ValueError(
            f"scores must be rewards in [0, 1], got values in [{float(s.min())}, "
            f"{float(s.max())}]; pass probabilities (e.g. torch.sigmoid(logits)), not logits."
        )
    _check_threshold(threshold)
    n_positive = int(torch.count_nonzero(y))
    if n_positive in (0, y.shape[0]):
        raise ValueError(
            "reward_quality needs both successful and failed steps: got "
            f"{n_positive} positive and {y.shape[0] - n_positive} negative labels."
        )
    return RewardQuality(
        precision=precision(s, y, threshold=threshold),
        recall=recall(s, y, threshold=threshold),
        f_score=f_score(s, y, threshold=threshold),
        auc_pr=auc_pr(s, y),
        roc_auc=roc_auc(s, y),
        n_steps=int(y.shape[0]),
        n_positive=n_positive,
    )


def step_labels(dataset, episode_ids) -> torch.Tensor:
    """Ground-truth success labels of every step of some episodes, for :func:`reward_quality`.

    Row t's label is the dataset's root ``gt_success`` of that row: the success of the
    state after step t, the state its ``("next", "reward")`` scores.

    Args:
        dataset: a :class:`srl.data.TrajectoryDataset` (reopened with its ground truth).
        episode_ids: the episodes, e.g. V's ids; rows come in
            ``dataset.episode_rows(episode_ids)`` order.

    Returns:
        ``(rows,)`` float 0/1 labels.
    """
    from srl.data import TrajectoryDataset

    truth = TrajectoryDataset(dataset.root, with_ground_truth=True, check_values=False)
    success = torch.as_tensor(truth.storage.get(slice(None)).get("gt_success")).reshape(-1)
    return success[truth.episode_rows(episode_ids)].float()
