"""The annotation simulator: hand-computed counts, the sets' invariants, seeds, errors."""

from __future__ import annotations

import logging

import pytest
import torch

from srl.data import TrajectoryDataset
from srl.data.annotate import AnnotationError, annotate
from tests.rewards.toy import write_toy_dataset


@pytest.fixture(scope="module")
def all_solved(tmp_path_factory):
    """8 successful episodes of 10 rows; states >= 7 succeed, so rows 6..9 are positive."""
    return write_toy_dataset(tmp_path_factory.mktemp("annot") / "solved", [(10, 7)] * 8)


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    """240 short episodes, odd ones successful (row 2 of 3 positive), even ones failed."""
    episodes = [(3, 3) if i % 2 else (3, None) for i in range(240)]
    return write_toy_dataset(tmp_path_factory.mktemp("annot") / "mixed", episodes)


def sets(a):
    return {k: set(getattr(a, k).tolist()) for k in ("reward", "policy_only", "demos",
            "validation", "unlabelled", "demos_a", "demos_b", "unlabelled_a", "unlabelled_b")}  # fmt: skip


def test_hand_computed_counts(all_solved):
    a = annotate(all_solved, probability=1.0, reward_fraction=1.0, validation_fraction=0.25)
    c = a.counts
    # D = all 8; V = round(0.25 * 8) = 2; every other successful episode is drawn.
    assert (c["reward"], c["validation"], c["demos"], c["unlabelled"]) == (8, 2, 6, 0)
    assert (c["demo_steps"], c["validation_steps"], c["validation_positive_steps"]) == (60, 20, 8)
    assert (c["demos_a"], c["demos_b"]) == (3, 3)
    assert a.validation_labels.tolist() == [0.0] * 6 + [1.0] * 4 + [0.0] * 6 + [1.0] * 4
    assert c["demos_expected"] == 6.0
    assert a.demo_labels is None  # episode level: no step labels


def test_timestep_labels_are_the_ground_truth_of_the_next_state(all_solved):
    a = annotate(all_solved, supervision="timestep", probability=1.0, reward_fraction=1.0,
                 validation_fraction=0.25)  # fmt: skip
    assert a.demo_labels.tolist() == ([0.0] * 6 + [1.0] * 4) * 6
    t, length = a.step_index(a.demos)
    assert t.tolist() == list(range(10)) * 6 and length.tolist() == [10] * 60


def test_sets_partition_d_and_respect_success(mixed):
    ds = TrajectoryDataset(mixed, with_ground_truth=True)
    solved = ds.episodes.get("gt_solved").reshape(-1)
    for supervision in ("episode", "timestep"):
        a = annotate(mixed, supervision=supervision, budget=8, seed=3)
        s = sets(a)
        assert s["reward"] | s["policy_only"] == set(range(240))
        assert not s["reward"] & s["policy_only"]
        assert len(s["reward"]) == 120 and len(s["validation"]) == 3  # 2.5% of 120
        assert s["demos"] | s["validation"] | s["unlabelled"] == s["reward"]
        assert not (s["demos"] & s["validation"] or s["demos"] & s["unlabelled"])
        assert not s["validation"] & s["unlabelled"]
        assert all(bool(solved[i]) for i in s["demos"])
        assert s["demos_a"] | s["demos_b"] == s["demos"] and not s["demos_a"] & s["demos_b"]
        assert s["unlabelled_a"] | s["unlabelled_b"] == s["unlabelled"]
        assert abs(len(s["demos_a"]) - len(s["demos_b"])) <= 1
        rows = ds.episode_rows(a.validation)
        gt = ds.storage.get(slice(None)).get("gt_success").reshape(-1).float()
        assert torch.equal(a.validation_labels, gt[rows])


def test_budgets_nest_and_timestep_is_inside_episode_level(mixed):
    demos = {b: set(annotate(mixed, budget=b).demos.tolist()) for b in (1, 2, 4, 8)}
    assert demos[1] <= demos[2] <= demos[4] <= demos[8]
    # 8x draws with p = 1/2: about half of the ~58 successful episodes outside V.
    assert 15 <= len(demos[8]) <= 45
    timestep = annotate(mixed, supervision="timestep", budget=8)
    assert 1 <= len(timestep.demos) and set(timestep.demos.tolist()) <= demos[8]
    # V is drawn before D_E: the same for every supervision and budget.
    assert torch.equal(annotate(mixed, budget=1).validation, timestep.validation)


def test_deterministic_by_seed(mixed):
    one, two = annotate(mixed, budget=8, seed=5), annotate(mixed, budget=8, seed=5)
    assert sets(one) == sets(two)
    assert sets(annotate(mixed, budget=8, seed=6)) != sets(one)


def test_summary_is_logged_with_the_counts(mixed, caplog):
    with caplog.at_level(logging.INFO, logger="srl.data.annotate"):
        a = annotate(mixed, budget=8)
    assert f"D_E={a.counts['demos']} episodes" in caplog.text
    assert "D=120 (60 successful)" in caplog.text and "V=3 episodes" in caplog.text
    assert a.to_dict()["demos"] == a.demos.tolist()


def test_no_demonstration_drawn_names_the_counts_and_the_fix(tmp_path):
    tiny = write_toy_dataset(tmp_path / "tiny", [(4, 3), (4, None), (4, 3), (4, 3)])
    with pytest.raises(AnnotationError, match=r"no successful episode drawn into D_E") as info:
        annotate(tiny, supervision="timestep", validation_fraction=0.5)
    text = str(info.value)
    assert "D holds 2 of the dataset's 4 episodes" in text and "0.0078" in text
    assert "supervision.budget" in text and "scale=cpu" in text


def test_validation_without_both_classes_is_refused(tmp_path):
    failures = write_toy_dataset(tmp_path / "fail", [(4, 2)] + [(4, None)] * 7)
    with pytest.raises(AnnotationError, match="V's .* successful steps"):
        annotate(failures, probability=1.0, reward_fraction=1.0, validation_fraction=0.1, seed=1)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"supervision": "sketch"}, "supervision='sketch' is not allowed"),
        ({"budget": 3}, "budget=3 is not allowed; choose one of: 1, 2, 4, 8"),
        ({"probability": 0.0}, r"probability must lie in \(0, 1\]"),
        ({"validation_fraction": 1.0}, r"validation_fraction must lie in \(0, 1\)"),
    ],
)
def test_bad_arguments(all_solved, kwargs, match):
    with pytest.raises(ValueError, match=match):
        annotate(all_solved, **kwargs)
