"""``srl-study``: the reproduction study (the paper's Figs. 3-6 and supplementary studies),
started or continued with one command.

    srl-study                                  # every figure at scale=cpu, two jobs at a time
    srl-study --figures fig3 fig4              # some of them
    srl-study --dry-run                        # print the commands, run nothing
    srl-study --report-only                    # only the results pages, from the records
    srl-study --figures fig4 -- task=box seed=0   # extra overrides for every multirun

Each figure is one or more ``srl-pipeline -m experiment=<name>`` multiruns (their sweeps
are in ``conf/experiment/``) with ``pipeline.records=<records>/<figure>``: a finished cell
is recorded there (a folder git keeps), so the next run of the same command, in this
sitting or on a fresh machine, skips it, and an interrupted one resumes from its stage
cache and checkpoints. After each figure, ``srl-report`` writes its results page from the
records into ``<report dir>/<figure>/`` (a failed cell is listed as failed there). At
``--scale cpu`` the reward nets learn from pixels and the policies from features
(``obs=both``); ``--scale paper`` keeps the experiments' pixels throughout (a GPU cluster:
``-- hydra/launcher=slurm``). Before a figure's multiruns it writes its plan,
``<records>/<figure>/plan.json``: every cell of its sweeps (overrides after ``--`` on a
swept key narrow what runs, not the plan), which the report lists as done, failed or not
run. Last, ``<report dir>/claims.md``: the paper's five claims per task over Figs. 3 and 4
together (``srl-report --claims``). See docs/pipeline.md, "The study".
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

from srl.pipeline.plan import write_plan
from srl.report.plan import PLAN

__all__ = ["CLAIMS", "CLAIM_FIGURES", "FIGURES", "main", "study_commands"]

#: Figure -> the experiments (``conf/experiment/*.yaml``) whose runs make it, in order.
FIGURES: dict[str, tuple[str, ...]] = {
    "fig3": ("fig3_episode_level", "fig3_paper_crr"),
    "fig4": ("fig4_timestep_level",),
    "fig5": ("fig5_reward_vs_return",),
    "fig6": ("fig6_tgr_i_iterations",),
    "supp_crr_vs_d4pg": ("supp_crr_vs_d4pg",),
    "supp_budgets": ("supp_budgets",),
    "beyond_refinement": ("beyond_refinement",),  # ours: ORIL-i beside ORIL, TGR, TGR-i
    # ours: which episodes to annotate (disagreement against random), with GT once per seed
    "beyond_active": ("beyond_active", "beyond_active_gt"),
    # ours: episode and timestep labels together at equal cost, with GT once per seed
    "beyond_mixed": ("beyond_mixed", "beyond_mixed_gt"),
}


#: The figures whose runs the study's claims page reads together (``srl-report --claims``):
#: the episode-level and the timestep-level methods at 1x, each cell once.
CLAIM_FIGURES = ("fig3", "fig4")
#: The claims page's name among the figures' commands and in the report folder.
CLAIMS = "claims"


def scale_overrides(scale: str) -> list[str]:
    """``scale=<scale>``, and at ``cpu`` pixel rewards with feature policies (``obs=both``)."""
    return [f"scale={scale}"] + (["obs=both"] if scale == "cpu" else [])


def study_commands(
    figures: list[str],
    *,
    scale: str = "cpu",
    records: Path = Path("results/study"),
    report_dir: Path = Path("docs/results/study"),
    launcher: str = "parallel",
    extra: list[str] = (),
) -> list[tuple[str, list[str]]]:
    """``(figure, argv)`` of every command the study runs, in order: each experiment's
    multirun, then the figure's report."""
    python = sys.executable
    out = []
    for figure in figures:
        for experiment in FIGURES[figure]:
            out.append(
                (figure, [python, "-m", "srl.cli.pipeline", "-m", f"experiment={experiment}",
                          *scale_overrides(scale), f"hydra/launcher={launcher}",
                          f"pipeline.records={records / figure}", *extra])
            )  # fmt: skip
        out.append(
            (figure, [python, "-m", "srl.cli.report", str(records / figure),
                      "--out", str(report_dir / figure), "--skip-invalid"])
        )  # fmt: skip
    if any(figure in CLAIM_FIGURES for figure in figures):  # after them: it reads both
        out.append(
            (CLAIMS, [python, "-m", "srl.cli.report", "--claims",
                      *(str(records / f) for f in CLAIM_FIGURES),
                      "--out", str(report_dir / f"{CLAIMS}.md")])
        )  # fmt: skip
    return out


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="srl-study", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Overrides after -- go to every srl-pipeline multirun (e.g. -- task=box seed=0).",
    )  # fmt: skip
    parser.add_argument(
        "--figures", nargs="+", choices=list(FIGURES), default=list(FIGURES),
        help="the figures to run, in this order (default: all)",
    )  # fmt: skip
    parser.add_argument("--scale", default="cpu", help="cpu (default: obs=both) or paper")
    parser.add_argument(
        "--records", type=Path, default=Path("results/study"),
        help="the records' folder, one subfolder per figure (default: results/study)",
    )  # fmt: skip
    parser.add_argument(
        "--report-dir", type=Path, default=Path("docs/results/study"),
        help="where each figure's srl-report goes (default: docs/results/study)",
    )  # fmt: skip
    parser.add_argument(
        "--launcher", default="parallel",
        help="the Hydra launcher (default: parallel, two jobs at a time; basic: one)",
    )  # fmt: skip
    parser.add_argument("--dry-run", action="store_true", help="print the commands only")
    parser.add_argument(
        "--report-only", action="store_true", help="only the reports, from the records"
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    extra: list[str] = []
    if "--" in argv:
        extra = argv[argv.index("--") + 1 :]
        argv = argv[: argv.index("--")]
    args = _parser().parse_args(argv)
    commands = study_commands(
        args.figures, scale=args.scale, records=args.records, report_dir=args.report_dir,
        launcher=args.launcher, extra=extra,
    )  # fmt: skip
    if args.report_only:
        commands = [(f, c) for f, c in commands if c[2] == "srl.cli.report"]
    failed: list[str] = []
    planned: set[str] = set()
    for figure, command in commands:
        shown = shlex.join(["srl-study:", *command[2:]])
        print(shown, flush=True)
        if args.dry_run:
            continue
        reporting = command[2] == "srl.cli.report"
        read = CLAIM_FIGURES if figure == CLAIMS else (figure,)
        if reporting and not any(
            (args.records / f).is_dir() and any((args.records / f).rglob("result.json"))
            for f in read
        ):
            print(f"srl-study: {figure}: no finished cell in "
                  f"{', '.join(str(args.records / f) for f in read)} yet; no report",
                  flush=True)  # fmt: skip
            continue
        if figure == CLAIMS:
            args.report_dir.mkdir(parents=True, exist_ok=True)
        elif figure not in planned:  # every cell of its sweeps, for the report to list
            planned.add(figure)
            cells = write_plan(
                args.records / figure, figure, FIGURES[figure],
                [*scale_overrides(args.scale), *extra],
            )  # fmt: skip
            print(f"srl-study: {figure}: {len(cells)} cells planned "
                  f"({args.records / figure / PLAN})", flush=True)  # fmt: skip
        if reporting and figure != CLAIMS:
            (args.report_dir / figure).mkdir(parents=True, exist_ok=True)
        status = subprocess.run(command).returncode
        if status != 0:  # a failed cell fails its multirun; the other figures still run
            failed.append(f"{figure} ({shlex.join(command[2:5])}: exit {status})")
    if failed:
        print("srl-study: these did not finish cleanly (their failed cells are listed in "
              "the reports): " + "; ".join(failed), file=sys.stderr)  # fmt: skip
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
