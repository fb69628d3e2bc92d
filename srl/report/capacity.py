"""The capacity study's table (``srl-report --capacity``): CRR-GT against BC on all solved
episodes and BC on D_E per task and net size, from ``studies/capacity.py``'s run folders.

A run folder is ``<root>/<task>/<method>-<net>-s<seed>/`` (``crr_gt``, ``bc_solved``,
``bc_de``; ``512x3`` is three hidden layers of 512). Its reported figure is
``eval_final_<episodes>ep_seed<report seed>.json`` (``srl-eval`` of the final weights); its
selection figure, the last evaluation in ``summary.json``, made on the run's own
``train.eval_seed`` (the selection seed), which is all :func:`choose_net` reads.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from omegaconf import OmegaConf

from srl.report.results import ResultError
from srl.report.stats import Interval, mean_ci

__all__ = [
    "ALL_METHODS",
    "BAR",
    "METHODS",
    "PIXEL_BAR",
    "PIXEL_METHODS",
    "WIDTH_RULE",
    "CapacityRun",
    "CapacityTable",
    "capacity_table",
    "choose_net",
    "collect_capacity_runs",
    "parse_net",
    "report_eval_name",
    "run_name",
    "write_capacity_report",
]

log = logging.getLogger(__name__)

#: The capacity table's methods, its columns.
METHODS: tuple[str, ...] = ("crr_gt", "bc_solved", "bc_de")
#: CRR-GT on a frozen pixel encoder's embedding (``obs=embedding``), the pixel-policy
#: table: the encoder a reward net's trunk (``crr_gt_embedding``), srl-encoder's
#: label-free keypoints (``crr_gt_keypoints``) or its state-regression encoder
#: (``crr_gt_state``: trained on the simulator's state, a bound, not a method for real data).
PIXEL_METHODS: tuple[str, ...] = ("crr_gt_embedding", "crr_gt_keypoints", "crr_gt_state")
ALL_METHODS: tuple[str, ...] = (*METHODS, *PIXEL_METHODS)
METHOD_LABELS = {
    "crr_gt": "CRR-GT", "bc_solved": "BC-solved", "bc_de": "BC-D_E",
    "crr_gt_embedding": "CRR-GT, pixels (reward-net encoder)",
    "crr_gt_keypoints": "CRR-GT, pixels (keypoint encoder)",
    "crr_gt_state": "CRR-GT, pixels (state-regression encoder)",
}  # fmt: skip
#: srl's default ``train.eval_seed``: the env seed of the reported figures.
REPORT_SEED = 1000
REPORT_EPISODES = 50
#: What ``studies/capacity.py`` writes at the study's root, and beside a failed run's log.
STUDY_FILE = "study.json"
FAILED = "failed.json"
#: The issue's bar: CRR-GT at least this fraction of BC on all solved episodes.
BAR = 0.9
#: The pixel policy counts when CRR-GT on the embedding reaches this fraction of CRR-GT on
#: features (the same task, nets and seeds).
PIXEL_BAR = 0.8
WIDTH_RULE = (
    "the net size with the highest mean selection-seed success of CRR-GT over all tasks "
    "(per task the mean over seeds of the final training evaluation, on the selection env "
    "seed; then the mean over tasks) among those whose CRR-GT reaches at least 0.9x BC on "
    "all solved episodes with the same nets on every task (also on the selection seed); "
    "one choice for all tasks; a net size is scored once CRR-GT and BC-solved have a "
    "selection figure on every task; if none meets the bar, the highest mean of all; ties "
    "go to the smaller net (fewer hidden-layer weights, then the narrower)"
)
_NET = re.compile(r"^([1-9]\d*)x([1-9]\d*)$")
_RUN = re.compile(r"^(" + "|".join(ALL_METHODS) + r")-(\d+x\d+)-s(\d+)$")


def parse_net(net: str) -> list[int]:
    """``"512x3"`` (width x depth) as ``agent.model.hidden_dims``.

    Examples:
        >>> parse_net("256x2")
        [256, 256]

    Raises:
        ValueError: not ``<width>x<depth>`` with both >= 1.
    """
    match = _NET.match(net)
    if match is None:
        raise ValueError(f"net size {net!r} is not WIDTHxDEPTH (e.g. 256x2, 512x3)")
    return [int(match[1])] * int(match[2])


def _net_order(net: str) -> tuple[int, int]:
    """Smaller first: hidden-to-hidden weights ``width**2 * (depth - 1) + width``, then width."""
    dims = parse_net(net)
    return dims[0] ** 2 * (len(dims) - 1) + dims[0], dims[0]


def run_name(method: str, net: str, seed: int) -> str:
    """A run's folder name: ``crr_gt-512x3-s0``."""
    return f"{method}-{net}-s{seed}"


#: ``studies/failure_modes.py``'s default: the first 20 report episodes of each run.
FAILURE_MODES = {"episodes": 20, "seed": REPORT_SEED}
FAILURE_STAGES = ("solved", "near", "moved", "untouched")


def failure_modes_name(
    episodes: int = FAILURE_MODES["episodes"], seed: int = FAILURE_MODES["seed"]
) -> str:
    """The file ``studies/failure_modes.py`` writes into a run: ``failure_modes_20ep_seed1000.json``."""
    return f"failure_modes_{episodes}ep_seed{seed}.json"


def failure_table(runs: Sequence[CapacityRun]) -> str:
    """Markdown: per task, net and method, the episodes of every run's failure-mode file
    (``studies/failure_modes.py``) by the furthest stage they reached, summed over seeds;
    empty when no run has one."""
    name = failure_modes_name(**FAILURE_MODES)
    cells: dict[tuple[str, str, str], dict] = {}
    for run in runs:
        path = Path(run.path) / name
        if not path.is_file():
            continue
        found = _read_json(path)
        cell = cells.setdefault(
            (run.task, run.net, run.method), {"episodes": 0, "touched": 0, "seeds": []}
        )
        cell["episodes"] += found["episodes"]
        cell["touched"] += found["touched"]
        cell["seeds"].append(run.seed)
        for stage in FAILURE_STAGES:
            cell[stage] = cell.get(stage, 0) + found["stages"][stage]
    if not cells:
        return ""
    header = ["task", "net", "method", "seeds", "episodes", *FAILURE_STAGES, "touched the prop"]
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    order = {m: i for i, m in enumerate(ALL_METHODS)}
    for (task, net, method), cell in sorted(
        cells.items(), key=lambda kv: (kv[0][0], _net_order(kv[0][1]), order[kv[0][2]])
    ):
        seeds = ", ".join(map(str, sorted(cell["seeds"])))
        row = [task, net, METHOD_LABELS[method], seeds, str(cell["episodes"])]
        row += [str(cell[stage]) for stage in FAILURE_STAGES] + [str(cell["touched"])]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def report_eval_name(episodes: int = REPORT_EPISODES, seed: int = REPORT_SEED) -> str:
    """The file ``srl-eval`` writes for the final weights: ``eval_final_50ep_seed1000.json``."""
    return f"eval_final_{episodes}ep_seed{seed}.json"


@dataclass
class CapacityRun:
    """One run folder as the table reads it.

    Attributes:
        status: ``done`` (report evaluation there), ``failed`` (``failed.json``),
            ``trained`` (training finished, no report evaluation yet) or ``running``.
        report: success rate on the report episodes (``done`` only).
        selection: the final training evaluation's success rate, on the selection seed;
            ``None`` when the run has none or was evaluated on the report seed.
        reason: why it failed, or why its selection figure is left out.
    """

    task: str
    method: str
    net: str
    seed: int
    path: str
    status: str
    report: float | None = None
    selection: float | None = None
    reason: str = ""


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ResultError(f"{path}: unreadable ({error})") from None


def _read_run(path: Path, task: str, report_file: str, report_seed: int) -> CapacityRun:
    method, net, seed = _RUN.match(path.name).groups()
    run = CapacityRun(task, method, net, int(seed), str(path), "running")
    summary_path = path / "summary.json"
    if summary_path.is_file():
        run.status = "trained"
        evaluations = _read_json(summary_path).get("evaluations") or []
        eval_seed = None
        if (path / "config.yaml").is_file():
            eval_seed = OmegaConf.load(path / "config.yaml").get("train", {}).get("eval_seed")
        if not evaluations:
            run.reason = "summary.json holds no evaluation"
        elif eval_seed is None:
            run.reason = "no config.yaml: its evaluation seed is unknown"
        elif int(eval_seed) == report_seed:
            run.reason = f"trained with train.eval_seed={eval_seed}, the report seed"
        else:
            run.selection = float(evaluations[-1]["success_rate"])
    if (path / report_file).is_file():
        result = _read_json(path / report_file)
        if not isinstance(result, dict) or "success_rate" not in result:
            raise ResultError(f"{path / report_file}: no success_rate (not an srl-eval result)")
        run.status, run.report = "done", float(result["success_rate"])
    elif (path / FAILED).is_file():
        failure = _read_json(path / FAILED)
        run.status = "failed"
        log_file = failure.get("log")
        run.reason = f"{failure.get('stage', '?')}: {failure.get('reason', '?')}" + (
            f"; log {path / log_file}" if log_file else ""
        )
    return run


def collect_capacity_runs(root: str | Path) -> tuple[list[CapacityRun], dict]:
    """Every run folder under ``root/<task>/`` and the study's ``study.json`` (``{}`` if none).

    The report seed and episodes come from ``study.json`` (default 1000 and 50).

    Raises:
        ResultError: ``root`` is not a directory or holds no run folder, or a file is
            unreadable (naming it).
    """
    root = Path(root)
    if not root.is_dir():
        raise ResultError(f"{root} is not a directory")
    study = _read_json(root / STUDY_FILE) if (root / STUDY_FILE).is_file() else {}
    report_seed = int(study.get("report_seed", REPORT_SEED))
    report_file = report_eval_name(int(study.get("report_episodes", REPORT_EPISODES)), report_seed)
    runs = [
        _read_run(path, task_dir.name, report_file, report_seed)
        for task_dir in sorted(p for p in root.iterdir() if p.is_dir())
        for path in sorted(task_dir.iterdir())
        if path.is_dir() and _RUN.match(path.name)
    ]
    if not runs:
        raise ResultError(
            f"{root}: no capacity run folder (<task>/<method>-<net>-s<seed>/) below it"
        )
    return runs, study


def choose_net(runs: Sequence[CapacityRun]) -> tuple[str | None, dict[str, float | None]]:
    """The net size :data:`WIDTH_RULE` picks, from the selection figures only, and each net
    size's score: its mean CRR-GT success over tasks (``None``: a task without both
    selection figures).

    Examples:
        >>> runs = [CapacityRun("box", m, n, 0, "", "done", selection=s) for m, n, s in [
        ...     ("crr_gt", "256x2", 0.5), ("bc_solved", "256x2", 0.5),
        ...     ("crr_gt", "512x3", 0.8), ("bc_solved", "512x3", 0.5)]]
        >>> choose_net(runs)  # both meet the bar: the higher CRR-GT
        ('512x3', {'256x2': 0.5, '512x3': 0.8})
    """
    tasks = sorted({r.task for r in runs})

    def mean_selection(method: str, net: str, task: str) -> float | None:
        values = [r.selection for r in runs if (r.method, r.net, r.task) == (method, net, task)]
        values = [v for v in values if v is not None]
        return math.fsum(values) / len(values) if values else None

    scores: dict[str, float | None] = {}
    meets: dict[str, bool] = {}
    for net in sorted({r.net for r in runs if r.method == "crr_gt"}, key=_net_order):
        pairs = [(mean_selection("crr_gt", net, t), mean_selection("bc_solved", net, t))
                 for t in tasks]  # fmt: skip
        if any(crr is None or bc is None for crr, bc in pairs):
            scores[net] = None
            continue
        scores[net] = math.fsum(crr for crr, _ in pairs) / len(pairs)
        meets[net] = all(crr >= BAR * bc for crr, bc in pairs)
    eligible = [net for net in meets if meets[net]] or list(meets)  # smaller first
    if not eligible:
        return None, scores
    best = max(scores[net] for net in eligible)
    return next(net for net in eligible if scores[net] == best), scores


@dataclass
class Cell:
    """One method's runs of a (task, net) row: their report figure over seeds."""

    success: Interval | None
    done: list[int] = field(default_factory=list)
    failed: list[int] = field(default_factory=list)
    pending: list[int] = field(default_factory=list)
    not_run: list[int] = field(default_factory=list)

    def text(self) -> str:
        """``72% ± 12 (n=3)``, with what failed, is pending or was not run after it."""
        if self.success is None and not self.failed and not self.pending:
            return "not run"
        parts = []
        if self.success is not None:
            s = self.success
            spread = f" ± {100 * s.half_width:.0f}" if s.half_width is not None else ""
            parts.append(f"{100 * s.mean:.0f}%{spread} (n={s.n})")
        for label, seeds in (("failed", self.failed), ("pending", self.pending),
                             ("not run", self.not_run)):  # fmt: skip
            if seeds:
                parts.append(f"{label} s{','.join(map(str, seeds))}")
        return "; ".join(parts)


@dataclass
class CapacityTable:
    """The table's rows by (task, net), the rule's choice and what the study recorded."""

    rows: dict[tuple[str, str], dict[str, Cell]]
    chosen: str | None
    scores: dict[str, float | None]
    runs: list[CapacityRun]
    study: dict

    def ratio(self, task: str, net: str) -> float | None:
        """CRR-GT's mean over BC-solved's (``None`` when either is missing or BC-solved is 0)."""
        crr, bc = self.rows[task, net]["crr_gt"].success, self.rows[task, net]["bc_solved"].success
        if crr is None or bc is None or bc.mean == 0:
            return None
        return crr.mean / bc.mean

    def pixel_ratio(self, task: str, net: str, method: str) -> float | None:
        """CRR-GT on the pixel method's embedding over CRR-GT on features (``None``:
        either missing)."""
        cells = self.rows[task, net]
        pixels, features = cells.get(method), cells["crr_gt"].success
        if pixels is None or pixels.success is None or features is None or features.mean == 0:
            return None
        return pixels.success.mean / features.mean

    def records(self) -> list[dict]:
        """One record per (task, net, method), for the CSV and the JSON."""
        out = []
        for (task, net), cells in self.rows.items():
            for method, cell in cells.items():
                s = cell.success
                out.append({
                    "task": task, "net": net, "method": method, "chosen": net == self.chosen,
                    "n": s.n if s else 0, "mean": s.mean if s else None,
                    "low": s.low if s else None, "high": s.high if s else None,
                    "failed": " ".join(map(str, cell.failed)),
                    "pending": " ".join(map(str, cell.pending)),
                    "not_run": " ".join(map(str, cell.not_run)),
                    "ratio_to_bc_solved": self.ratio(task, net) if method == "crr_gt" else None,
                    "ratio_to_crr_gt_features": (
                        self.pixel_ratio(task, net, method) if method in PIXEL_METHODS else None
                    ),
                })  # fmt: skip
        return out

    def markdown(self) -> str:
        """The table: one line per task and net size, the chosen net in bold."""
        selection_seed = self.study.get("selection_seed", "the selection seed")
        lines = [
            "| task | net | CRR-GT | BC-solved | BC-D_E | CRR-GT / BC-solved | "
            f"≥ {BAR}× | CRR-GT − BC-D_E | expert | CRR-GT, selection seed {selection_seed} |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for (task, net), cells in self.rows.items():
            ratio = self.ratio(task, net)
            crr, de = cells["crr_gt"].success, cells["bc_de"].success
            gap = f"{100 * (crr.mean - de.mean):+.0f} pts" if crr and de else "–"
            selection = [r.selection for r in self.runs if r.task == task and r.net == net
                         and r.method == "crr_gt" and r.selection is not None]  # fmt: skip
            shown_net = f"**{net}** (chosen)" if net == self.chosen else net
            lines.append(
                f"| {task} | {shown_net} | "
                + " | ".join(cells[m].text() for m in METHODS)
                + f" | {'–' if ratio is None else f'{ratio:.2f}'}"
                + f" | {'–' if ratio is None else ('yes' if ratio >= BAR else 'no')}"
                + f" | {gap} | 100% | "
                + (
                    f"{100 * mean_ci(selection).mean:.0f}% (n={len(selection)})"
                    if selection
                    else "–"
                )
                + " |"
            )
        return "\n".join(lines) + "\n"

    def pixel_markdown(self) -> str:
        """The pixel-policy table: CRR-GT on each frozen encoder's embedding against CRR-GT
        on features, a line per task, net size and pixel method with runs (``""``: none)."""
        lines = [
            "| task | net | encoder | CRR-GT, features | CRR-GT, pixels | pixels / features | "
            f"≥ {PIXEL_BAR}× |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        rows = [(key, method, cells) for key, cells in self.rows.items()
                for method in PIXEL_METHODS if method in cells]  # fmt: skip
        if not rows:
            return ""
        for (task, net), method, cells in rows:
            ratio = self.pixel_ratio(task, net, method)
            encoder = METHOD_LABELS[method].split("(")[-1].rstrip(")")
            lines.append(
                f"| {task} | {net} | {encoder} | {cells['crr_gt'].text()} | "
                f"{cells[method].text()} | {'–' if ratio is None else f'{ratio:.2f}'} | "
                f"{'–' if ratio is None else ('yes' if ratio >= PIXEL_BAR else 'no')} |"
            )
        return "\n".join(lines) + "\n"


def _with_found(listed: list, found: list) -> list:
    """The study's list, then what was found beyond it (a folder the study no longer names)."""
    return list(listed) + [item for item in found if item not in listed]


def capacity_table(root: str | Path) -> CapacityTable:
    """Reads the study under ``root`` into a :class:`CapacityTable`.

    Rows are the tasks and net sizes of ``study.json`` and any others found, each cell the
    mean and 95% Student-t interval over the seeds whose report evaluation is there, with
    the seeds that failed, are pending, or (by ``study.json``) were not run.

    Raises:
        ResultError: see :func:`collect_capacity_runs`.
    """
    runs, study = collect_capacity_runs(root)
    tasks = _with_found(study.get("tasks", []), sorted({r.task for r in runs}))
    nets = _with_found(study.get("nets", []), sorted({r.net for r in runs}, key=_net_order))
    seeds = _with_found(study.get("seeds", []), sorted({r.seed for r in runs}))
    rows: dict[tuple[str, str], dict[str, Cell]] = {}
    for task in tasks:
        for net in nets:
            cells = {}
            pixel = [m for m in PIXEL_METHODS
                     if any((r.task, r.net, r.method) == (task, net, m) for r in runs)]  # fmt: skip
            for method in (*METHODS, *pixel):
                mine = {r.seed: r for r in runs if (r.task, r.net, r.method) == (task, net, method)}
                done = sorted(s for s, r in mine.items() if r.status == "done")
                cells[method] = Cell(
                    success=mean_ci([mine[s].report for s in done]) if done else None,
                    done=done,
                    failed=sorted(s for s, r in mine.items() if r.status == "failed"),
                    pending=sorted(
                        s for s, r in mine.items() if r.status in ("trained", "running")
                    ),
                    not_run=sorted(s for s in seeds if s not in mine),
                )
            rows[task, net] = cells
    chosen, scores = choose_net(runs)
    return CapacityTable(rows=rows, chosen=chosen, scores=scores, runs=runs, study=study)


def _page(table: CapacityTable, root: Path, note: str | None) -> str:
    study = table.study
    report_seed = study.get("report_seed", REPORT_SEED)
    episodes = study.get("report_episodes", REPORT_EPISODES)
    selection_seed = study.get("selection_seed", "(unrecorded)")
    scores = ", ".join(
        f"{net} {'not scored yet' if s is None else f'{100 * s:.1f}%'}"
        for net, s in table.scores.items()
    )
    lines = ["# Capacity study", ""]
    if note:
        lines += [f"**{note}**", ""]
    lines += [
        f"Each cell: success of the final weights on {episodes} episodes of the report env "
        f"seed {report_seed} (`srl-eval`), mean ± the half-width of a two-sided 95% "
        "Student-t interval over seeds (none for one seed); the seeds that failed, are "
        f"pending or were not run are named. Training-time evaluations used the selection "
        f"env seed {selection_seed}; only they choose the net size. The expert (the scripted "
        f"policy) solves 100%. The bar: CRR-GT at least {BAR}× BC on all solved episodes "
        "with the same nets, and clearly above BC on D_E.",
        "",
        f"Width/depth rule: {WIDTH_RULE}. Scores: {scores or 'no CRR-GT run'}; "
        + (f"**chosen: {table.chosen}**." if table.chosen else "no net size is eligible yet."),
        "",
        table.markdown(),
    ]
    pixels = table.pixel_markdown()
    if pixels:
        encoders = study.get("encoders", {})
        described = [
            f"*{METHOD_LABELS[m].split('(')[-1].rstrip(')')}* (`{m}`): "
            + encoders.get(m, {}).get("description", "(unrecorded)")
            for m in PIXEL_METHODS if any(r.method == m for r in table.runs)
        ]  # fmt: skip
        lines += [
            "## Pixel policies: CRR-GT on a frozen encoder's embedding", "",
            "CRR-GT with `obs=embedding` (the cameras through a frozen pixel encoder whose "
            "embeddings of the dataset are cached once, with proprio) against CRR-GT on "
            "features, the same task, nets and report episodes. It counts at "
            f"{PIXEL_BAR}× the features figure or more. The encoders, one per task:", "",
            *(f"- {line}." for line in described), "",
            pixels,
        ]  # fmt: skip
    failures = failure_table(table.runs)
    if failures:
        episodes, seed = FAILURE_MODES["episodes"], FAILURE_MODES["seed"]
        lines += [
            "## Where the episodes fail", "",
            f"`python studies/failure_modes.py {root}`: each run's final weights on the first "
            f"{episodes} episodes of the report seed {seed}, with the simulator read after "
            "every step. Each episode counts once, at the furthest stage it reached: "
            "*solved*; *near* (the prop's root body came within 3 cm of the task's goal "
            "point); *moved* (the prop moved more than 1 cm); *untouched*. *Touched the "
            "prop*: episodes in which the arm or hand touched it (the paper tasks).", "",
            failures, "",
        ]  # fmt: skip
    failed = [r for r in table.runs if r.status == "failed"]
    if failed:
        lines += ["## Failed runs", ""]
        lines += [f"- `{r.path}`: {r.reason}" for r in failed]
        lines.append("")
    left_out = [r for r in table.runs if r.status != "failed" and r.reason]
    if left_out:
        lines += ["## Selection figures left out", ""]
        lines += [f"- `{r.path}`: {r.reason}" for r in left_out]
        lines.append("")
    starts = study.get("starts") or [{"command": "(no study.json)", "commit": None}]
    made = "; ".join(f"`{s['command']}` at commit `{s['commit']}`" for s in starts)
    lines += [f"Provenance: `srl-report --capacity {root}` over the runs of {made}.", ""]
    return "\n".join(lines)


def write_capacity_report(
    root: str | Path, out_dir: str | Path | None = None, *, note: str | None = None
) -> dict:
    """Writes ``capacity.md``, ``capacity.csv`` and ``capacity.json`` into ``out_dir``
    (default ``root``); returns their paths and the :class:`CapacityTable`.

    Examples::

        report = write_capacity_report("runs/capacity")
        report["table"].chosen, report["capacity_md"]
    """
    root = Path(root)
    table = capacity_table(root)
    out_dir = Path(out_dir) if out_dir is not None else root
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {f"capacity_{ext}": out_dir / f"capacity.{ext}" for ext in ("md", "csv", "json")}
    paths["capacity_md"].write_text(_page(table, root, note))
    records = table.records()
    with open(paths["capacity_csv"], "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(records[0]))
        writer.writeheader()
        writer.writerows(records)
    study = {k: v for k, v in table.study.items() if k != "jobs"}
    paths["capacity_json"].write_text(json.dumps({
        "rule": WIDTH_RULE, "chosen": table.chosen, "scores": table.scores, "bar": BAR,
        "study": study, "rows": records, "runs": [asdict(r) for r in table.runs],
    }, indent=1))  # fmt: skip
    for run in table.runs:
        if run.status == "failed":
            log.warning("failed: %s: %s", run.path, run.reason)
    return {**paths, "table": table}
