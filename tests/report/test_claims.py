"""The paper's claims from a study's runs: each verdict where the numbers put it."""

from __future__ import annotations

from pathlib import Path

from srl.report import build_report
from srl.report.claims import MATCH_MARGIN, claim_cells, claim_runs, claims_markdown
from srl.report.results import parse_result
from tests.report.synthetic import result, write


def runs_of(levels: dict[str, list[float]], task="box", agent="crr_mc", budget=1):
    """One run per (method, seed) with the given final success rates."""
    out = []
    for method, values in levels.items():
        supervision = "timestep" if method.startswith("sup") else "episode"
        for seed, success in enumerate(values):
            data = result(task=task, method=method, seed=seed, supervision=supervision,
                          budget=budget, final_success=success)  # fmt: skip
            data["agent"] = "bc" if method == "bc" else agent
            out.append(parse_result(data, Path(f"{task}/{method}/{seed}/result.json")))
    return out


def verdicts(runs):
    return {c.claim: c.verdict for c in claim_cells(runs)}


def test_clear_numbers_give_clear_verdicts():
    runs = runs_of({
        "bc": [0.10, 0.12, 0.08], "sqil": [0.20, 0.22, 0.18],
        "oril": [0.50, 0.52, 0.48], "tgr": [0.55, 0.57, 0.53], "tgr_i": [0.60, 0.62, 0.58],
        "sup_demo": [0.30, 0.32, 0.28], "sup_and_flat": [0.62, 0.64, 0.60],
    })  # fmt: skip
    got = verdicts(runs)
    assert got[1] == got[2] == got[3] == got[4] == "holds"
    (cell,) = [c for c in claim_cells(runs) if c.claim == 1]
    assert cell.text.startswith("tgr_i − bc: +50 pts [")  # the best learned method, named


def test_reversed_numbers_fail_and_overlapping_ones_are_noise():
    runs = runs_of({
        "bc": [0.60, 0.62, 0.58], "sqil": [0.20, 0.22, 0.18], "oril": [0.30, 0.31, 0.29],
        "tgr": [0.70, 0.72, 0.68], "tgr_i": [0.40, 0.42, 0.38],
        "sup_demo": [0.20, 0.60, 0.40], "sup_and_flat": [0.30, 0.70, 0.45],
    })  # fmt: skip
    got = verdicts(runs)
    assert got[1] == "holds"  # tgr, the best learned, beats BC and SQIL clearly
    assert got[2] == "within noise"  # sup-and-flat above sup-demo on average, inside the spread
    assert got[3] == "fails"  # TGR-i 30 points under TGR, well past the margin
    assert got[4] == "within noise"  # TGR-i 3 points under a wide sup-and-flat


def test_as_good_claims_allow_the_margin():
    a = 0.50
    b = a + MATCH_MARGIN / 2  # TGR-i half the margin below sup-and-flat, tight seeds
    runs = runs_of({"tgr_i": [a, a + 0.01, a - 0.01], "sup_and_flat": [b, b + 0.01, b - 0.01]})
    assert verdicts(runs)[4] == "holds"


def test_missing_methods_and_single_seeds_are_said():
    got = verdicts(runs_of({"tgr_i": [0.5], "bc": [0.1]}))
    assert got[1] == "not run"  # no SQIL
    assert got[2] == "not run" and got[5] == "too few seeds"
    cells = {c.claim: c for c in claim_cells(runs_of({"tgr_i": [0.5], "sup_and_flat": [0.4]}))}
    assert cells[4].verdict == "too few seeds" and "(n=1, 1)" in cells[4].text


def test_side_comparisons_and_other_budgets_are_left_out():
    study = runs_of({"tgr_i": [0.6, 0.62, 0.58], "sup_and_flat": [0.2, 0.22, 0.18]})
    d4pg = runs_of({"tgr_i": [0.0, 0.01, 0.02]}, agent="d4pg")
    budget8 = runs_of({"sup_and_flat": [0.9, 0.91, 0.92]}, budget=8)
    assert verdicts(study + d4pg + budget8)[4] == verdicts(study)[4] == "holds"


def test_the_report_has_the_claims_table(tmp_path):
    for seed in (0, 1, 2):
        for method in ("bc", "sqil", "oril", "tgr", "tgr_i"):
            write(tmp_path / "runs", f"box-{method}-{seed}", result(method=method, seed=seed))
    report = build_report(tmp_path / "runs", tmp_path / "out")
    text = report["report_md"].read_text()
    assert "## The paper's claims" in text
    assert "| 1. Offline RL with learnt rewards outperforms BC" in text
    assert claims_markdown(report["rows"][0].runs).startswith("| claim | box |")


def test_claim_5_reads_learned_rewards_only():
    """SQIL's lookup, constant and gt_demos score V by the labels, not by a model: four
    learned-reward runs make claim 5's r, whatever those add."""
    learned = runs_of({"tgr": [0.2, 0.4], "oril": [0.3, 0.5]})
    fixed = []
    for method in ("sqil", "constant", "gt_demos"):
        data = result(method="tgr", final_success=0.9) | {"method": method}
        data["reward_quality"] = {k: 0.04 for k in data["reward_quality"]}
        fixed.append(parse_result(data, Path(f"box/{method}/0/result.json")))
    (alone,) = [c for c in claim_cells(learned) if c.claim == 5]
    (mixed,) = [c for c in claim_cells(learned + fixed) if c.claim == 5]
    assert "over 4 runs" in alone.text and mixed.text == alone.text
    assert "(4 needed)" in [c for c in claim_cells(learned[:3] + fixed) if c.claim == 5][0].text


def test_claims_read_one_relabelling_of_the_learned_rewards():
    """Learned rewards run both as R and as [R >= 0.5]: the claims read the most common
    relabelling (or the one asked for), never a mean over both; SQIL (a {0, 1} reward no
    threshold changes) and BC count under either."""
    base = runs_of({"bc": [0.1, 0.12, 0.08], "sqil": [0.2, 0.22, 0.18]})
    plain = runs_of({"tgr": [0.0, 0.01, 0.02]})
    thresholded = []
    for seed, success in enumerate([0.5, 0.52, 0.48, 0.5]):
        data = result(method="tgr", seed=seed, final_success=success) | {
            "threshold": 0.5,
            "agent": "crr_mc",
        }
        thresholded.append(parse_result(data, Path(f"box/tgr-t/{seed}/result.json")))
    assert {r.relabel for r in thresholded} == {"[R>=0.5]"}
    (cell,) = [c for c in claim_cells(base + plain + thresholded) if c.claim == 1]
    assert cell.verdict == "holds" and cell.text.startswith("tgr − bc: +40 pts")  # 0.5 − 0.1
    (cell,) = [c for c in claim_cells(base + plain + thresholded, relabel="R") if c.claim == 1]
    assert cell.verdict == "fails"
    with_sqil = [r.method for r in claim_runs(base + thresholded)]
    assert with_sqil.count("sqil") == 3 and with_sqil.count("bc") == 3
    claimed = claim_runs(base + plain + thresholded)
    assert claim_runs(claimed) == claimed  # the report filters once and reads the cells of that


def test_a_threshold_outside_0_1_is_refused():
    import pytest

    from srl.report.results import ResultError

    for bad in (0.0, 1.0, 1.5, "0.5"):
        with pytest.raises(ResultError, match="'threshold'"):
            parse_result(result() | {"threshold": bad}, Path("r/result.json"))


def test_the_episode_level_claims_compare_with_bc_on_d_e_not_figure_4s_bc():
    fig3 = runs_of({"bc": [0.10, 0.12, 0.08], "sqil": [0.10, 0.12, 0.08],
                    "tgr": [0.30, 0.32, 0.28]})  # fmt: skip
    fig4_bc = []  # BC of the timestep-level cells: other annotations, here far better
    for run in runs_of({"bc": [0.90, 0.92, 0.88]}):
        data = result(method="bc", seed=run.seed, supervision="timestep", final_success=0.9)
        data["agent"] = "bc"
        fig4_bc.append(parse_result(data, Path(f"fig4/bc/{run.seed}/result.json")))
    assert verdicts(fig3 + fig4_bc)[1] == verdicts(fig3)[1] == "holds"


def test_the_study_claims_page_reads_figures_3_and_4_together(tmp_path, capsys):
    from srl.cli.report import main as report_main
    from srl.report import claims_page

    fig3, fig4 = tmp_path / "fig3", tmp_path / "fig4"
    for seed in (0, 1, 2):
        for method, success in (("bc", 0.1), ("sqil", 0.1), ("tgr_i", 0.6)):
            data = result(method=method, seed=seed, final_success=success + 0.01 * seed)
            data["agent"] = "bc" if method == "bc" else "crr_mc"
            write(fig3, f"{method}-{seed}", data)
        data = result(method="sup_and_flat", seed=seed, supervision="timestep",
                      final_success=0.61 + 0.01 * seed)  # fmt: skip
        data["agent"] = "crr_mc"
        write(fig4, f"saf-{seed}", data)
    (fig4 / "bad" / "gt").mkdir(parents=True)
    (fig4 / "bad" / "gt" / "result.json").write_text("{")
    page = claims_page([fig3, fig4, tmp_path / "fig9"])
    assert page.startswith("# The paper's claims over the study")
    assert (
        f"`{fig3}`: 9 runs; `{fig4}`: 3 runs, 1 invalid skipped; `{tmp_path / 'fig9'}`: no records yet"
        in page
    )
    row4 = next(line for line in page.splitlines() if line.startswith("| 4."))
    assert "**holds**: tgr_i − sup_and_flat: -1 pts" in row4  # the two figures' methods, together
    assert "Provenance: `srl-report --claims " in page
    # the CLI writes it; nothing valid anywhere is refused, naming the folders
    out = tmp_path / "pages" / "claims.md"
    assert report_main(["--claims", str(fig3), str(fig4), "--out", str(out)]) == 0
    assert out.read_text().split("\n", 2)[2].startswith("# The paper's claims over the study")
    assert report_main(["--claims", str(tmp_path / "fig9")]) == 2
    assert "no valid result.json under" in capsys.readouterr().err


def test_the_context_table_gives_each_tasks_ceiling_references_and_reward_quality():
    from srl.report.claims import context_table

    runs = runs_of({"gt": [0.2, 0.3, 0.25], "bc": [0.0, 0.02, 0.04], "tgr": [0.1]})
    runs += runs_of({"gt": [0.5]}, task="slide")
    table = context_table(runs)
    box = next(line for line in table.splitlines() if line.startswith("| box |"))
    assert box.startswith("| box | 25% ± 12 (n=3) | 2% ± 5 (n=3) | not run | tgr 10% (n=1) (")
    assert "| slide | 50% (n=1) | not run | not run | none run |" in table
