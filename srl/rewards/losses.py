"""Reward-classifier losses over named pools of rows (paper eq. 2, 4, 6, 8, 9; ORIL's PU).

Each loss gets ``{pool name: (logits (n,), targets (n,))}`` for one batch and returns
``(loss, logs)``. Every expectation of a paper loss is the mean over its own pool.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch
import torch.nn.functional as F
from torch import Tensor

Batch = Mapping[str, tuple[Tensor, Tensor]]
LossFn = Callable[[Batch], tuple[Tensor, dict]]

__all__ = ["LossFn", "nnpu_loss", "pu_loss", "trail_loss", "weighted_bce"]


def _bce(logits: Tensor, target: float | Tensor) -> Tensor:
    if not isinstance(target, Tensor):
        target = torch.full_like(logits, target)
    return F.binary_cross_entropy_with_logits(logits, target)


def weighted_bce(weights: Mapping[str, float]) -> LossFn:
    """``sum_k w_k E_{pool k}[-r̄ log R - (1 - r̄) log(1 - R)]``: eq. 2, 4, 6, 8 and 9."""

    def loss(batch: Batch) -> tuple[Tensor, dict]:
        terms = {name: _bce(logits, targets) for name, (logits, targets) in batch.items()}
        total = sum(weights[name] * term for name, term in terms.items())
        return total, {f"loss_{name}": term.detach() for name, term in terms.items()}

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
