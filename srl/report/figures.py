"""The paper's figures from a set of runs, as PNGs: one subplot per task in each.

Curves per method with GT and BC as dashed references (Figs. 3-4), reward metric against
final return with Pearson r (Fig. 5), TGR-i's validation score over iterations (Fig. 6)
and final return against the annotation budget (the supplementary budget study). Drawn
on matplotlib's object API (``Figure``, Agg), so no pyplot state or GUI backend is touched.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib import ticker
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from srl.metrics import pearson
from srl.report.results import (
    FIXED_REWARD_METHODS,
    METHODS,
    REFERENCE_METHODS,
    RunResult,
    distinct_policies,
    one_relabelling,
)
from srl.report.stats import mean_ci

__all__ = [
    "METHOD_COLORS",
    "METHOD_LABELS",
    "budget_figures",
    "correlations",
    "curve_figures",
    "iteration_figure",
    "mean_band",
    "metric_return_figure",
    "reference_runs",
]

METHOD_LABELS: dict[str, str] = {
    "gt": "GT",
    "bc": "BC",
    "sqil": "SQIL",
    "oril": "ORIL",
    "tgr": "TGR",
    "tgr_i": "TGR-i",
    "sup_demo": "sup-demo",
    "sup_and_flat": "sup-and-flat",
    "constant": "constant R=1",
    "gt_demos": "GT on D_E",
    "oril_i": "ORIL-i",
    "ot": "OT",
    "tgr_and_sup": "TGR-and-sup",
}
# One colour per method in every figure; the references are black and grey as in the paper.
METHOD_COLORS: dict[str, str] = {
    "gt": "#000000",
    "bc": "#7f7f7f",
    "sqil": "#ff7f0e",
    "oril": "#2ca02c",
    "tgr": "#9467bd",
    "tgr_i": "#d62728",
    "sup_demo": "#8c564b",
    "sup_and_flat": "#1f77b4",
    "constant": "#bcbd22",
    "gt_demos": "#17becf",
    "oril_i": "#98df8a",
    "ot": "#e377c2",
    "tgr_and_sup": "#aec7e8",
}
# The agent a method is trained with unless an experiment swaps it (the D4PG comparison):
# the presets' crr_mc (conf/experiment/).
DEFAULT_AGENT: dict[str, str] = {m: ("bc" if m == "bc" else "crr_mc") for m in METHODS}
METRIC_LABELS: dict[str, str] = {
    "auc_pr": "AUC-PR",
    "precision": "precision",
    "recall": "recall",
    "f_score": "F-score",
    "roc_auc": "ROC-AUC",
}
CURVE_VALUES: dict[str, str] = {"return": "return", "success_rate": "success rate"}
SUBPLOT_SIZE = (4.4, 3.3)  # inches per task panel
DPI = 130
# Set-up fields that split curve figures into separate files when they vary across runs.
PANEL_KEYS: tuple[str, ...] = (
    "supervision", "budget", "obs_policy", "obs_reward", "scale", "selected_by",
)  # fmt: skip


#: The marker of a curve whose learned reward was thresholded (``TGR [R>=0.5]``): the same
#: method's R curve has its colour and line.
RELABEL_MARKER = "^"


def _label(method: str, agent: str, relabel: str = "R") -> str:
    """``TGR``, ``TGR (crr)`` off the method's default agent, ``TGR [R>=0.5]`` when the
    relabelling thresholded R (:attr:`~srl.report.results.RunResult.relabel`)."""
    name = METHOD_LABELS.get(method, method)
    name = name if agent == DEFAULT_AGENT.get(method) else f"{name} ({agent})"
    return name if relabel == "R" else f"{name} {relabel}"


def _grid(n_panels: int, extra_height: float = 0.0) -> tuple[Figure, list[Axes]]:
    ncols = 2 if n_panels == 4 else min(n_panels, 3)
    nrows = math.ceil(n_panels / ncols)
    fig = Figure(
        # one panel gets extra width so that the two-line title and legend fit
        figsize=(
            max(SUBPLOT_SIZE[0] * ncols, 6.4),
            SUBPLOT_SIZE[1] * nrows + extra_height + (1.0 if ncols == 1 else 0.0),
        ),
        layout="constrained",
    )
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel().tolist()
    for ax in axes[n_panels:]:
        ax.set_visible(False)
    return fig, axes[:n_panels]


def mean_band(
    series: Sequence[Sequence[tuple[float, float]]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean and 95% t-interval across runs at every x any run has: (x, mean, low, high).

    Where only one run has a point, low and high are NaN (no band is drawn there). Runs
    evaluated at different steps are averaged over whichever runs have each step.
    """
    by_x: dict[float, list[float]] = defaultdict(list)
    for points in series:
        for x, y in points:
            by_x[x].append(y)
    xs = sorted(by_x)
    mean, low, high = [], [], []
    for x in xs:
        ci = mean_ci(by_x[x])
        mean.append(ci.mean)
        low.append(math.nan if ci.low is None else ci.low)
        high.append(math.nan if ci.high is None else ci.high)
    return np.array(xs, float), np.array(mean), np.array(low), np.array(high)


def _draw_mean(
    ax: Axes,
    series,
    *,
    color: str,
    label: str,
    linestyle: str,
    lw: float,
    bounds: tuple[float, float] | None = None,
    band_alpha: float = 0.22,
    marker: str | None = None,
) -> None:
    x, mean, low, high = mean_band(series)
    if bounds is not None:
        # a t-interval of a bounded score can leave its range; the figure keeps to it
        low, high = np.clip(low, *bounds), np.clip(high, *bounds)
    ax.plot(
        x,
        mean,
        color=color,
        linestyle=linestyle,
        linewidth=lw,
        label=label,
        marker=marker or ("o" if len(x) == 1 else None),
        markersize=5,
    )
    if np.isfinite(low).any():
        alpha = band_alpha / 2 if linestyle == "--" else band_alpha
        ax.fill_between(x, low, high, color=color, alpha=alpha, linewidth=0)


def _legend_columns(widths: Sequence[float], available: float) -> int:
    """The most columns whose widths (inches, estimated per entry) fit ``available``.

    matplotlib splits a legend's entries into columns in order, the first ``n % ncol``
    columns one longer (``np.array_split``); a column is as wide as its widest entry.
    """
    for ncol in range(len(widths), 1, -1):
        columns = np.array_split(np.asarray(widths, float), ncol)
        if sum(c.max() for c in columns if c.size) <= 0.95 * available:
            return ncol
    return 1


def _shared_legend(fig: Figure, axes: Sequence[Axes]) -> None:
    handles: dict[str, object] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    if handles:
        labels = list(handles)
        ncol = _legend_columns([0.075 * len(label) + 0.75 for label in labels], fig.get_figwidth())
        fig.legend(
            list(handles.values()),
            labels,
            loc="outside lower center",
            ncol=ncol,
            frameon=False,
        )


def _panel_sets(runs: Sequence[RunResult]) -> tuple[dict[tuple, list[RunResult]], list[str]]:
    """Runs by curve figure: panel keys that vary across runs split figures apart."""
    learned = [r for r in runs if r.method not in REFERENCE_METHODS] or list(runs)
    varying = [k for k in PANEL_KEYS if len({getattr(r, k) for r in learned}) > 1]
    keys = ("supervision", "budget") + tuple(
        k for k in varying if k not in ("supervision", "budget")
    )
    sets: dict[tuple, list[RunResult]] = defaultdict(list)
    # A method without a reward model to choose (constant, gt_demos) is drawn in every
    # selection metric's figure of its set-up, not in a figure of its own.
    splits = "selected_by" in keys
    unselected: list[RunResult] = []
    for run in learned:
        if splits and run.selected_by is None:
            unselected.append(run)
        else:
            sets[tuple(getattr(run, k) for k in keys)].append(run)
    at = keys.index("selected_by") if unselected else None
    for run in unselected:
        own = tuple(getattr(run, k) for k in keys)
        same = [v for v in sets if v[:at] + v[at + 1 :] == own[:at] + own[at + 1 :]]
        for values in same or [own]:
            sets[values].append(run)
    return dict(sorted(sets.items(), key=lambda kv: tuple(map(str, kv[0])))), list(keys)


def reference_runs(
    runs: Sequence[RunResult], panel: dict[str, object], task: str
) -> list[RunResult]:
    """GT and BC runs for one panel: those of its exact set-up.

    GT does not depend on the labels' kind or budget, so where the panel's set-up has no
    GT run, the task's GT runs of one other set-up (the one with the most runs, same
    obs_policy and scale) stand in. BC learns from D_E, so it is only drawn exactly.
    Neither has a reward model to select: a panel's ``selected_by`` does not apply to them.
    """
    panel = {k: v for k, v in panel.items() if k != "selected_by"}
    chosen = []
    for method in REFERENCE_METHODS:
        mine = [r for r in runs if r.method == method and r.task == task]
        exact = [r for r in mine if all(getattr(r, k) == v for k, v in panel.items())]
        if exact or method != "gt":
            chosen += exact
            continue
        setups: dict[tuple, list[RunResult]] = defaultdict(list)
        for r in mine:
            if r.obs_policy == panel.get("obs_policy", r.obs_policy) and r.scale == panel.get(
                "scale", r.scale
            ):
                setups[(r.supervision, r.budget, r.obs_reward, r.agent)].append(r)
        by_agent: dict[str, tuple] = {}
        for setup in sorted(setups, key=lambda k: (-len(setups[k]), tuple(map(str, k)))):
            by_agent.setdefault(setup[3], setup)
        for setup in by_agent.values():
            chosen += setups[setup]
    return chosen


def _suptitle(fig: Figure, note: str | None, text: str) -> None:
    """The figure's title, with ``note`` (e.g. "SYNTHETIC DATA") as a first line."""
    fig.suptitle(f"[{note}]\n{text}" if note else text)


def _finish(fig: Figure, axes: Sequence[Axes], note: str | None, text: str, path: Path) -> Path:
    """Title (:func:`_suptitle`), the shared legend, and the PNG at ``path``."""
    _suptitle(fig, note, text)
    _shared_legend(fig, axes)
    fig.savefig(path, dpi=DPI)
    return path


def _seed_text(counts: Sequence[int]) -> str:
    lo, hi = min(counts), max(counts)
    return f"{hi} seed{'s' if hi != 1 else ''}" if lo == hi else f"{lo}-{hi} seeds"


def _panel_title(panel: dict[str, object]) -> str:
    parts = [f"{panel['supervision']}-level labels", f"budget {panel['budget']}x"]
    parts += [f"{k} {panel[k]}" for k in panel if k not in ("supervision", "budget", "selected_by")]
    title = ", ".join(parts)
    if panel.get("selected_by"):  # a line of its own: the title must fit one panel's width
        metric = panel["selected_by"]
        title += f"\neach reward model the best on V by {METRIC_LABELS.get(metric, metric)}"
    return title


def _panel_slug(panel: dict[str, object]) -> str:
    parts = [str(panel["supervision"]), f"b{panel['budget']}"]
    parts += [f"{k}-{panel[k]}" for k in panel if k not in ("supervision", "budget")]
    return "_".join(parts)


def curve_figures(
    runs: Sequence[RunResult], out_dir: Path, *, value: str = "return", note: str | None = None
) -> list[Path]:
    """Training curves of ``value`` ("return" or "success_rate"), one PNG per set-up.

    One subplot per task; per (method, agent), the mean over seeds at each evaluation
    step with a shaded 95% t-interval; GT and BC dashed. Returns the written paths.
    """
    if value not in CURVE_VALUES:
        raise ValueError(f"value must be one of {list(CURVE_VALUES)}, got {value!r}.")
    runs = [r for r in runs if r.evaluations]
    if not runs:
        return []
    sets, keys = _panel_sets(runs)
    written = []
    for values, learned in sets.items():
        panel = dict(zip(keys, values))
        tasks = sorted({r.task for r in learned})
        fig, axes = _grid(len(tasks), extra_height=0.6)
        for ax, task in zip(axes, tasks):
            mine = [r for r in learned if r.task == task and r.method not in REFERENCE_METHODS]
            groups: dict[tuple[str, str, str], list[RunResult]] = defaultdict(list)
            for run in mine + reference_runs(runs, panel, task):
                groups[(run.method, run.agent, run.relabel)].append(run)
            for (method, agent, relabel), members in sorted(
                groups.items(), key=lambda kv: (METHODS.index(kv[0][0]), *kv[0][1:])
            ):
                reference = method in REFERENCE_METHODS
                nondefault = agent != DEFAULT_AGENT.get(method)
                _draw_mean(
                    ax,
                    [[(e["step"], e[value]) for e in r.evaluations] for r in members],
                    color=METHOD_COLORS.get(method, "#17becf"),
                    label=_label(method, agent, relabel),
                    marker=RELABEL_MARKER if relabel != "R" else None,
                    linestyle=":" if nondefault else ("--" if reference else "-"),
                    lw=1.6 if reference else 2.0,
                    bounds=(0.0, 1.0) if value == "success_rate" else None,
                )
            ax.set_title(f"{task} ({_seed_text([len(g) for g in groups.values()])})")
            ax.set_xlabel("training step")
            ax.set_ylabel(CURVE_VALUES[value])
            ax.xaxis.set_major_locator(ticker.MaxNLocator(nbins=5, steps=[1, 2, 5, 10]))
            ax.xaxis.set_major_formatter(ticker.EngFormatter(sep=""))
            if value == "success_rate":
                ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
        path = _finish(
            fig,
            axes,
            note,
            f"Policy {CURVE_VALUES[value]} during training: {_panel_title(panel)}\n"
            "mean over seeds, shaded: 95% CI, dashed: GT and BC references",
            out_dir / f"curves_{value}_{_panel_slug(panel)}.png",
        )
        written.append(path)
    return written


def _scored(runs: Sequence[RunResult], metric: str) -> list[RunResult]:
    """The runs of a learned reward with its score, one per policy (a model picked by
    several metrics trained one policy, which counts once)."""
    return [
        r
        for r in distinct_policies(one_relabelling(runs))  # one protocol's policies
        if r.reward_quality is not None and metric in r.reward_quality
        and r.method not in FIXED_REWARD_METHODS
    ]  # fmt: skip


def correlations(
    runs: Sequence[RunResult], *, metric: str = "auc_pr"
) -> dict[str, tuple[float | None, int]]:
    """Per task, Pearson r between the reward ``metric`` and final return, and the run count.

    r is None where it is undefined (fewer than two runs, or a constant metric or return).
    """
    out: dict[str, tuple[float | None, int]] = {}
    scored = _scored(runs, metric)
    for task in sorted({r.task for r in scored}):
        mine = [r for r in scored if r.task == task]
        try:
            r_value = pearson(
                [r.reward_quality[metric] for r in mine], [r.final["return"] for r in mine]
            )
        except ValueError:
            r_value = None
        out[task] = (r_value, len(mine))
    return out


def metric_return_figure(
    runs: Sequence[RunResult], out_dir: Path, *, metric: str = "auc_pr", note: str | None = None
) -> Path | None:
    """Reward-model ``metric`` on V against final policy return, one point per run (Fig. 5).

    One subplot per task, points coloured by method, a least-squares line and Pearson r
    over all of the task's points. None when no run has reward-quality scores.
    """
    scored = _scored(runs, metric)
    if not scored:
        return None
    r_values = correlations(runs, metric=metric)
    tasks = sorted(r_values)
    fig, axes = _grid(len(tasks), extra_height=0.6)
    for ax, task in zip(axes, tasks):
        mine = [r for r in scored if r.task == task]
        for method in sorted({r.method for r in mine}, key=METHODS.index):
            pts = [r for r in mine if r.method == method]
            ax.scatter(
                [r.reward_quality[metric] for r in pts],
                [r.final["return"] for r in pts],
                color=METHOD_COLORS.get(method, "#17becf"),
                label=METHOD_LABELS.get(method, method),
                s=36,
                alpha=0.85,
                edgecolors="white",
                linewidths=0.5,
                zorder=3,
            )
        x = np.array([r.reward_quality[metric] for r in mine])
        y = np.array([r.final["return"] for r in mine])
        r_value = r_values[task][0]
        if r_value is None:
            ax.set_title(f"{task}: r undefined (n={len(mine)})")
        else:
            slope, intercept = np.polyfit(x, y, 1)
            xs = np.linspace(x.min(), x.max(), 2)
            ax.plot(
                xs,
                slope * xs + intercept,
                color="#444444",
                linewidth=1.2,
                linestyle="-.",
                label="least-squares fit",
                zorder=2,
            )
            ax.set_title(f"{task}: Pearson r = {r_value:.2f} (n={len(mine)} runs)")
        ax.set_xlabel(f"reward model {METRIC_LABELS.get(metric, metric)} on V")
        ax.set_ylabel("final policy return")
        ax.grid(alpha=0.3)
    path = _finish(
        fig,
        axes,
        note,
        f"Reward-model {METRIC_LABELS.get(metric, metric)} on V against final policy return\n"
        "one point per run; dash-dot: least-squares fit over the task's runs",
        out_dir / f"metric_vs_return_{metric}.png",
    )
    return path


def iteration_figure(
    runs: Sequence[RunResult], out_dir: Path, *, metric: str = "auc_pr", note: str | None = None
) -> Path | None:
    """TGR-i's (and ORIL-i's) validation ``metric`` over refinement iterations (cf. Fig. 6).

    One subplot per task; per set-up (method, budget, supervision, obs), the mean over seeds with
    a shaded 95% t-interval and each seed as a thin line. Falls back to AUC-PR (always
    present) when an iteration lacks ``metric``. None when no run has iterations.
    """
    iterated = [r for r in runs if r.reward_iterations]
    if not iterated:
        return None
    if not all(metric in it for r in iterated for it in r.reward_iterations):
        metric = "auc_pr"
    keys = [k for k in ("method", *PANEL_KEYS) if len({getattr(r, k) for r in iterated}) > 1]
    tasks = sorted({r.task for r in iterated})
    fig, axes = _grid(len(tasks), extra_height=0.6)
    palette = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf"]
    setups = sorted(
        {tuple(getattr(r, k) for k in keys) for r in iterated}, key=lambda t: tuple(map(str, t))
    )
    for ax, task in zip(axes, tasks):
        for i, setup in enumerate(setups):
            members = [
                r
                for r in iterated
                if r.task == task and tuple(getattr(r, k) for k in keys) == setup
            ]
            if not members:
                continue
            color = palette[i % len(palette)]
            series = [
                sorted((it["iteration"], it[metric]) for it in r.reward_iterations) for r in members
            ]
            for points in series:
                ax.plot(*zip(*points), color=color, linewidth=0.7, alpha=0.35)
            label = ", ".join(
                f"budget {v}x"
                if k == "budget"
                else (METHOD_LABELS.get(v, v) if k == "method" else f"{k} {v}")
                for k, v in zip(keys, setup)
            ) or METHOD_LABELS.get(iterated[0].method, iterated[0].method)
            _draw_mean(
                ax,
                series,
                bounds=(0.0, 1.0),
                color=color,
                label=f"{label} (mean, n={len(members)})",
                linestyle="-",
                lw=2.0,
                band_alpha=0.22 if len(setups) <= 2 else 0.1,
            )
        ax.set_title(task)
        ax.set_xlabel("refinement iteration")
        ax.set_ylabel(f"{METRIC_LABELS.get(metric, metric)} on V")
        ax.xaxis.set_major_locator(ticker.MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
    path = _finish(
        fig,
        axes,
        note,
        f"TGR-i reward-model {METRIC_LABELS.get(metric, metric)} on V over refinement iterations\n"
        "thick: mean over seeds, thin: each seed, shaded: 95% CI",
        out_dir / f"tgr_i_iterations_{metric}.png",
    )
    return path


def budget_figures(
    runs: Sequence[RunResult], out_dir: Path, *, note: str | None = None
) -> list[Path]:
    """Final return against the annotation budget, per method (the supplementary study).

    One PNG per supervision, one subplot per task; per (method, agent) run at two or more
    budgets, the mean final return over seeds with 95% t-interval error bars (nudged
    sideways so they do not hide each other); GT, whose labels do not depend on the budget,
    as a dashed horizontal line. Empty when no method was run at more than one budget.
    """
    groups: dict[tuple, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in runs:
        if r.method != "gt":
            key = (r.supervision, r.task, r.method, r.agent, r.relabel)
            groups[key][r.budget].append(r.final["return"])
    swept = {k: v for k, v in groups.items() if len(v) > 1}
    written = []
    for supervision in sorted({k[0] for k in swept}):
        mine = {k[1:]: v for k, v in swept.items() if k[0] == supervision}
        tasks = sorted({k[0] for k in mine})
        budgets = sorted({b for v in mine.values() for b in v})
        fig, axes = _grid(len(tasks), extra_height=0.6)
        for ax, task in zip(axes, tasks):
            lines = sorted(
                (k for k in mine if k[0] == task), key=lambda k: (METHODS.index(k[1]), *k[2:])
            )
            for i, (_, method, agent, relabel) in enumerate(lines):
                by_budget = mine[(task, method, agent, relabel)]
                xs = sorted(by_budget)
                cis = [mean_ci(by_budget[b]) for b in xs]
                nudge = 2.0 ** (0.05 * (i - (len(lines) - 1) / 2))
                ax.errorbar(
                    [x * nudge for x in xs],
                    [ci.mean for ci in cis],
                    yerr=[0.0 if ci.half_width is None else ci.half_width for ci in cis],
                    color=METHOD_COLORS.get(method, "#17becf"),
                    linestyle="--" if method in REFERENCE_METHODS else "-",
                    marker=RELABEL_MARKER if relabel != "R" else "o",
                    capsize=3,
                    linewidth=1.8,
                    label=_label(method, agent, relabel),
                )
            gt = [r.final["return"] for r in runs if r.method == "gt" and r.task == task]
            if gt:
                ax.axhline(
                    mean_ci(gt).mean,
                    color=METHOD_COLORS["gt"],
                    linestyle="--",
                    linewidth=1.4,
                    label="GT (all budgets)",
                )
            ax.set_xscale("log", base=2)
            ax.set_xticks(budgets, [f"{b}x" for b in budgets])
            ax.xaxis.set_minor_locator(ticker.NullLocator())
            ax.set_title(task)
            ax.set_xlabel("annotation budget")
            ax.set_ylabel("final policy return")
            ax.grid(alpha=0.3)
        path = _finish(
            fig,
            axes,
            note,
            f"Final return against the annotation budget: {supervision}-level labels\n"
            "mean over seeds, bars: 95% CI; dashed: references",
            out_dir / f"budget_return_{supervision}.png",
        )
        written.append(path)
    return written
