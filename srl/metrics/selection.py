"""Reward-model selection by a validation metric, and the metric-vs-return correlation.

Sec. 4.4: pick, per metric, the sweep's best reward model; report Pearson r against return.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch

from srl.metrics.classification import ArrayLike, _as_tensor
from srl.metrics.reward_quality import METRICS, Metric, RewardQuality

__all__ = ["pearson", "select_best"]


def _named_qualities(
    models: Mapping[str, RewardQuality] | Sequence[tuple[str, RewardQuality]],
) -> list[tuple[str, RewardQuality]]:
    items = list(models.items()) if isinstance(models, Mapping) else list(models)
    if not items:
        raise ValueError("select_best got no models to choose from.")
    seen: set[str] = set()
    for item in items:
        if not (isinstance(item, tuple) and len(item) == 2):
            raise TypeError(
                f"select_best takes a mapping name -> RewardQuality or (name, RewardQuality) "
                f"pairs, got an item {item!r}."
            )
        name, quality = item
        if not isinstance(quality, RewardQuality):
            raise TypeError(
                f"select_best: model {name!r} has a {type(quality).__name__}, not a RewardQuality."
            )
        if name in seen:
            raise ValueError(f"select_best: model name {name!r} appears more than once.")
        seen.add(name)
    return items


def select_best(
    models: Mapping[str, RewardQuality] | Sequence[tuple[str, RewardQuality]],
    metric: Metric,
) -> str:
    """Name of the model with the highest ``metric`` on the validation set.

    Ties (equal values, compared exactly) go to the smallest name in string order, so the
    choice does not depend on the order in which a sweep's runs were listed or loaded.

    Args:
        models: name -> :class:`RewardQuality`, or ``(name, RewardQuality)`` pairs with
            unique names, e.g. one per hyperparameter setting of a sweep.
        metric: one of ``"precision"``, ``"recall"``, ``"f_score"``, ``"auc_pr"``,
            ``"roc_auc"``; the paper selects by precision, F-score and AUC-PR.

    Raises:
        ValueError: on an unknown metric, no models, or a repeated name.
        TypeError: on an item that is not a ``(name, RewardQuality)`` pair.

    Examples:
        >>> a = RewardQuality(0.9, 0.2, 0.33, 0.5, 0.7, n_steps=100, n_positive=5)
        >>> b = RewardQuality(0.6, 0.8, 0.69, 0.7, 0.9, n_steps=100, n_positive=5)
        >>> select_best({"tgr_t0=10": a, "tgr_t0=50": b}, "precision")
        'tgr_t0=10'
        >>> select_best({"tgr_t0=10": a, "tgr_t0=50": b}, "auc_pr")
        'tgr_t0=50'
    """
    if metric not in METRICS:
        raise ValueError(f"metric={metric!r} is not allowed; choose one of: {', '.join(METRICS)}.")
    items = _named_qualities(models)
    name, _ = min(items, key=lambda item: (-getattr(item[1], metric), item[0]))
    return name


def pearson(x: ArrayLike, y: ArrayLike) -> float:
    """Pearson correlation coefficient r of paired values, e.g. a metric and policy return.

    ``r = sum (x - mean x)(y - mean y) / sqrt(sum (x - mean x)^2 sum (y - mean y)^2)``,
    as ``numpy.corrcoef(x, y)[0, 1]``, computed in float64 and clipped to [-1, 1].

    Raises:
        ValueError: on lengths that differ, fewer than 2 points, non-finite values, or
            a constant ``x`` or ``y`` (zero variance: r is undefined).

    Examples:
        >>> pearson([0.1, 0.5, 0.9], [10.0, 20.0, 30.0])
        1.0
    """
    xs = _as_tensor(x, "x").to(torch.float64)
    ys = _as_tensor(y, "y").to(torch.float64)
    if xs.shape[0] != ys.shape[0]:
        raise ValueError(f"x and y must have the same length, got {xs.shape[0]} and {ys.shape[0]}.")
    if xs.shape[0] < 2:
        raise ValueError(f"pearson needs at least 2 points, got {xs.shape[0]}.")
    for name, v in (("x", xs), ("y", ys)):
        if not torch.isfinite(v).all():
            raise ValueError(f"{name} must be finite, got NaN or infinite values.")
        # Exact test: the mean of equal floats need not be exactly their value, so
        # checking the centred sum of squares for zero would let rounding noise through.
        if bool(v.min() == v.max()):
            raise ValueError(
                f"pearson is undefined when {name} is constant (zero variance): "
                f"all {v.shape[0]} values equal {float(v[0])}."
            )
    dx, dy = xs - xs.mean(), ys - ys.mean()
    r = (dx * dy).sum() / torch.sqrt((dx * dx).sum() * (dy * dy).sum())
    return float(r.clamp(-1.0, 1.0))
