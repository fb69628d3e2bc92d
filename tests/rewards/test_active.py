"""Active annotation: the loop's invariants, the disagreement score, the choice, bad input."""

from __future__ import annotations

import pytest
import torch

import srl.rewards.active as active
from srl.config import compose, validate
from srl.data import TrajectoryDataset
from srl.data.annotate import SupervisionConfig, annotate
from srl.rewards.active import (
    annotate_actively,
    episode_disagreement,
    make_annotations,
    round_sizes,
    top_episodes,
)
from tests.rewards.toy import write_toy_dataset

#: 48 episodes of 10 rows, every other one successful (states >= 6): with reward_fraction
#: 0.75 and V 10%, D holds 36, V 4 (both classes at seeds 0 and 2) and D minus V 32.
EPISODES = [(10, 6) if i % 2 == 0 else (10, None) for i in range(48)]
#: A budget of 10 episodes in 3 rounds (4, 3, 3), a cheap ensemble of 2 TGR models.
LOOP = dict(episodes=10, rounds=3, ensemble=2, member_t0=5, member_steps=20, member_batch=32)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return write_toy_dataset(tmp_path_factory.mktemp("active") / "toy", EPISODES)


def base_of(toy, seed=0):
    return annotate(toy, probability=1.0, reward_fraction=0.75, validation_fraction=0.1, seed=seed)


@pytest.fixture(scope="module")
def base(toy):
    return base_of(toy)


@pytest.fixture(scope="module")
def solved(toy):
    ds = TrajectoryDataset(toy, with_ground_truth=True)
    return set(torch.nonzero(ds.episodes.get("gt_solved").reshape(-1)).reshape(-1).tolist())


@pytest.fixture(scope="module")
def runs(base):
    return {chooser: annotate_actively(base, chooser=chooser, **LOOP) for chooser in
            ("random", "disagreement")}  # fmt: skip


def shown(result) -> list[int]:
    return [i for entry in result.history for i in entry["shown"]]


# ---------------------------------------------------------------- the disagreement score
def test_round_sizes_split_the_budget():
    assert round_sizes(10, 4) == [3, 3, 2, 2]
    assert round_sizes(4, 4) == [1, 1, 1, 1] and round_sizes(7, 1) == [7]
    with pytest.raises(ValueError, match="rounds <= episodes"):
        round_sizes(3, 4)


def test_disagreement_is_the_largest_std_across_models_over_an_episodes_rows():
    # three models on 4 episodes of 2, 3, 1 and 2 rows
    scores = torch.tensor([
        [0.1, 0.1, 0.0, 0.3, 0.3, 0.5, 0.2, 0.9],
        [0.1, 0.1, 0.5, 0.3, 0.3, 0.5, 0.4, 0.9],
        [0.1, 0.1, 1.0, 0.3, 0.3, 0.5, 0.6, 0.9],
    ])  # fmt: skip
    d = episode_disagreement(scores, torch.tensor([2, 3, 1, 2]))
    expected = [0.0, (0.5 / 3) ** 0.5, 0.0, (0.08 / 3) ** 0.5]  # population std
    assert d.tolist() == pytest.approx(expected, abs=1e-6)
    ids = torch.tensor([10, 11, 12, 13])
    assert top_episodes(ids, d, 2).tolist() == [11, 13]
    assert top_episodes(ids, d, 3).tolist() == [11, 13, 10]  # a tie goes to the earlier id


def test_one_disputed_row_outranks_a_mild_dispute_over_a_whole_episode():
    # episode 0: 10 rows, one disputed (std 0.4); episode 1: 2 rows, both mildly (std 0.2)
    a, b = torch.zeros(12), torch.zeros(12)
    a[9], b[9] = 0.9, 0.1
    a[10:], b[10:] = 0.7, 0.3
    d = episode_disagreement(torch.stack([a, b]), torch.tensor([10, 2]))
    assert d.tolist() == pytest.approx([0.4, 0.2]) and top_episodes(torch.arange(2), d, 1) == 0


@pytest.mark.parametrize(
    "scores, lengths, match",
    [
        (torch.zeros(1, 4), torch.tensor([4]), r"K >= 2"),
        (torch.zeros(4), torch.tensor([4]), r"K >= 2"),
        (torch.zeros(2, 4), torch.tensor([2, 3]), "sum to the 4 rows"),
        (torch.zeros(2, 4), torch.tensor([4, 0]), "positive"),
    ],
)
def test_disagreement_refuses_bad_shapes(scores, lengths, match):
    with pytest.raises(ValueError, match=match):
        episode_disagreement(scores, lengths)


# ---------------------------------------------------------------- the loop
@pytest.mark.parametrize("chooser", ["random", "disagreement"])
def test_the_budget_is_shown_once_each_from_d_minus_v(runs, base, solved, chooser):
    result = runs[chooser]
    ids = shown(result)
    d = set(base.reward.tolist())
    v, policy = set(base.validation.tolist()), set(base.policy_only.tolist())
    assert len(ids) == len(set(ids)) == 10
    assert set(ids) <= d - v and not set(ids) & (v | policy)
    assert [len(e["shown"]) for e in result.history] == [4, 3, 3]
    a = result.annotations
    assert set(a.demos.tolist()) == set(ids) & solved  # D_E: the shown successes
    assert [e["demos"] for e in result.history][-1] == len(a.demos)
    # D = D_E + D_U + V, disjoint; D_U keeps the shown failures and everything unshown
    demos, unlabelled = set(a.demos.tolist()), set(a.unlabelled.tolist())
    assert demos | unlabelled | v == d and len(demos) + len(unlabelled) + len(v) == len(d)
    assert set(ids) - solved <= unlabelled
    assert set(a.demos_a.tolist()) | set(a.demos_b.tolist()) == demos
    assert set(a.unlabelled_a.tolist()) | set(a.unlabelled_b.tolist()) == unlabelled
    # the draw's D, V and policy half, and V's labels, are annotate's
    for name in ("reward", "validation", "policy_only", "validation_labels"):
        assert torch.equal(getattr(a, name), getattr(base, name))
    c = a.counts
    assert (c["annotated"], c["annotated_successful"], c["rounds"]) == (10, len(demos), 3)
    assert a.supervision == "episode" and len(a.labelled) == 0 and a.demo_labels is None


def test_random_and_disagreement_differ_only_in_the_choice(runs):
    rand, dis = runs["random"].history, runs["disagreement"].history
    assert rand[0]["shown"] == dis[0]["shown"]  # the same round 0
    assert [len(e["shown"]) for e in rand] == [len(e["shown"]) for e in dis]
    assert [e["chooser"] for e in rand] == ["random"] * 3
    assert (
        dis[0]["successes"] > 0 and [e["chooser"] for e in dis] == ["random"] + ["disagreement"] * 2
    )
    assert shown(runs["random"]) != shown(runs["disagreement"])
    for entry in dis[1:]:  # the chosen ones, most disputed first
        assert entry["disagreement"] == sorted(entry["disagreement"], reverse=True)


def test_deterministic_by_seed(toy, base, runs):
    for chooser in ("random", "disagreement"):
        again = annotate_actively(base_of(toy), chooser=chooser, **LOOP)
        assert again.history == runs[chooser].history
    other = annotate_actively(base_of(toy, seed=2), chooser="random", **LOOP)
    assert shown(other) != shown(runs["random"])


def test_disagreement_shows_the_episodes_the_ensemble_disputes_most(base, monkeypatch):
    # a fake ensemble that disputes the episodes by their id: later ids most
    monkeypatch.setattr(active, "_disagreement", lambda members, current, ids: ids.float())
    result = annotate_actively(base, chooser="disagreement", **LOOP)
    first = set(result.history[0]["shown"])
    remaining = sorted(set(base.reward.tolist()) - set(base.validation.tolist()) - first)
    assert result.history[1]["shown"] == remaining[::-1][:3]
    assert result.history[2]["shown"] == remaining[::-1][3:6]


def test_no_success_yet_keeps_choosing_at_random(base, monkeypatch):
    monkeypatch.setattr(active, "reveal_success", lambda base, ids: torch.zeros(len(ids)).bool())
    calls = []
    monkeypatch.setattr(active, "_disagreement", lambda *args: calls.append(1))
    result = annotate_actively(base, chooser="disagreement", **LOOP)
    assert [e["chooser"] for e in result.history] == ["random"] * 3 and not calls


def test_make_annotations_dispatches_on_the_kind(toy, base, runs):
    plain = make_annotations(toy, SupervisionConfig(probability=1.0, reward_fraction=0.75,
                             validation_fraction=0.1), seed=0)  # fmt: skip
    assert plain.history == [] and torch.equal(plain.annotations.demos, base.demos)
    cfg = SupervisionConfig(kind="active", reward_fraction=0.75, validation_fraction=0.1, **LOOP)
    result = make_annotations(toy, cfg, seed=0)
    assert result.history == runs["disagreement"].history


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"episodes": 0}, "supervision.episodes must be >= 1, got 0"),
        ({"episodes": 2, "rounds": 3}, "supervision.rounds=3 is more than supervision.episodes=2"),
        ({"ensemble": 1}, "supervision.ensemble must be >= 2, got 1"),
        ({"chooser": "uncertainty"}, "supervision.chooser='uncertainty' is not allowed"),
        ({"member": "sqil"}, "supervision.member='sqil' is not allowed"),
        ({"episodes": 33}, "supervision.episodes=33 is more than the 32 episodes of D minus V"),
    ],
)
def test_bad_input_is_refused_naming_the_key(base, kwargs, match):
    with pytest.raises(ValueError, match=match):
        annotate_actively(base, **{**LOOP, **kwargs})


@pytest.mark.parametrize(
    "override, match",
    [
        ("supervision.episodes=0", "supervision.episodes must be >= 1, got 0"),
        ("supervision.rounds=100", "supervision.rounds=100 is more than supervision.episodes"),
        ("supervision.ensemble=1", "supervision.ensemble must be >= 2"),
    ],
)
def test_the_config_refuses_bad_input_before_any_compute(override, match):
    cfg = compose(["task=box", "obs=features", "supervision=active", override])
    with pytest.raises(ValueError, match=match):
        validate(cfg)


def test_the_config_group_takes_the_tasks_t0_and_the_reward_obs():
    cfg = validate(compose(["task=insertion", "obs=features", "supervision=active"]))
    s = cfg["supervision"]
    assert (s.kind, s.member_t0, s.member_obs, s.chooser) == ("active", 250, "features",
                                                              "disagreement")  # fmt: skip
    assert s.result_tag() == ("active_disagreement", s.episodes)
    assert validate(compose(["supervision=episode"]))["supervision"].result_tag() == ("episode", 1)
