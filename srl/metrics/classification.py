"""Binary classification metrics of per-step reward scores, in torch, matching scikit-learn.

Precision, recall and F-beta threshold the scores; AUC-PR and ROC-AUC rank them.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
import torch

ArrayLike = torch.Tensor | np.ndarray | Sequence[float]

__all__ = ["ArrayLike", "auc_pr", "f_score", "precision", "recall", "roc_auc"]


def _as_tensor(x: ArrayLike, name: str) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        t = x.detach().cpu()
    else:
        a = np.asarray(x)
        if a.dtype == object or not (
            np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.bool_)
        ):
            raise TypeError(f"{name} must be numeric, got an array of dtype {a.dtype}.")
        t = torch.from_numpy(np.ascontiguousarray(a))
    if t.is_complex():
        raise TypeError(f"{name} must be real, got dtype {t.dtype}.")
    # A reward head's (N, 1) output is accepted; anything else must be 1-D so that a
    # (B, 1) vs (B,) mix-up cannot broadcast into a wrong but plausible number.
    if t.ndim == 2 and t.shape[1] == 1:
        t = t[:, 0]
    if t.ndim != 1:
        raise ValueError(f"{name} must be 1-D (or of shape (N, 1)), got shape {tuple(t.shape)}.")
    return t


def _check_inputs(scores: ArrayLike, labels: ArrayLike) -> tuple[torch.Tensor, torch.Tensor]:
    """Validates and converts to ``(scores float64, labels bool)``, both 1-D on the CPU."""
    s = _as_tensor(scores, "scores")
    y = _as_tensor(labels, "labels")
    if s.shape[0] != y.shape[0]:
        raise ValueError(
            f"scores and labels must have the same length, got {s.shape[0]} and {y.shape[0]}."
        )
    if s.shape[0] == 0:
        raise ValueError("scores and labels are empty; the metrics need at least one step.")
    s = s.to(torch.float64)
    if not torch.isfinite(s).all():
        n_bad = int((~torch.isfinite(s)).sum())
        raise ValueError(f"scores must be finite, got {n_bad} NaN or infinite value(s).")
    if y.dtype != torch.bool:
        yf = y.to(torch.float64)
        not_binary = (yf != 0) & (yf != 1)
        if not_binary.any():
            bad = torch.unique(yf[not_binary])[:5].tolist()
            raise ValueError(f"labels must be binary (0/1 or bool), got values such as {bad}.")
        y = yf == 1
    return s, y


def _check_threshold(threshold: float) -> None:
    if not math.isfinite(threshold):
        raise ValueError(f"threshold must be finite, got {threshold}.")


def _check_zero_division(zero_division: float) -> None:
    if not (zero_division in (0.0, 1.0) or math.isnan(zero_division)):
        raise ValueError(f"zero_division must be 0.0, 1.0 or nan, got {zero_division!r}.")


def _counts(scores: ArrayLike, labels: ArrayLike, threshold: float) -> tuple[float, float, float]:
    """``(tp, fp, fn)`` with a step predicted positive when its score is >= ``threshold``."""
    _check_threshold(threshold)
    s, y = _check_inputs(scores, labels)
    # >= so that the thresholded metrics agree with the points of the precision-recall curve.
    pred = s >= threshold
    tp = float((pred & y).sum())
    fp = float((pred & ~y).sum())
    fn = float((~pred & y).sum())
    return tp, fp, fn


def _divide(numerator: float, denominator: float, zero_division: float) -> float:
    return numerator / denominator if denominator > 0 else float(zero_division)


def precision(
    scores: ArrayLike, labels: ArrayLike, *, threshold: float = 0.5, zero_division: float = 0.0
) -> float:
    """Fraction of the steps predicted positive (score >= ``threshold``) that are positive.

    ``tp / (tp + fp)``, as ``sklearn.metrics.precision_score(labels, scores >= threshold,
    zero_division=zero_division)``.

    Args:
        scores: per-step scores, 1-D (or ``(N, 1)``), finite; rewards R(s) in [0, 1].
        labels: per-step ground truth, 0/1 or bool, same length.
        threshold: a step is predicted positive when its score is >= this.
        zero_division: returned when no step is predicted positive: 0.0 (the default, as
            scikit-learn's ``zero_division=0``), 1.0 or nan. No warning is raised.

    Raises:
        ValueError: on mismatched lengths, empty input, non-binary labels, non-finite
            scores or threshold, or a ``zero_division`` other than 0, 1 or nan.

    Examples:
        >>> precision([0.9, 0.8, 0.2, 0.6], [1, 0, 0, 1])
        0.6666666666666666
    """
    _check_zero_division(zero_division)
    tp, fp, _ = _counts(scores, labels, threshold)
    return _divide(tp, tp + fp, zero_division)


def recall(
    scores: ArrayLike, labels: ArrayLike, *, threshold: float = 0.5, zero_division: float = 0.0
) -> float:
    """Fraction of the positive steps predicted positive (score >= ``threshold``).

    ``tp / (tp + fn)``, as ``sklearn.metrics.recall_score``. ``zero_division`` is returned
    when ``labels`` has no positive; the other arguments are those of :func:`precision`.

    Examples:
        >>> recall([0.9, 0.8, 0.2, 0.6], [1, 0, 1, 1])
        0.6666666666666666
    """
    _check_zero_division(zero_division)
    tp, _, fn = _counts(scores, labels, threshold)
    return _divide(tp, tp + fn, zero_division)


def f_score(
    scores: ArrayLike,
    labels: ArrayLike,
    *,
    beta: float = 1.0,
    threshold: float = 0.5,
    zero_division: float = 0.0,
) -> float:
    """F-beta score: the weighted harmonic mean of precision P and recall R (F1 by default).

    ``F_beta = (1 + beta^2) P R / (beta^2 P + R) = (1 + beta^2) tp / ((1 + beta^2) tp +
    beta^2 fn + fp)``, as ``sklearn.metrics.fbeta_score``: ``beta`` weighs recall ``beta``
    times as much as precision; ``beta=0`` is precision, ``beta=inf`` is recall.
    ``zero_division`` is returned only when there is neither a positive label nor a
    positive prediction (``tp = fp = fn = 0``); when only one of precision and recall is
    undefined the score is 0, as scikit-learn computes it. Other arguments as in
    :func:`precision`.

    Raises:
        ValueError: as :func:`precision`, and for a negative or NaN ``beta``.

    Examples:
        >>> f_score([0.9, 0.8, 0.2, 0.1], [1, 0, 1, 1])  # P = 1/2, R = 1/3
        0.4
        >>> round(f_score([0.9, 0.8, 0.2, 0.1], [1, 0, 1, 1], beta=2.0), 4)
        0.3571
    """
    if not beta >= 0:
        raise ValueError(f"beta must be >= 0, got {beta}.")
    if math.isinf(beta):
        return recall(scores, labels, threshold=threshold, zero_division=zero_division)
    if beta == 0:
        return precision(scores, labels, threshold=threshold, zero_division=zero_division)
    _check_zero_division(zero_division)
    tp, fp, fn = _counts(scores, labels, threshold)
    beta2 = beta * beta
    return _divide((1 + beta2) * tp, (1 + beta2) * tp + beta2 * fn + fp, zero_division)


def _binary_clf_curve(s: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Cumulative ``(fps, tps)`` at each distinct score, from the highest score down.

    Tied scores form one point, as in scikit-learn's ``_binary_clf_curve``; the counts are
    integers held in float64, exact below 2**53 steps.
    """
    order = torch.argsort(s, descending=True, stable=True)
    s, y = s[order], y[order].to(torch.float64)
    # Last index of each group of equal scores: (K,) with K distinct scores.
    ends = torch.cat([torch.nonzero(s[1:] != s[:-1]).flatten(), torch.tensor([s.shape[0] - 1])])
    tps = torch.cumsum(y, 0)[ends]
    fps = (ends + 1).to(torch.float64) - tps
    return fps, tps


def auc_pr(scores: ArrayLike, labels: ArrayLike) -> float:
    """Area under the precision-recall curve, as average precision (step-wise).

    ``AP = sum_k (R_k - R_{k-1}) P_k`` over the distinct scores taken as thresholds, from
    the highest down, with ``R_0 = 0``: exactly ``sklearn.metrics.average_precision_score``
    (no interpolation, no trapezoids; tied scores count as one threshold). With no positive
    label the recall is undefined: like scikit-learn this warns (``UserWarning``) and
    returns 0.0. Arguments as in :func:`precision`; no threshold.

    Examples:
        >>> round(auc_pr([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]), 4)
        0.8333
    """
    s, y = _check_inputs(scores, labels)
    n_pos = float(y.sum())
    if n_pos == 0:
        warnings.warn(
            f"auc_pr: no positive label among {y.shape[0]} steps; average precision is "
            "undefined, returning 0.0 as scikit-learn does.",
            UserWarning,
            stacklevel=2,
        )
        return 0.0
    fps, tps = _binary_clf_curve(s, y)
    # (K,) recall gains times precisions at each threshold; recall = tps / n_pos.
    gains = torch.diff(tps, prepend=torch.zeros(1, dtype=torch.float64))
    return float((gains * tps / (tps + fps)).sum() / n_pos)


def roc_auc(scores: ArrayLike, labels: ArrayLike) -> float:
    """Area under the ROC curve (true-positive rate against false-positive rate).

    Trapezoidal area over the distinct scores taken as thresholds, as
    ``sklearn.metrics.roc_auc_score``: a tie between a positive and a negative counts a
    half, so this is the probability that a random positive step scores above a random
    negative one, ties counting 1/2 (the Mann-Whitney U statistic over ``n_pos n_neg``).

    Raises:
        ValueError: as :func:`precision`, and when ``labels`` holds one class only (the
            area is undefined; current scikit-learn warns and returns nan instead).

    Examples:
        >>> roc_auc([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1])
        0.75
    """
    s, y = _check_inputs(scores, labels)
    n_pos = float(y.sum())
    n_neg = y.shape[0] - n_pos
    if n_pos == 0 or n_neg == 0:
        raise ValueError(
            "roc_auc is undefined with one class only: got "
            f"{int(n_pos)} positive and {int(n_neg)} negative labels."
        )
    fps, tps = _binary_clf_curve(s, y)
    zero = torch.zeros(1, dtype=torch.float64)
    # Twice the trapezoids in counts (exact integers), divided once at the end.
    area2 = (torch.diff(fps, prepend=zero) * (tps + torch.cat([zero, tps[:-1]]))).sum()
    return float(area2 / (2 * n_pos * n_neg))
