"""``build_report``: every ``result.json`` under a multirun directory into a table and figures.

Writes ``report.md`` (table, figures, notes), ``report.csv`` and ``figures/*.png``.
"""

from __future__ import annotations

import logging
import statistics
from collections.abc import Sequence
from pathlib import Path

from srl.records import COMPLETE, read_json_object, read_records
from srl.report.claims import (
    CLAIM_PICK,
    claim_cells,
    claim_runs,
    claims_table,
    context_table,
    episode_level,
)
from srl.report.figures import (
    METRIC_LABELS,
    budget_figures,
    correlations,
    curve_figures,
    iteration_figure,
    metric_return_figure,
)
from srl.report.plan import PLAN, cell_status, method_hours, read_plan, recorded_picks
from srl.report.results import (
    FIXED_REWARD_METHODS,
    QUALITY_METRICS,
    Incomplete,
    ResultError,
    RunResult,
    find_incomplete,
    find_results,
    load_result,
)
from srl.report.selection import rank_correlations, selection_lines
from srl.report.table import (
    OPTIONAL_KEYS,
    group_runs,
    markdown_table,
    merge_shared_picks,
    write_csv,
)

__all__ = ["build_report", "claims_page", "load_runs", "may_write_over"]

log = logging.getLogger(__name__)


def _relabel_note(runs: Sequence[RunResult], claimed: Sequence[RunResult]) -> str:
    """Which relabelling of the learned rewards the claims read (``claimed``, the runs'
    :func:`~srl.report.claims.claim_runs`), where runs hold two."""
    learned = {r.relabel for r in runs if r.method not in FIXED_REWARD_METHODS}
    if len(learned) < 2:
        return ""
    chosen = {r.relabel for r in claimed if r.method not in FIXED_REWARD_METHODS}
    return (
        f" The learned rewards' runs relabelled with {' and '.join(sorted(learned))}: the "
        f"claims read those with {', '.join(sorted(chosen))}, the most common (a tie: R, "
        "the paper's)."
    )


def load_runs(root: Path, *, skip_invalid: bool = False) -> tuple[list[RunResult], list[str]]:
    """Loads every ``result.json`` under ``root``; returns the runs and the skipped files' errors.

    Raises:
        ResultError: no result.json under ``root``; any invalid file unless
            ``skip_invalid`` (the message lists every invalid file and its key); or
            ``skip_invalid`` with no valid file left.
    """
    runs, errors = [], []
    for path in find_results(root):
        try:
            runs.append(load_result(path))
        except ResultError as error:
            errors.append(str(error))
    if errors and not skip_invalid:
        raise ResultError(
            f"{len(errors)} invalid result.json file(s) under {root}:\n  "
            + "\n  ".join(errors)
            + "\n(--skip-invalid, or skip_invalid=True, reports the valid ones and lists these)"
        )
    if not runs:
        raise ResultError(
            f"{root}: none of its {len(errors)} result.json files is valid:\n  "
            + "\n  ".join(errors)
        )
    for error in errors:
        log.warning("skipped %s", error)
    return runs, errors


Records = Sequence[tuple[Path, dict]]
"""``(path, record)`` of each readable ``record.json`` under a folder, in path order
(:func:`srl.records.read_records`: a damaged one is left out here, and the pipeline refuses
it where it reads it). The report reads them once and hands them to each section."""


def compute_lines(root: Path, records: Records | None = None) -> list[str]:
    """The compute of the recorded methods under ``root`` (``record.json``'s
    ``stage_seconds``, :mod:`srl.pipeline.records`), summed per stage, as markdown lines;
    ``[]`` when there is no record. ``records``: those already read (else read here)."""
    totals: dict[str, float] = {}
    n = 0
    for _, record in read_records(root) if records is None else records:
        seconds = record.get("stage_seconds") or {}
        n += 1
        for stage, value in seconds.items():
            totals[stage] = totals.get(stage, 0.0) + float(value)
    if not totals:
        return []
    rows = [f"| {stage} | {value / 3600:.2f} |" for stage, value in totals.items()]
    return [
        f"Wall hours per stage over the {n} recorded methods (`record.json`: the seconds of "
        "the run that made each stage's output, one thread per job).",
        "",
        "| stage | hours |",
        "| --- | --- |",
        *rows,
        f"| all | {sum(totals.values()) / 3600:.2f} |",
    ]


def final_source(runs: list[RunResult]) -> str:
    """What the runs' ``final`` figures are, in words: their report evaluation, the last
    training evaluation, or a mix (each run says which in its ``report``)."""
    sources = {(r.report["episodes"], r.report["seed"]) if r.report else None for r in runs}
    if sources == {None}:
        return "the policy's last training evaluation"
    if len(sources) == 1:
        episodes, seed = next(iter(sources))
        return (
            f"the final weights' report evaluation ({episodes} episodes of env seed {seed}, "
            "start states no training evaluation used)"
        )
    return (
        "a mix: some runs' report evaluation (final weights, pipeline.report_episodes), others' "
        "last training evaluation; compare rows of one kind only"
    )


def _relative(path: Path, start: Path) -> str:
    return path.relative_to(start).as_posix()


#: The first line of the ``report.md`` and ``report.csv`` build_report writes: an existing
#: file without it is not one srl-report wrote, and is never written over.
OWN_FIRST_LINES = {"report.md": "# srl report", "report.csv": "task,"}


def may_write_over(path: Path, first: str) -> bool:
    """Whether srl-report may write ``path``: it does not exist, or its first line starts
    with ``first``, the line srl-report writes first there (so it wrote it)."""
    if not path.exists():
        return True
    try:
        return path.read_text().split("\n", 1)[0].startswith(first)
    except (OSError, UnicodeDecodeError):
        return False


def refuse_foreign_outputs(out_dir: Path) -> None:
    """Raises :class:`ResultError` naming a ``report.md`` or ``report.csv`` in ``out_dir``
    that srl-report did not write (its first line is not :data:`OWN_FIRST_LINES`'), so
    that ``--out docs`` never writes over a page of the docs."""
    for name, first in OWN_FIRST_LINES.items():
        path = Path(out_dir) / name
        if not may_write_over(path, first):
            raise ResultError(
                f"refusing to write over {path}: srl-report did not write it (its first line "
                f"is not {first!r}); choose another --out or move that file away."
            )


def build_report(
    root: Path,
    out_dir: Path | None = None,
    *,
    metric: str = "auc_pr",
    skip_invalid: bool = False,
    note: str | None = None,
) -> dict:
    """Aggregates the runs under ``root`` into ``report.md``, ``report.csv`` and PNG figures.

    Rows group runs by (task, obs_policy, supervision, budget, agent, method) (and
    obs_reward and scale, shown when they vary), GT and BC first; each score is the mean
    over seeds with a two-sided 95% Student-t interval (none for one seed).

    Args:
        root: a Hydra multirun (or single run) directory; ``result.json`` files are
            found recursively.
        out_dir: where to write; defaults to ``root``.
        metric: the reward-model metric of the table column and the scatter figure, one
            of ``srl.report.results.QUALITY_METRICS``.
        skip_invalid: report the valid runs and list the invalid files as skipped,
            instead of failing.
        note: a line put first in report.md and in every figure's title, e.g. "SYNTHETIC
            DATA" or the commit the runs came from.

    Returns:
        ``{"report_md", "report_csv", "figures", "rows", "n_runs", "skipped", "notes",
        "incomplete", "rank_correlations"}``: paths, the table's rows
        (:class:`srl.report.table.Row`), what was left out, the jobs and methods that failed
        or left no result (:class:`srl.report.results.Incomplete`, also listed in
        report.md), and per task each selection signal's Spearman ρ against the final
        success rate (:func:`srl.report.selection.rank_correlations`; ``[]`` without
        ``ope`` in any result).

    Raises:
        ValueError: an unknown ``metric``.
        ResultError: no result.json (naming the failed and missing jobs, if any), or
            invalid ones (see :func:`load_runs`).
    """
    if metric not in QUALITY_METRICS:
        raise ValueError(f"metric must be one of {list(QUALITY_METRICS)}, got {metric!r}.")
    root = Path(root)
    out_dir = Path(out_dir) if out_dir is not None else root
    refuse_foreign_outputs(out_dir)
    incomplete = find_incomplete(root)
    try:
        runs, skipped = load_runs(root, skip_invalid=skip_invalid)
    except ResultError as error:
        if not incomplete:
            raise
        raise ResultError(f"{error}\n{incomplete_text(incomplete)}") from None
    for item in incomplete:
        log.warning("%s %s: %s", item.status, item.path, item.reason)
    rows = group_runs(runs)
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)

    notes: list[str] = []
    sections: list[tuple[str, list[Path], list[str]]] = []
    planned = plan_lines(root)
    if planned:
        sections.append(("Planned cells", [], planned))
    curves = curve_figures(runs, fig_dir, value="return", note=note)
    curves += curve_figures(runs, fig_dir, value="success_rate", note=note)
    if curves:
        text = []
        if any(r.report for r in runs):
            text = [
                "Each point is one of the run's evaluations during training (`train.eval_episodes` "
                "episodes on the start states of `train.eval_seed`), not the report evaluation of "
                "the table above, which ran the final weights on other start states: the last "
                "point and the final success rate differ by that sampling."
            ]
        sections.append(("Training curves (cf. paper Figs. 3-4)", curves, text))
    else:
        notes.append("No training curves: no run has any evaluation.")
    scatter = metric_return_figure(runs, fig_dir, metric=metric, note=note)
    if scatter is not None:
        r_lines = [
            f"- {task}: r = {'undefined' if r is None else f'{r:.3f}'} over {n} runs"
            for task, (r, n) in correlations(runs, metric=metric).items()
        ]
        title = f"Reward {METRIC_LABELS[metric]} against final return (cf. Fig. 5)"
        sections.append(
            (title, [scatter], [f"Pearson r per task ({metric}, final return):", ""] + r_lines)
        )
    else:
        notes.append(
            f"No {metric}-vs-return figure: no run has reward_quality "
            "(GT and BC have none; learned methods do)."
        )
    selection = selection_lines(runs)
    if selection:  # only runs of pipeline.ope carry an FQE estimate
        title = "Choosing reward models without rollouts (rank correlations)"
        sections.append((title, [], selection))
    iterations = iteration_figure(runs, fig_dir, metric=metric, note=note)
    if iterations is not None:
        text = []
        if iterations.stem != f"tgr_i_iterations_{metric}":
            text = [f"Some iterations carry no `{metric}`, so this figure shows AUC-PR."]
        sections.append(("TGR-i over refinement iterations (cf. Fig. 6)", [iterations], text))
    else:
        notes.append("No TGR-i iteration figure: no run has reward_iterations.")
    budget = budget_figures(runs, fig_dir, note=note)
    if budget:
        sections.append(
            ("Annotation budget (cf. the paper's supplementary budget study)", budget, [])
        )
    else:
        notes.append("No budget figure: no method was run at more than one budget.")
    for row in rows:
        if row.repeated_seeds:
            notes.append(
                f"{row.key['task']}/{row.key['method']} ({row.key['supervision']}, budget "
                f"{row.key['budget']}, {row.key['agent']}): {len(row.runs)} runs share seeds "
                f"{row.repeated_seeds} (e.g. a hyperparameter sweep); its interval treats "
                "them as independent runs."
            )

    out_csv = out_dir / "report.csv"
    write_csv(rows, out_csv)
    out_md = out_dir / "report.md"
    out_md.write_text(
        _markdown(
            root,
            runs,
            rows,
            sections,
            notes,
            skipped,
            metric=metric,
            out_dir=out_dir,
            note=note,
            incomplete=incomplete,
        )  # fmt: skip
    )
    log.info("report: %d runs, %d rows -> %s", len(runs), len(rows), out_md)
    return {
        "report_md": out_md,
        "report_csv": out_csv,
        "figures": [p for _, paths, _ in sections for p in paths],
        "rows": rows,
        "n_runs": len(runs),
        "skipped": skipped,
        "notes": notes,
        "incomplete": incomplete,
        "rank_correlations": rank_correlations(runs),
    }


def plan_costs(root: Path, cells) -> tuple[dict[str, list[float]], dict[str, int]]:
    """The plan's costs: per method (``experiment: method`` where the plan has several
    experiments), the wall hours of each of its recorded cells (:func:`method_hours`), and
    how many of its cells are not recorded with the plan's settings."""
    experiments = {cell.experiment for cell in cells}  # a method's cost is per experiment
    hours: dict[str, list[float]] = {}
    to_run: dict[str, int] = {}
    for cell in cells:
        for method, (status, _) in cell_status(root, cell).items():
            kind = method if len(experiments) == 1 else f"{cell.experiment}: {method}"
            if status == "done":
                spent = method_hours(root, cell, method)
                if spent is not None:
                    hours.setdefault(kind, []).append(spent)
            else:
                to_run[kind] = to_run.get(kind, 0) + 1
    return hours, to_run


def remaining_hours(hours: dict[str, list[float]], to_run: dict[str, int]) -> float:
    """The core-hours of the unrecorded runs at the recorded medians (methods with no
    recorded cell left out)."""
    return sum(statistics.median(hours[m]) * n for m, n in to_run.items() if hours.get(m))


def _runs(n: int) -> str:
    return f"{n} run" if n == 1 else f"{n} runs"


def remaining_lines(hours: dict[str, list[float]], to_run: dict[str, int]) -> list[str]:
    """What the plan's unrecorded method runs will cost at the recorded costs: per method,
    the median wall hours of its recorded cells (one thread per job, whatever the machine
    and its load) times its cells still to run; ``[]`` when every cell is recorded."""
    if not to_run:
        return []
    known = {m: statistics.median(hours[m]) for m in to_run if hours.get(m)}
    total = remaining_hours(hours, to_run)
    unknown = sorted(m for m in to_run if m not in known)
    parts = [
        f"{m} {to_run[m]} × {known[m]:.2f} h (median of {len(hours[m])})" for m in sorted(known)
    ]
    return [
        "",
        f"**To finish:** {sum(to_run.values())} method runs not recorded with the plan's "
        f"settings; at the recorded costs (per method, the median wall hours of its recorded "
        f"cells, `record.json`'s `stage_seconds`, one thread per job) about **{total:.1f} "
        "core-hours**"
        + (f": {'; '.join(parts)}" if parts else "")
        + (
            f"; no recorded cell to go by for {', '.join(unknown)} "
            f"({_runs(sum(to_run[m] for m in unknown))}, not counted)"
            if unknown
            else ""
        )
        + ". A selection's cost includes its candidates' reward models; a stage another "
        "cell already made (a shared pick) costs nothing again, and a dataset not made yet "
        "is not counted (its generation: docs/results/datasets.md).",
    ]


def plan_lines(root: Path) -> list[str]:
    """Every cell of the study's plan beside the records (``plan.json``, written by
    ``srl-study``): a table with a column per seed, each cell the recorded final success
    rate (a selection: its AUC-PR pick), ``failed`` or ``not run``; ``[]`` without a plan."""
    cells = read_plan(root)
    if not cells:
        return []
    seeds = sorted({c.value("seed") or "" for c in cells}, key=lambda v: (len(v), v))
    rows: dict[tuple[str, str], dict[str, str]] = {}
    counts = {"done": 0, "in part": 0, "other settings": 0, "failed": 0, "not run": 0}
    for cell in cells:
        values = []
        for status, path in cell_status(root, cell).values():
            counts[status] += 1
            if status in ("done", "in part", "other settings"):
                try:
                    value = f"{load_result(path).final['success_rate']:.0%}"
                except (ResultError, KeyError, TypeError):
                    value = "unreadable"
                if status == "in part":
                    value += f" (in part: {', '.join(recorded_picks(path.parent.parent))} picks)"
                if status == "other settings":
                    value += " (other settings)"
                values.append(value)
            else:
                values.append(status)
        swept = " ".join(o for o in cell.overrides if not o.startswith("seed="))
        rows.setdefault((cell.experiment, swept), {})[cell.value("seed") or ""] = " / ".join(values)
    total = sum(counts.values())
    head = ["experiment", "sweep", *(f"seed {s}" if s else "cell" for s in seeds)]
    lines = [
        f"{counts['done']} of the plan's {total} method runs are recorded, "
        + (f"{counts['in part']} in part, " if counts["in part"] else "")
        + (
            f"{counts['other settings']} recorded with other settings than the plan's now "
            "(the configs changed since: the pipeline runs them again, and their new records "
            "replace these), "
            if counts["other settings"]
            else ""
        )
        + f"{counts['failed']} failed, {counts['not run']} not recorded yet: not started, or "
        f"running (`{PLAN}`, written by srl-study: every cell of the figure's sweeps). Each "
        "cell is its final success rate on the report episodes; a selection's is its AUC-PR "
        "pick"
        + (
            " (in part: a selection still running, some of its picks recorded; the AUC-PR "
            "pick's rate where it is one of them, else the first's)."
            if counts["in part"]
            else "."
        ),
        "",
        "| " + " | ".join(head) + " |",
        "| " + " | ".join("---" for _ in head) + " |",
    ]
    for (experiment, swept), by_seed in rows.items():
        values = [by_seed.get(s, "") for s in seeds]
        lines.append(f"| {experiment} | {swept or '-'} | " + " | ".join(values) + " |")
    lines += remaining_lines(*plan_costs(root, cells))
    planned = {cell.job for cell in cells}
    outside = sorted({p.relative_to(root).parts[0] for p in root.rglob(COMPLETE)} - planned)
    if outside:
        lines += ["", "Recorded outside the plan (run with settings the experiment files no longer "
                  "give: another value of a swept key, or another relabelling; their runs are in "
                  "the table above): "
                  + ", ".join(f"`{job}`" for job in outside)]  # fmt: skip
    return lines


def provenance(root: Path, records: Records | None = None, command: str | None = None) -> str:
    """``Provenance:`` the command that made the report (``command``, default ``srl-report
    root``), and the commits of the code that made the runs under ``root``, from their
    records' ``record.json`` (``pipeline.records``) or, without records, from nothing: said
    so. ``records``: those already read."""
    records = read_records(root) if records is None else records
    commits = set()
    data: dict[str, dict[str, int]] = {}  # dataset folder name -> content hash -> records
    for _, record in records:
        code = record.get("code")
        revision = code.get("revision") if isinstance(code, dict) else code
        if isinstance(revision, str) and revision:
            commits.add(revision)
        name, content = record.get("dataset"), record.get("dataset_hash")
        if isinstance(name, str) and isinstance(content, str) and content:
            hashes = data.setdefault(Path(name).name, {})
            hashes[content] = hashes.get(content, 0) + 1
    made = (
        "the runs' code at commit " + ", ".join(f"`{c}`" for c in sorted(commits))
        if commits
        else "the runs' commits not recorded (no record.json under the folder)"
    )
    text = f"Provenance: `{command or f'srl-report {root}'}`; {made}."
    if data:
        text += (
            " Data (content hash: records): "
            + "; ".join(
                f"`{name}` "
                + ", ".join(f"`{content[:12]}`: {n}" for content, n in sorted(hashes.items()))
                + (" (**records made on different data**)" if len(hashes) > 1 else "")
                for name, hashes in sorted(data.items())
            )
            + "."
        )
    return text + arithmetic_text(root, records)


def _reward_precision(metrics: dict) -> str | None:
    """What a recorded reward's nets ran in: ``metrics.json``'s ``precision``; for a run
    made before srl wrote it, a pixel net's ``reward.pixel_precision`` (``auto``: not
    known); ``None`` for a method that fit no net (no ``models``) or a features MLP."""
    if metrics.get("obs") != "pixels":
        return None
    if "precision" in metrics:  # None: a method that fit no net
        return metrics["precision"]
    if not metrics.get("models"):
        return None
    chosen = (metrics.get("config") or {}).get("pixel_precision", "fp32")
    return "unrecorded (auto)" if chosen == "auto" else chosen


def arithmetic_text(root: Path, records: Records | None = None) -> str:
    """`` Arithmetic (precision: records): ...``: the precision the recorded methods' nets
    ran in (``train/summary.json``'s and, for pixel reward nets, ``reward/metrics.json``'s),
    counted over the records under ``root``; ``""`` without any. ``auto`` resolves per
    machine (bf16 where the CPU has native bfloat16), so one study's records may hold both:
    srl-train's and srl-reward's docs give the measurements that they score alike.
    ``records``: those already read."""
    counts: dict[str, dict[str, int]] = {"policies": {}, "pixel reward nets": {}}
    for path, _ in read_records(root) if records is None else records:
        summary = read_json_object(path.parent / "train" / "summary.json")
        metrics = read_json_object(path.parent / "reward" / "metrics.json") or {}
        for kind, value in (
            ("policies", None if summary is None else summary.get("precision", "unrecorded")),
            ("pixel reward nets", _reward_precision(metrics)),
        ):
            if isinstance(value, str):
                counts[kind][value] = counts[kind].get(value, 0) + 1
    parts = [
        f"{kind} " + ", ".join(f"{value}: {n}" for value, n in sorted(by.items()))
        for kind, by in counts.items()
        if by
    ]
    return f" Arithmetic (precision: records): {'; '.join(parts)}." if parts else ""


def incomplete_text(incomplete: Sequence[Incomplete]) -> str:
    """``"N failed, M missing:"`` and one line per job or method."""
    failed = sum(item.status == "failed" for item in incomplete)
    lines = [f"{failed} failed, {len(incomplete) - failed} missing:"]
    lines += [f"  {item.status}: {item.path}: {item.reason}" for item in incomplete]
    return "\n".join(lines)


def _markdown(
    root: Path,
    runs: Sequence[RunResult],
    rows,
    sections: Sequence[tuple[str, Sequence[Path], Sequence[str]]],
    notes: Sequence[str],
    skipped: Sequence[str],
    *,
    metric: str,
    out_dir: Path,
    note: str | None,
    incomplete: Sequence[Incomplete] = (),
) -> str:
    records = read_records(root)
    common = [
        f"{key} `{getattr(runs[0], key)}`"
        for key in OPTIONAL_KEYS
        if len({getattr(r, key) for r in runs}) == 1
    ]
    shown = merge_shared_picks(rows)
    lines = ["# srl report", ""]
    if note:
        lines += [f"**{note}**", ""]
    failed = sum(item.status == "failed" for item in incomplete)
    lines += [
        f"{len(runs)} runs from `{root}`, in {len(shown)} rows"
        + (f"; common to all: {', '.join(common)}" if common else "")
        + (
            f". **{failed} failed and {len(incomplete) - failed} missing** (listed below: "
            "the table leaves them out)"
            if incomplete
            else ""
        )
        + ".",
        "",
        provenance(root, records),
        "",
        "## Final scores",
        "",
        "Each cell is the mean over the row's runs (seeds) ± the half-width of a two-sided "
        "95% Student-t interval; a row with one seed shows its value and `(n=1)`. "
        f"Success rate and return are {final_source(runs)}; "
        f"`{metric}` is the reward model's score on the validation set V (`-` for GT and BC, "
        "which learn no reward). GT and BC are the references. `report.csv` has every "
        "metric with its interval bounds."
        + (
            " A `selected_by` naming several metrics: each of them picked the same reward "
            "model, so the row is one policy per seed (`report.csv` has a row per metric)."
            if len(shown) < len(rows)
            else ""
        ),
        "",
        markdown_table(rows, metric=metric),
    ]
    compute = compute_lines(root, records)
    if compute:
        lines += ["## Compute", "", *compute, ""]
    claimed = claim_runs(runs)
    cells = claim_cells(claimed)  # claim_runs keeps its own output as it is
    if any(c.verdict != "not run" for c in cells):
        lines += [
            "## The paper's claims",
            "",
            "Each of the paper's Sec. 4 claims on each task (`srl.report.claims`: the "
            "rules, the margin and which runs they read), from the final success rates: "
            "differences in points with their 95% Welch interval over seeds, or Pearson r."
            + (
                f" Reward models picked on V: each method's best by {CLAIM_PICK} (the other "
                "metrics' picks are in the table above)."
                if any(r.selected_by for r in runs)
                else ""
            )
            + _relabel_note(runs, claimed)
            + (
                " A claim that needs another figure's methods (2 and 4 read Fig. 4's "
                "sup-demo and sup-and-flat) is read over the figures together on the "
                "study's claims page (`srl-study` writes it beside the figures' folders: "
                "[claims.md](../claims.md))."
                if (root / PLAN).is_file()
                else ""
            ),
            "",
            claims_table(cells),
        ]
    if incomplete:
        lines += ["## Failed and missing jobs", ""]
        lines += [f"- **{item.status}** `{item.path}`: {item.reason}" for item in incomplete]
        lines.append("")
    for title, paths, text in sections:
        lines += [f"## {title}", ""]
        if text:
            lines += [*text, ""]
        for path in paths:
            lines += [f"![{path.stem}]({_relative(path, out_dir)})", ""]
    if notes or skipped:
        lines += ["## Notes", ""]
        lines += [f"- {item}" for item in notes]
        lines += [f"- Skipped (invalid): {error}" for error in skipped]
        lines.append("")
    return "\n".join(lines)


def claims_page(roots: Sequence[Path], *, note: str | None = None) -> str:
    """The paper's five claims over the study: one table from the runs of several record
    folders together (``srl-report --claims``), so that a claim comparing methods of two
    figures (4: TGR-i, Fig. 3, against sup-and-flat, Fig. 4) reads both. A folder without a
    ``result.json`` yet is named as such; an invalid file is skipped and named.

    Raises:
        ResultError: no folder holds a valid ``result.json``.
    """
    runs: list[RunResult] = []
    read: list[str] = []
    for root in roots:
        try:
            found, errors = load_runs(Path(root), skip_invalid=True)
        except FileNotFoundError:
            read.append(f"`{root}`: no records yet")
            continue
        except ResultError as error:  # none there, or none of them valid: the first line says
            read.append(f"`{root}`: no runs ({str(error).splitlines()[0]})")
            continue
        runs += found
        read.append(
            f"`{root}`: {_runs(len(found))}"
            + (f", {len(errors)} invalid skipped" if errors else "")
        )
    if not runs:
        raise ResultError("no valid result.json under " + ", ".join(str(r) for r in roots))
    claimed = claim_runs(runs)
    records = [pair for root in roots if Path(root).is_dir() for pair in read_records(root)]
    command = "srl-report --claims " + " ".join(str(r) for r in roots)
    lines = ["# The paper's claims over the study", ""]
    if note:
        lines += [f"**{note}**", ""]
    lines += [
        "Each of the paper's Sec. 4 claims on each task, from the final success rates of "
        "the runs of these record folders together: " + "; ".join(read) + ". The rules, the "
        "margin and which runs each claim reads are `srl.report.claims`'s: differences in "
        "points with their 95% Welch interval over seeds, or Pearson r; claims 1 and 3 read "
        "the episode-level runs (BC on D_E), 2 the timestep-level ones, 4 one of each."
        + (
            f" Reward models picked on V: each method's best by {CLAIM_PICK}."
            if any(r.selected_by for r in runs)
            else ""
        )
        + _relabel_note(runs, claimed),
        "",
        claims_table(claim_cells(claimed)),
        f"Episode-level runs: {len(episode_level(claimed))} of the {len(claimed)} the claims "
        "read. Each figure's page has its own table, its runs and its planned cells.",
        "",
        "## What bounds each task",
        "",
        "The same runs' final success rates (mean ± the 95% half-width in points over "
        "seeds): the agent with the true reward (GT, the learner's ceiling on the task's "
        "data), the references of claim 1, and each learned reward with its mean AUC-PR on "
        "V. A verdict within noise where GT itself is low says more about the learner than "
        "about the rewards; a learned reward with a high AUC-PR and a low success, more about "
        "how the policy uses the reward than about the reward.",
        "",
        context_table(claimed),
        *_study_compute(roots, records),
        provenance(Path(roots[0]), records, command=command),
        "",
    ]
    return "\n".join(lines)


def _study_compute(roots: Sequence[Path], records: Records) -> list[str]:
    """The claims page's compute: the recorded wall hours per stage over all the folders,
    and per folder with a plan the core-hours its unrecorded runs will take at its
    recorded costs; ``[]`` without records."""
    lines = compute_lines(Path(roots[0]), records)
    if not lines:
        return []
    out = ["## Compute", "", *lines, ""]
    left = []
    for root in roots:
        cells = read_plan(Path(root)) if Path(root).is_dir() else None
        if cells:
            hours, to_run = plan_costs(Path(root), cells)
            unknown = sorted(m for m in to_run if not hours.get(m))
            left.append(
                f"`{root}`: {_runs(sum(to_run.values()))} to go, about "
                f"{remaining_hours(hours, to_run):.1f} core-hours"
                + (
                    f" (and {', '.join(unknown)}, with no recorded cell to go by)"
                    if unknown
                    else ""
                )
            )
    if left:
        out += [
            "To finish, at each figure's recorded costs (its page's **To finish** has the "
            "methods): " + "; ".join(left) + ".",
            "",
        ]
    return out
