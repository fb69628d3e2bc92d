"""The synthetic per-step labels r̄ of each method's label scheme (paper eq. 1 and 3).

Pure functions of step indices, so that each scheme can be checked by hand. A row t
(0-based) is the transition into state t + 1, whose reward R scores; the paper's
1-based t counts the same transitions.
"""

from __future__ import annotations

import torch

__all__ = ["T0Error", "flat_labels", "tgr_labels"]


class T0Error(ValueError):
    """t0 leaves no positive (or no negative) label on any demonstration."""


def flat_labels(n: int, value: float) -> torch.Tensor:
    """Eq. 1 (SQIL, ORIL): every row of a set gets the same label, ``(n,)`` float."""
    return torch.full((n,), float(value))


def tgr_labels(t: torch.Tensor, length: torch.Tensor, t0: int, mode: str) -> torch.Tensor:
    """Eq. 3: the time-guided labels of demonstration rows.

    ``mode="step"``: r̄ = 0 for the first ``t0`` rows of every episode (the paper's
    t <= t0) and 1 after, the same t0 for every episode. ``mode="end"``: r̄ = 1 for the
    last ``t0`` rows of every episode and 0 before.

    Departure from the paper: ``mode="end"`` counts t0 back from each episode's end; the
    paper's t0 is a step index shared by every episode (``mode="step"``, the default).

    Args:
        t: ``(rows,)`` step of each row within its episode, in ``[0, length)``.
        length: ``(rows,)`` the length of each row's episode.
        t0: the shared time.
        mode: ``"step"`` or ``"end"``.

    Returns:
        ``(rows,)`` float 0/1 labels.

    Raises:
        T0Error: when t0 is beyond every episode (``step``: t0 >= every length, so no
            row is positive), or leaves no negative row at all (``end``: t0 >= every
            length; ``step``: t0 = 0).

    Examples:
        >>> t = torch.tensor([0, 1, 2, 3, 0, 1])
        >>> n = torch.tensor([4, 4, 4, 4, 2, 2])
        >>> tgr_labels(t, n, 2, "step").tolist()
        [0.0, 0.0, 1.0, 1.0, 0.0, 0.0]
        >>> tgr_labels(t, n, 1, "end").tolist()
        [0.0, 0.0, 0.0, 1.0, 0.0, 1.0]
    """
    if mode == "step":
        labels = t >= t0
    elif mode == "end":
        labels = t >= length - t0
    else:
        raise ValueError(f"t0_mode={mode!r} is not allowed; choose one of: step, end.")
    if not labels.any() and mode == "end":
        raise T0Error("t0=0 with t0_mode=end labels no step positive; choose reward.t0 >= 1.")
    if not labels.any():
        raise T0Error(
            f"t0={t0} (t0_mode={mode}) is beyond every demonstration: the longest has "
            f"{int(length.max()) if len(length) else 0} steps, so no step is labelled "
            "positive. Choose a smaller reward.t0."
        )
    if labels.all():
        raise T0Error(
            f"t0={t0} (t0_mode={mode}) labels every step of every demonstration positive "
            "(the flat labels of oril); choose "
            + ("reward.t0 >= 1." if mode == "step" else "a reward.t0 below the longest episode.")
        )
    return labels.float()
