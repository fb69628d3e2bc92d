"""``srl-report --annotations``: the scale's annotators on datasets, beside the paper's counts."""

from __future__ import annotations

import pytest

from srl.cli.report import main
from srl.data.annotate import annotate
from srl.jobs.annotations import annotation_counts, annotation_table
from tests.rewards.toy import write_toy_dataset

#: 16 successful episodes (positive from step 5 or 9), then 16 failures: 320 rows.
EPISODES = [(8, 5), (12, 9)] * 8 + [(10, None)] * 16


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return write_toy_dataset(tmp_path_factory.mktemp("annotations") / "toy", EPISODES)


def test_the_scale_decides_what_is_drawn(toy):
    cpu = annotation_counts([toy], scale="cpu", seeds=(0, 1))
    paper = annotation_counts([toy], scale="paper", seeds=(0,))
    assert [(r.task, r.seed) for r in cpu] == [("lift", 0), ("lift", 1)]
    assert cpu[0].probabilities == {"episode": 0.5, "timestep": 0.125}
    assert paper[0].probabilities == {"episode": 0.0625, "timestep": 0.0078125}
    for row in cpu:  # the draw is annotate's own with scale=cpu's settings, nothing else
        direct = annotate(toy, seed=row.seed, probability=0.5, validation_fraction=0.1)
        assert row.episode == direct.counts
    # V is 10% of D at cpu: 2 of D's 16 episodes
    assert cpu[0].episode["validation"] == 2 and cpu[0].episode["reward"] == 16


def test_table_shows_failed_draws_and_the_papers_counts(toy):
    rows = annotation_counts([toy], scale="cpu", seeds=(0,))
    # p = 1/8 of about 7 successes outside V: seed 0 draws none into D_0
    assert rows[0].episode and rows[0].timestep is None
    assert "no successful episode drawn" in rows[0].error
    rows[0].task = "box"  # the paper's column is read by task
    table = annotation_table(rows, scale="cpu")
    line = next(line for line in table.splitlines() if line.startswith("| box | 0 |"))
    assert "| failed |" in line and line.endswith("| 181 / 28 / 89 |")
    assert f"- box, seed 0: timestep: {rows[0].error.split('timestep: ')[1]}" in table


def test_cli_prints_the_table_and_refuses_a_missing_dataset(toy, tmp_path, capsys):
    assert main(["--annotations", str(toy), "--seeds", "0"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("Annotations at `scale=cpu` (budget 1x): D_E drawn with p = 0.5,")
    assert "| lift | 0 | 16 (" in out
    missing = tmp_path / "absent"
    assert main(["--annotations", str(toy), str(missing)]) == 2
    assert f"srl-report: {missing}: no such dataset directory" in capsys.readouterr().err
    assert main(["--annotations", str(toy), "--scale", "huge"]) == 2
    assert "srl-report: no scale 'huge'" in capsys.readouterr().err
