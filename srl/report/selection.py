"""Choosing reward models without rollouts: how well each signal ranks the final success rate.

Per task, Spearman's rank correlation between a run's selection signal (its reward model's
AUC-PR and F-score on V, the ope stage's FQE estimate of its policy) and its success rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from scipy import stats

from srl.report.results import RunResult, distinct_policies

__all__ = [
    "RankCorrelation",
    "rank_correlations",
    "selection_lines",
    "selection_signals",
    "spearman",
]

#: The V metrics ranked beside FQE, and how the table names them.
V_SIGNALS = {"auc_pr": "AUC-PR on V", "f_score": "F-score on V"}


@dataclass(frozen=True)
class RankCorrelation:
    """Spearman's ρ of one signal against the final success rate over one task's runs.

    Attributes:
        task: the task.
        signal: ``auc_pr``, ``f_score`` or ``fqe (<ope signal>)``.
        rho: ρ, or ``None`` where it is undefined (fewer than 3 runs, or a constant column).
        n: the runs (distinct policies) it is computed over.
    """

    task: str
    signal: str
    rho: float | None
    n: int


def spearman(x: Sequence[float], y: Sequence[float]) -> float | None:
    """Spearman's rank correlation (``scipy.stats.spearmanr``, ties at their mean rank);
    ``None`` for fewer than 3 pairs or a constant sequence.

    Examples:
        >>> spearman([0.1, 0.5, 0.3], [1.0, 9.0, 4.0])
        1.0
        >>> spearman([0.1, 0.5, 0.3], [9.0, 1.0, 4.0])
        -1.0
        >>> spearman([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]) is None
        True
    """
    if len(x) != len(y):
        raise ValueError(f"spearman needs pairs, got {len(x)} and {len(y)} values.")
    if len(x) < 3 or len(set(x)) == 1 or len(set(y)) == 1:
        return None
    rho = float(stats.spearmanr(x, y).statistic)
    return None if math.isnan(rho) else rho


def selection_signals(run: RunResult) -> dict[str, float]:
    """What could pick ``run``'s reward model without a rollout: its V metrics and, with an
    ope stage, the FQE estimate (named by the reward FQE was fitted on)."""
    out = {k: run.reward_quality[k] for k in V_SIGNALS if run.reward_quality}
    if run.ope is not None:
        out[f"fqe ({run.ope['signal']})"] = run.ope["fqe"]
    return out


def rank_correlations(runs: Sequence[RunResult]) -> list[RankCorrelation]:
    """Per task and signal, ρ against ``final["success_rate"]``.

    The runs are those with a learned reward model and an FQE estimate (GT and BC learn no
    reward model; a run without ``ope`` has nothing to compare), each policy once
    (:func:`~srl.report.results.distinct_policies`), so every signal of a task is ranked
    over the same runs. ``[]`` when no run carries ``ope``.
    """
    scored = [r for r in distinct_policies(runs) if r.ope is not None and r.reward_quality]
    out = []
    for task in sorted({r.task for r in scored}):
        mine = [r for r in scored if r.task == task]
        signals = [
            *V_SIGNALS,
            *sorted({s for r in mine for s in selection_signals(r)} - set(V_SIGNALS)),
        ]
        for signal in signals:
            pairs = [(selection_signals(r)[signal], r.final["success_rate"]) for r in mine
                     if signal in selection_signals(r)]  # fmt: skip
            rho = spearman([p[0] for p in pairs], [p[1] for p in pairs])
            out.append(RankCorrelation(task, signal, rho, len(pairs)))
    return out


def selection_lines(runs: Sequence[RunResult]) -> list[str]:
    """The report's section text: the table of :func:`rank_correlations` (``[]``: none)."""
    correlations = rank_correlations(runs)
    if not correlations:
        return []
    signals = list(dict.fromkeys(c.signal for c in correlations))
    tasks = list(dict.fromkeys(c.task for c in correlations))
    cells = {(c.task, c.signal): c for c in correlations}
    lines = [
        "Spearman's rank correlation per task between each signal that could pick a reward "
        "model without running the robot and the policy's final success rate: the reward "
        "model's AUC-PR and F-score on V, and the ope stage's FQE estimate of the policy "
        "(`pipeline.ope`, docs/ope.md; in brackets the reward it was fitted on). Over the "
        "runs with a learned reward model and an FQE estimate, each policy once; undefined "
        "below 3 runs or for a constant column. The signal with the highest ρ on tasks like "
        "a new one is the one to select by there.",
        "",
        "| task | " + " | ".join(V_SIGNALS.get(s, s.replace("fqe", "FQE")) for s in signals) + " |",
        "| --- | " + " | ".join("---" for _ in signals) + " |",
    ]
    for task in tasks:
        row = []
        for signal in signals:
            c = cells.get((task, signal))
            if c is None:
                row.append("–")
            else:
                value = "undefined" if c.rho is None else f"ρ = {c.rho:.2f}"
                row.append(f"{value} (n={c.n})")
        lines.append(f"| {task} | " + " | ".join(row) + " |")
    return lines
