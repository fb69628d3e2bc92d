"""The paper's five claims (its Sec. 4 list), tested per task on a study's runs.

Each claim becomes one comparison of final success rates (or, for the fifth, a
correlation), and each task's cell says whether it **holds**, **fails** or is **within
noise** at the 95% level, with the numbers:

1. *Offline RL with learnt reward functions outperforms BC and RL with memorised rewards*:
   the best of ORIL, TGR and TGR-i (the highest mean; the choice favours the claim, and the
   cell names it) against BC on D_E and against SQIL; it holds when it beats both, fails
   when either beats it.
2. *Using unlabelled data is advantageous for reward learning*: sup-and-flat against
   sup-demo, the same D_0 with and without D_U (eq. 8 against eq. 7).
3. *TGR-i is among the top performing episode-level methods*: TGR-i against the best of
   SQIL, ORIL and TGR.
4. *TGR-i with enough demonstrations matches sup-and-flat*: TGR-i against sup-and-flat.
5. *Supervised metrics guide reward model selection*: Pearson r between the reward
   model's AUC-PR on V and the policy's final return over the task's learned-reward runs.

Directional claims (1, 2, 5) hold when the 95% interval of the difference (Welch's, over
seeds) or of r lies above 0, fail when below, and are within noise otherwise. Claims 3
and 4 say "as good as": they hold when the difference's interval lies above
-:data:`MATCH_MARGIN` (TGR-i at most that far below), fail when it lies below 0 and reaches
past it, and are within noise otherwise. A comparison with fewer than two seeds on a side
has no interval: "too few seeds". A method with no run: "not run". The claims read the 1x
budget's runs of the study's RL agent and BC, with the learned rewards of one relabelling
(R, or ``[R >= threshold]``: :func:`claim_runs`); claims 1 and 3 read the episode-level runs
only (:func:`episode_level`), so a table over Figs. 3 and 4 together compares with BC on D_E.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

from scipy import stats

from srl.report.results import (
    FIXED_REWARD_METHODS,
    RunResult,
    distinct_policies,
    one_relabelling,
)
from srl.report.stats import mean_ci

__all__ = [
    "CLAIMS",
    "CLAIM_PICK",
    "MATCH_MARGIN",
    "ClaimCell",
    "claim_cells",
    "claim_runs",
    "claims_table",
    "claims_markdown",
    "context_table",
    "episode_level",
]

#: How far below (in success rate) TGR-i may be and still be "among the top" or "match".
MATCH_MARGIN = 0.10

#: The paper's Sec. 4 claims, in its order.
CLAIMS = (
    "Offline RL with learnt rewards outperforms BC and memorised rewards (SQIL)",
    "Unlabelled data helps reward learning (sup-and-flat over sup-demo)",
    "TGR-i is among the top episode-level methods",
    "TGR-i matches sup-and-flat",
    "Reward metrics guide model selection (AUC-PR on V against return)",
)
LEARNED = ("oril", "tgr", "tgr_i")


@dataclass(frozen=True)
class ClaimCell:
    """One claim on one task: ``verdict`` (holds, fails, within noise, too few seeds, not
    run) and ``text``, the numbers behind it."""

    claim: int
    task: str
    verdict: str
    text: str


def _success(runs: Sequence[RunResult], task: str, method: str) -> list[float]:
    return [r.final["success_rate"] for r in runs if r.task == task and r.method == method]


def _mean(values: Sequence[float]) -> float:
    return math.fsum(values) / len(values)


def _difference(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float] | None:
    """Mean of ``a`` minus mean of ``b`` with its 95% Welch interval (``None``: a side has
    fewer than two values)."""
    if len(a) < 2 or len(b) < 2:
        return None
    diff = _mean(a) - _mean(b)
    if max(a) == min(a) and max(b) == min(b):  # no spread on either side: no noise to see
        return diff, diff, diff
    ci = stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
    return diff, float(ci.low), float(ci.high)


def _pts(diff: tuple[float, float, float]) -> str:
    d, lo, hi = (100 * x for x in diff)
    return f"{d:+.0f} pts [{lo:+.0f}, {hi:+.0f}]"


def _directional(lo: float, hi: float) -> str:
    return "holds" if lo > 0 else ("fails" if hi < 0 else "within noise")


def _as_good(lo: float, hi: float) -> str:
    if lo >= -MATCH_MARGIN:
        return "holds"
    return "fails" if hi < 0 else "within noise"


def _pair(runs, task, claim, a: str, b: str, rule) -> ClaimCell:
    sa, sb = _success(runs, task, a), _success(runs, task, b)
    missing = [m for m, s in ((a, sa), (b, sb)) if not s]
    if missing:
        return ClaimCell(claim, task, "not run", f"no {', '.join(missing)} run")
    diff = _difference(sa, sb)
    label = f"{a} − {b}"
    if diff is None:
        d = 100 * (_mean(sa) - _mean(sb))
        return ClaimCell(
            claim, task, "too few seeds", f"{label}: {d:+.0f} pts (n={len(sa)}, {len(sb)})"
        )
    return ClaimCell(claim, task, rule(diff[1], diff[2]), f"{label}: {_pts(diff)}")


def _best(runs, task, methods: Sequence[str]) -> str | None:
    ran = [(m, _success(runs, task, m)) for m in methods]
    ran = [(m, s) for m, s in ran if s]
    return max(ran, key=lambda item: _mean(item[1]))[0] if ran else None


def _claim1(runs, task) -> ClaimCell:
    best = _best(runs, task, LEARNED)
    if best is None:
        return ClaimCell(1, task, "not run", "no oril, tgr or tgr_i run")
    cells = [_pair(runs, task, 1, best, ref, _directional) for ref in ("bc", "sqil")]
    verdicts = {c.verdict for c in cells}
    for bad in ("not run", "too few seeds", "fails", "within noise"):
        if bad in verdicts:
            verdict = bad
            break
    else:
        verdict = "holds"
    return ClaimCell(1, task, verdict, "; ".join(c.text for c in cells))


def _claim3(runs, task) -> ClaimCell:
    best = _best(runs, task, ("sqil", "oril", "tgr"))
    if best is None:
        return ClaimCell(3, task, "not run", "no sqil, oril or tgr run")
    return _pair(runs, task, 3, "tgr_i", best, _as_good)


def _claim5(runs, task, metric: str = "auc_pr") -> ClaimCell:
    pts = [
        (r.reward_quality[metric], r.final["return"])
        for r in distinct_policies(runs)
        if r.task == task and r.reward_quality is not None and r.method not in FIXED_REWARD_METHODS
    ]
    if len(pts) < 4:
        return ClaimCell(5, task, "too few seeds", f"{len(pts)} learned-reward runs (4 needed)")
    x, y = zip(*pts, strict=True)
    if len(set(x)) == 1 or len(set(y)) == 1:
        return ClaimCell(5, task, "within noise", f"{len(pts)} runs, one value on an axis: no r")
    result = stats.pearsonr(x, y)
    ci = result.confidence_interval(0.95)
    r, lo, hi = float(result.statistic), float(ci.low), float(ci.high)
    return ClaimCell(
        5, task, _directional(lo, hi), f"r = {r:+.2f} [{lo:+.2f}, {hi:+.2f}] over {len(pts)} runs"
    )


#: Under model selection, the claims compare each method's reward model picked by this
#: metric (the paper's headline metric); runs without selection count as they are.
CLAIM_PICK = "auc_pr"


def claim_runs(
    runs: Sequence[RunResult], agent: str | None = None, relabel: str | None = None
) -> list[RunResult]:
    """The runs the claims read: budget 1x, BC's and those of one RL ``agent`` (default the
    most common among the runs that are not BC's: the study's, not a side comparison's),
    of one relabelling of the learned rewards (:func:`~srl.report.results.one_relabelling`:
    ``relabel``, default the most common), and of a selection's picks those by
    :data:`CLAIM_PICK`."""
    runs = [r for r in runs if r.budget == 1 and r.selected_by in (None, CLAIM_PICK)]
    if agent is None:
        agents = Counter(r.agent for r in runs if r.method != "bc")
        agent = agents.most_common(1)[0][0] if agents else None
    return one_relabelling([r for r in runs if r.agent in (agent, "bc")], relabel)


def episode_level(runs: Sequence[RunResult]) -> list[RunResult]:
    """The runs of the episode-level claims (1 and 3, the paper's Fig. 3): those with
    episode supervision, so that BC is BC on D_E where a study's runs also hold Fig. 4's
    timestep-level cells, whose BC reads other annotations."""
    return [r for r in runs if r.supervision == "episode"]


def claim_cells(
    runs: Sequence[RunResult], agent: str | None = None, relabel: str | None = None
) -> list[ClaimCell]:
    """Every claim on every task of :func:`claim_runs` (final success rates and returns)."""
    runs = claim_runs(runs, agent, relabel)
    episode = episode_level(runs)
    cells = []
    for task in sorted({r.task for r in runs}):
        cells += [
            _claim1(episode, task),
            _pair(runs, task, 2, "sup_and_flat", "sup_demo", _directional),
            _claim3(episode, task),
            _pair(runs, task, 4, "tgr_i", "sup_and_flat", _as_good),
            _claim5(runs, task),
        ]
    return cells


def claims_markdown(
    runs: Sequence[RunResult], agent: str | None = None, relabel: str | None = None
) -> str:
    """The claims table of the runs' :func:`claim_cells` (:func:`claims_table`)."""
    return claims_table(claim_cells(runs, agent, relabel))


def claims_table(cells: Sequence[ClaimCell]) -> str:
    """The claims table: a row per claim, a column per task, each cell its verdict and
    numbers (differences of final success in points with their 95% interval)."""
    tasks = sorted({c.task for c in cells})
    lines = [
        "| claim | " + " | ".join(tasks) + " |",
        "| --- | " + " | ".join("---" for _ in tasks) + " |",
    ]
    for i, claim in enumerate(CLAIMS, start=1):
        row = {c.task: c for c in cells if c.claim == i}
        lines.append(
            f"| {i}. {claim} | "
            + " | ".join(f"**{row[t].verdict}**: {row[t].text}" for t in tasks)
            + " |"
        )
    return "\n".join(lines) + "\n"


def _rate(values: Sequence[float]) -> str:
    """``"24% ± 15 (n=3)"``: a mean success rate and its 95% half-width in points."""
    if not values:
        return "not run"
    ci = mean_ci(values)
    if ci.n == 1:
        return f"{ci.mean:.0%} (n=1)"
    return f"{ci.mean:.0%} ± {100 * ci.half_width:.0f} (n={ci.n})"


def context_table(runs: Sequence[RunResult]) -> str:
    """What bounds the claims on each task of :func:`claim_runs`' ``runs``: the agent's
    success with the true reward (GT: the learner's ceiling on that data), BC on D_E and
    SQIL (the references of claim 1), and each learned reward's success beside its mean
    V AUC-PR (the reward's quality). A claim within noise where GT itself is low says more
    about the learner than about the rewards; one that fails where AUC-PR is high, more
    about how the policy uses the reward than about the reward."""
    episode = episode_level(runs)
    learned = [*LEARNED, "sup_demo", "sup_and_flat"]
    lines = [
        "| task | GT | BC on D_E | SQIL | learned rewards: success (V AUC-PR) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for task in sorted({r.task for r in runs}):
        parts = []
        for method in learned:
            ran = [r for r in runs if r.task == task and r.method == method]
            if not ran:
                continue
            aucs = [r.reward_quality["auc_pr"] for r in ran
                    if r.reward_quality and "auc_pr" in r.reward_quality]  # fmt: skip
            auc = f"{sum(aucs) / len(aucs):.2f}" if aucs else "-"
            parts.append(f"{method} {_rate([r.final['success_rate'] for r in ran])} ({auc})")
        lines.append(
            f"| {task} | {_rate(_success(runs, task, 'gt'))} | "
            f"{_rate(_success(episode, task, 'bc'))} | {_rate(_success(runs, task, 'sqil'))} | "
            + ("; ".join(parts) or "none run")
            + " |"
        )
    return "\n".join(lines) + "\n"
