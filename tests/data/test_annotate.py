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


# ---------------------------------------------------------------- mixed supervision (ours)
def test_mixed_spends_the_episode_levels_cost_on_both_labels(mixed):
    ds = TrajectoryDataset(mixed, with_ground_truth=True)
    gt = ds.storage.get(slice(None)).get("gt_success").reshape(-1).float()
    episode = set(annotate(mixed, budget=8).demos.tolist())
    timestep = annotate(mixed, supervision="timestep", budget=8)
    none = annotate(mixed, supervision="mixed", budget=8, timestep_share=0.0)
    assert set(none.demos.tolist()) == episode and len(none.labelled) == 0
    assert none.counts["annotation_cost"] == len(episode)
    # all the cost on step labels at k = 8: the timestep level's D_0 (1/16 / 8 = 1/128)
    every = annotate(mixed, supervision="mixed", budget=8, timestep_share=1.0)
    assert every.labelled.tolist() == every.demos.tolist() == timestep.demos.tolist()
    # half the cost on step labels at k = 2: p = 1/8 for D_0, 1/4 for the episode labels
    half = annotate(mixed, supervision="mixed", budget=8, timestep_share=0.5, timestep_cost=2)
    demos, labelled = set(half.demos.tolist()), set(half.labelled.tolist())
    assert labelled <= demos <= episode and 0 < len(labelled) < len(demos)
    assert half.counts["annotation_cost"] == (len(demos) - len(labelled)) + 2 * len(labelled)
    assert torch.equal(half.demo_labels, gt[ds.episode_rows(half.labelled)])
    assert torch.equal(half.validation, timestep.validation)  # V whatever the supervision
    assert "with step labels (D_0; share 0.5 of the cost, k=2" in half.summary()


def test_mixed_annotations_save_and_load(mixed, tmp_path):
    a = annotate(mixed, supervision="mixed", budget=8, timestep_share=0.25, timestep_cost=4)
    a.save(tmp_path / "a.json")
    b = type(a).load(tmp_path / "a.json", mixed)
    assert torch.equal(a.labelled, b.labelled) and torch.equal(a.demo_labels, b.demo_labels)
    assert (b.timestep_share, b.timestep_cost, b.supervision) == (0.25, 4.0, "mixed")


@pytest.mark.parametrize("supervision", ["episode", "timestep"])
def test_annotations_of_an_older_srl_load_with_their_labelled_set(mixed, tmp_path, supervision):
    import json

    a = annotate(mixed, supervision=supervision, budget=8)
    saved = a.to_dict()
    for key in ("labelled", "timestep_share", "timestep_cost"):
        del saved[key]
    (tmp_path / "old.json").write_text(json.dumps(saved))
    b = type(a).load(tmp_path / "old.json", mixed)
    assert torch.equal(b.labelled, a.labelled) and b.timestep_share == a.timestep_share
    assert (b.demo_labels is None) == (supervision == "episode")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"timestep_share": 1.5}, r"timestep_share must lie in \[0, 1\], got 1.5"),
        ({"timestep_share": -0.1}, r"timestep_share must lie in \[0, 1\]"),
        ({"timestep_cost": 0}, "timestep_cost must be positive, got 0"),
        ({"timestep_cost": 0.5, "probability": 1.0}, r"draws with probability 1.5 > 1"),
    ],
)
def test_mixed_bad_arguments(mixed, kwargs, match):
    with pytest.raises(ValueError, match=match):
        annotate(mixed, supervision="mixed", **kwargs)


def test_supervision_record_keeps_the_paper_kinds_records():
    from srl.data.annotate import SupervisionConfig

    assert "timestep_share" not in SupervisionConfig(kind="episode").record()
    assert SupervisionConfig(kind="mixed", timestep_share=0.25).record()["timestep_share"] == 0.25
    with pytest.raises(ValueError, match=r"supervision.timestep_share must lie in \[0, 1\]"):
        SupervisionConfig(kind="mixed", timestep_share=2.0)


# ---------------------------------------------------------------- active annotation (ours)
def test_reveal_success_answers_for_d_minus_v_only(mixed):
    from srl.data.annotate import reveal_success

    a = annotate(mixed, budget=8, seed=3)
    rest = a.reward[~torch.isin(a.reward, a.validation)]
    assert reveal_success(a, rest[:6]).tolist() == [bool(i % 2) for i in rest[:6].tolist()]
    for outside in (a.validation[:1], a.policy_only[:1]):
        with pytest.raises(ValueError, match="not in D minus V"):
            reveal_success(a, outside)


def test_annotate_shown_makes_d_e_of_the_shown_successes(mixed):
    from srl.data.annotate import annotate_shown

    base = annotate(mixed, probability=1.0, seed=3)  # D_E: every success of D minus V
    rest = base.reward[~torch.isin(base.reward, base.validation)]
    every = annotate_shown(base, rest.flip(0), rounds=2)
    # shown everything, it is annotate's episode level at p = 1, halves included
    for name in ("demos", "unlabelled", "demos_a", "demos_b", "unlabelled_a", "unlabelled_b"):
        assert torch.equal(getattr(every, name), getattr(base, name)), name
    assert (every.counts["annotated"], every.counts["rounds"]) == (len(rest), 2)
    some = annotate_shown(base, rest[:10])
    assert some.demos.tolist() == [i for i in rest[:10].tolist() if i % 2]
    assert set(some.unlabelled.tolist()) == set(rest.tolist()) - set(some.demos.tolist())
    c = some.counts
    assert (c["annotated"], c["annotated_successful"], c["annotation_cost"]) == (10, 5, 10.0)
    assert c["demos_expected"] == pytest.approx(10 * int((rest % 2).sum()) / len(rest))
    assert some.probability == pytest.approx(10 / len(rest)) and some.supervision == "episode"
    with pytest.raises(ValueError, match="shown twice"):
        annotate_shown(base, torch.cat([rest[:3], rest[:1]]))
    with pytest.raises(ValueError, match="not in D minus V"):
        annotate_shown(base, base.validation)


def test_shown_annotations_save_and_load(mixed, tmp_path):
    from srl.data.annotate import Annotations, annotate_shown

    base = annotate(mixed, probability=1.0, seed=3)
    a = annotate_shown(base, torch.cat([base.demos[:2], base.unlabelled[:2]]), rounds=3)
    a.save(tmp_path / "a.json")
    b = Annotations.load(tmp_path / "a.json", mixed)
    assert torch.equal(a.demos, b.demos) and torch.equal(a.unlabelled, b.unlabelled)
    assert b.demos.tolist() == base.demos[:2].tolist() and b.counts["annotated"] == 4
    assert b.supervision == "episode" and b.demo_labels is None


def test_supervision_active_options_stay_out_of_the_other_kinds_records():
    from srl.data.annotate import ACTIVE_KEYS, SupervisionConfig

    for kind in ("episode", "timestep", "mixed"):
        assert not set(ACTIVE_KEYS) & set(SupervisionConfig(kind=kind).record())
    active = SupervisionConfig(kind="active", episodes=16, chooser="random")
    assert active.record()["episodes"] == 16 and "timestep_share" not in active.record()
    assert active.result_tag() == ("active_random", 16)
    assert active.result_fields() == {"supervision": "active_random", "budget": 16}
    assert active.kwargs()["supervision"] == "episode" and active.kwargs()["probability"] == 1.0
    for kwargs, match in (
        ({"episodes": 0}, "supervision.episodes must be >= 1, got 0"),
        ({"episodes": 3, "rounds": 4}, "supervision.rounds=4 is more than supervision.episodes=3"),
        ({"ensemble": 1}, "supervision.ensemble must be >= 2, got 1"),
        ({"chooser": "best"}, "supervision.chooser='best' is not allowed"),
    ):
        with pytest.raises(ValueError, match=match):
            SupervisionConfig(kind="active", **kwargs)
