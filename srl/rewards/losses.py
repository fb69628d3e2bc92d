"""Reward-classifier losses over named pools of rows (paper eq. 2, 4, 5-6, 7, 8; ORIL's PU).

:func:`pooled_bce` is the one implementation of the paper's cross-entropy losses: the
trainer calls it on a whole batch, :func:`weighted_bce` on a batch split by pool. The
other losses get ``{pool name: (logits (n,), targets (n,))}`` for one batch and return
``(loss, logs)``. Every expectation of a paper loss is the mean over its own pool.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

Batch = Mapping[str, tuple[Tensor, Tensor]]
LossFn = Callable[[Batch], tuple[Tensor, dict]]

__all__ = [
    "LossFn",
    "nnpu_loss",
    "pooled_bce",
    "pu_loss",
    "row_weights",
    "trail_loss",
    "weighted_bce",
]


def _bce(logits: Tensor, target: float | Tensor) -> Tensor:
    if not isinstance(target, Tensor):
        target = torch.full_like(logits, target)
    return F.binary_cross_entropy_with_logits(logits, target)


def row_weights(weights: Sequence[float], sizes: Sequence[int]) -> Tensor:
    """``(sum(sizes),)``: each of the ``sizes[k]`` rows of pool ``k`` weighs ``weights[k] / sizes[k]``.

    With these weights :func:`pooled_bce` is ``sum_k weights[k] * mean over pool k``.

    Examples:
        >>> row_weights([1.0, 0.5], [2, 1]).tolist()
        [0.5, 0.5, 0.5]
    """
    per_pool = torch.tensor([w / n for w, n in zip(weights, sizes)])
    return torch.repeat_interleave(per_pool, torch.tensor(list(sizes)))


def pooled_bce(logits: Tensor, targets: Tensor, weights: Tensor) -> Tensor:
    """``sum_j weights_j [-r̄_j log R_j - (1 - r̄_j) log(1 - R_j)]``, ``R = sigmoid(logits)``.

    With :func:`row_weights` this is ``sum_k w_k E_{pool k}[...]``, the paper's eq. 2
    (ORIL), 4 (TGR), 5-6 (TGR-i, soft targets r̄ = R^B_(i-1)), 7 (sup-demo) and 8
    (sup-and-flat), each expectation the mean over its own pool. One fused
    cross-entropy over the whole batch: the trainer's default loss.

    Args:
        logits: ``(B,)`` the batch's logits.
        targets: ``(B,)`` its labels r̄ in [0, 1].
        weights: ``(B,)`` each row's weight.
    """
    bce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    return (bce * weights).sum()


def weighted_bce(weights: Mapping[str, float]) -> LossFn:
    """:func:`pooled_bce` as a :data:`LossFn`: ``sum_k w_k E_{pool k}[BCE]``, pool ``k`` weighing ``weights[k]``.

    Eq. 2, 4, 5-6, 7 and 8 on a batch given pool by pool; it logs nothing.
    """

    def loss(batch: Batch) -> tuple[Tensor, dict]:
        names = list(batch)
        logits = torch.cat([batch[name][0] for name in names])
        targets = torch.cat([batch[name][1] for name in names])
        sizes = [len(batch[name][0]) for name in names]
        per_row = row_weights([weights[name] for name in names], sizes).to(logits.device)
        return pooled_bce(logits, targets, per_row), {}

    return loss


def _check_eta(eta: float) -> None:
    if not 0.0 < eta < 1.0:
        raise ValueError(f"the PU class prior eta must lie in (0, 1), got {eta}.")


def pu_loss(eta: float) -> LossFn:
    """Unbiased PU risk (du Plessis et al. 2015) with D_E positive, D_U unlabelled:

    ``eta E_E[-log R] + E_U[-log(1 - R)] - eta E_E[-log(1 - R)]``, class prior ``eta``.
    Pools ``positive`` and ``unlabelled``.
    """
    _check_eta(eta)

    def loss(batch: Batch) -> tuple[Tensor, dict]:
        pos, unl = batch["positive"][0], batch["unlabelled"][0]
        negative_risk = _bce(unl, 0.0) - eta * _bce(pos, 0.0)
        total = eta * _bce(pos, 1.0) + negative_risk
        return total, {"negative_risk": negative_risk.detach()}

    return loss


def nnpu_loss(eta: float, beta: float = 0.0) -> LossFn:
    """Non-negative PU (Kiryo et al. 2017, as PURL and ORIL use it).

    The risk is ``eta E_E[-log R] + max(0, E_U[-log(1 - R)] - eta E_E[-log(1 - R)])``;
    when the negative risk falls below ``-beta`` the step descends ``-negative risk``
    instead, which pushes it back up (Kiryo et al.'s Algorithm 1 with gamma = 1).
    """
    _check_eta(eta)

    def loss(batch: Batch) -> tuple[Tensor, dict]:
        pos, unl = batch["positive"][0], batch["unlabelled"][0]
        negative_risk = _bce(unl, 0.0) - eta * _bce(pos, 0.0)
        if negative_risk.item() < -beta:
            total = -negative_risk
        else:
            total = eta * _bce(pos, 1.0) + negative_risk
        return total, {"negative_risk": negative_risk.detach()}

    return loss


def trail_loss(weight: float) -> LossFn:
    """Eq. 2 plus a TRAIL-style constraint (Zolna et al. 2019) on early frames.

    The first frames of every episode show no task progress, so a reward that separates
    demonstrations' early frames (pool ``early_positive``) from unlabelled early frames
    (``early_unlabelled``) has learned something task-irrelevant. While its accuracy on
    that constraining set exceeds 1/2, the loss subtracts ``weight`` times its
    cross-entropy there (the classifier is pushed to confuse them); at or below 1/2 the
    constraint is inactive, as in TRAIL.
    """

    def loss(batch: Batch) -> tuple[Tensor, dict]:
        flat = _bce(batch["positive"][0], 1.0) + _bce(batch["unlabelled"][0], 0.0)
        early_pos, early_unl = batch["early_positive"][0], batch["early_unlabelled"][0]
        with torch.no_grad():
            correct = (early_pos > 0).float().sum() + (early_unl <= 0).float().sum()
            accuracy = float(correct / (len(early_pos) + len(early_unl)))
        constraint = _bce(early_pos, 1.0) + _bce(early_unl, 0.0)
        total = flat - weight * constraint if accuracy > 0.5 else flat
        return total, {"trail_accuracy": accuracy}

    return loss
