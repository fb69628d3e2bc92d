"""Every method's label scheme against labels computed by hand on the toy dataset.

Toy (tests/rewards/conftest.py): V = episode 5; D_E = episodes 0, 1, 2, 3, 4, 6, 7 of
lengths 8, 12, 8, 12, 8, 8, 12 (68 rows, the last 4 of each successful); D_U = the 8
failures of 10 rows (80 rows).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from srl.rewards import RewardConfig, T0Error, make_reward_method
from srl.rewards.methods import METHOD_CLASSES
from tests.rewards.conftest import EPISODES, starts

DEMOS = [0, 1, 2, 3, 4, 6, 7]
FAILURES = list(range(8, 16))


def rows_of(ids, keep=lambda t, n: True):
    out = []
    for i in ids:
        n = EPISODES[i][0]
        out += [starts()[i] + t for t in range(n) if keep(t, n)]
    return sorted(out)


def pools(method, annotations, **cfg):
    m = make_reward_method(RewardConfig(method=method, **cfg), progress=False)
    return {p.name: p for p in m.pools(annotations)}


def check(pool, rows, label):
    assert sorted(pool.rows.tolist()) == rows
    assert pool.targets.tolist() == [float(label)] * len(rows)


def test_toy_sets(toy):
    assert toy.validation.tolist() == [5]
    assert toy.demos.tolist() == DEMOS and toy.unlabelled.tolist() == FAILURES


def test_sqil_labels_and_lookup(toy):
    p = pools("sqil", toy)
    check(p["demos"], rows_of(DEMOS), 1)
    check(p["unlabelled"], rows_of(FAILURES), 0)
    model = make_reward_method(RewardConfig(method="sqil")).fit(toy)
    from tensordict import TensorDict

    td = TensorDict({"episode": torch.tensor([0, 5, 8, 7])}, batch_size=[4])
    assert model(td).reshape(-1).tolist() == [1.0, 0.0, 0.0, 1.0]


@pytest.mark.parametrize("regularizer", ["none", "pu", "nnpu"])
def test_oril_flat_labels(toy, regularizer):
    p = pools("oril", toy, regularizer=regularizer)
    assert set(p) == {"positive", "unlabelled"}
    check(p["positive"], rows_of(DEMOS), 1)
    check(p["unlabelled"], rows_of(FAILURES), 0)


def test_oril_trail_adds_early_frames(toy):
    p = pools("oril", toy, regularizer="trail", trail_frames=2)
    check(p["early_positive"], rows_of(DEMOS, lambda t, n: t < 2), 1)  # 14 rows
    check(p["early_unlabelled"], rows_of(FAILURES, lambda t, n: t < 2), 0)  # 16 rows
    assert len(p["early_positive"].rows) == 14 and len(p["early_unlabelled"].rows) == 16


def test_tgr_t0_as_a_step_index(toy):
    p = pools("tgr", toy, t0=3, t0_mode="step")
    check(p["demos_early"], rows_of(DEMOS, lambda t, n: t < 3), 0)  # 7 * 3 = 21 rows
    check(p["demos_late"], rows_of(DEMOS, lambda t, n: t >= 3), 1)  # 4 * 5 + 3 * 9 = 47
    check(p["unlabelled"], rows_of(FAILURES), 0)
    assert (len(p["demos_early"].rows), len(p["demos_late"].rows)) == (21, 47)


def test_tgr_t0_as_steps_before_the_end(toy):
    p = pools("tgr", toy, t0=4, t0_mode="end")
    check(p["demos_late"], rows_of(DEMOS, lambda t, n: t >= n - 4), 1)  # 28 rows
    check(p["demos_early"], rows_of(DEMOS, lambda t, n: t < n - 4), 0)  # 40 rows
    assert len(p["demos_late"].rows) == 28


def test_t0_beyond_every_episode_is_an_error(toy):
    with pytest.raises(T0Error, match="t0=12 .* beyond every demonstration: the longest has 12"):
        pools("tgr", toy, t0=12)
    with pytest.raises(T0Error, match="labels every step of every demonstration positive"):
        pools("tgr", toy, t0=12, t0_mode="end")


def test_sup_demo_balances_the_step_labels(toy_timestep):
    p = pools("sup_demo", toy_timestep)
    check(p["demos_pos"], rows_of(DEMOS, lambda t, n: t >= n - 4), 1)
    check(p["demos_neg"], rows_of(DEMOS, lambda t, n: t < n - 4), 0)
    unbalanced = pools("sup_demo", toy_timestep, balance=False)
    assert sorted(unbalanced["demos"].rows.tolist()) == rows_of(DEMOS)


def test_sup_and_flat_adds_flat_zeros_on_unlabelled(toy_timestep):
    p = pools("sup_and_flat", toy_timestep)
    assert set(p) == {"demos_pos", "demos_neg", "unlabelled"}
    check(p["demos_pos"], rows_of(DEMOS, lambda t, n: t >= n - 4), 1)
    check(p["unlabelled"], rows_of(FAILURES), 0)


def test_gt_learned_uses_the_true_labels_outside_v(toy):
    p = pools("gt", toy, learned=True)
    check(p["all_pos"], rows_of(DEMOS, lambda t, n: t >= n - 4), 1)
    check(p["all_neg"], sorted(rows_of(DEMOS, lambda t, n: t < n - 4) + rows_of(FAILURES)), 0)


@pytest.mark.parametrize("method", ["sup_demo", "sup_and_flat"])
def test_timestep_methods_refuse_episode_supervision(toy, method):
    with pytest.raises(ValueError, match=f"reward={method} needs supervision=timestep"):
        make_reward_method(RewardConfig(method=method)).fit(toy)


@pytest.mark.parametrize(
    "override, match",
    [
        ({"eta": 1.0}, r"reward.eta must lie in \(0, 1\), got 1.0"),
        ({"eta": 0.0}, r"reward.eta must lie in \(0, 1\)"),
        ({"method": "gail"}, "reward.method='gail' is not allowed; choose one of: tgr_i"),
        ({"t0_mode": "time"}, "reward.t0_mode='time' is not allowed"),
        ({"combine": "max"}, "reward.combine='max' is not allowed; choose one of: mean, distill"),
        ({"regularizer": "l2"}, "reward.regularizer='l2' is not allowed"),
        ({"metric": "accuracy"}, "reward.metric='accuracy' is not allowed"),
    ],
)
def test_bad_config(override, match):
    with pytest.raises(ValueError, match=match):
        RewardConfig(**override)


def test_every_method_has_a_class():
    from srl.rewards import METHODS

    assert sorted(METHOD_CLASSES) == sorted(METHODS)


def test_sup_and_flat_weighs_its_flat_term(toy_timestep):
    p = pools("sup_and_flat", toy_timestep, flat_weight=0.25)
    assert (p["unlabelled"].weight, p["demos_pos"].weight, p["demos_neg"].weight) == (
        0.25,
        1.0,
        1.0,
    )


#: The paper's numbered equations each method's label scheme makes (the paper numbers
#: (1) SQIL, (2) flat BCE, (3)-(4) TGR, (5)-(6) TGR-i, (7) L_sup, (8) sup-and-flat).
PAPER_EQUATIONS = {
    "sqil": "eq. 1",
    "oril": "eq. 2",
    "tgr": "eq. 3-4",
    "tgr_i": "eq. 5-6",
    "sup_demo": "eq. 7",
    "sup_and_flat": "eq. 8",
}


@pytest.mark.parametrize("method", sorted(PAPER_EQUATIONS))
def test_methods_cite_the_papers_equation_numbers(method):
    eq = PAPER_EQUATIONS[method]
    assert f"({eq}" in METHOD_CLASSES[method].__doc__.splitlines()[0]
    conf = Path(__file__).resolve().parents[2] / "conf" / "reward" / f"{method}.yaml"
    assert f"({eq}" in conf.read_text().splitlines()[0]


def test_constant_is_one_everywhere(toy):
    p = pools("constant", toy)
    check(p["all"], rows_of(DEMOS + FAILURES), 1)
    from tensordict import TensorDict

    model = make_reward_method(RewardConfig(method="constant")).fit(toy)
    td = TensorDict({"episode": torch.tensor([0, 5, 8, 99])}, batch_size=[4])
    assert model(td).shape == (4, 1) and model(td).reshape(-1).tolist() == [1.0] * 4


def test_gt_demos_is_the_truth_on_d_e_and_zero_elsewhere(toy, tmp_path):
    from srl.rewards import RewardRelabel, load_reward_model

    p = pools("gt_demos", toy)
    positive = rows_of(DEMOS, keep=lambda t, n: t >= n - 4)  # each success's last 4 rows
    assert sorted(p["demos"].rows.tolist()) == rows_of(DEMOS)
    got = dict(zip(p["demos"].rows.tolist(), p["demos"].targets.tolist(), strict=True))
    assert [r for r, label in got.items() if label == 1.0] == positive
    check(p["unlabelled"], rows_of(FAILURES), 0)
    model = make_reward_method(RewardConfig(method="gt_demos")).fit(toy)
    model.save(tmp_path / "model.pt")  # and back, as srl-reward's reward_model.pt
    relabel = RewardRelabel(load_reward_model(tmp_path / "model.pt"))
    from srl.rewards.relabel import source_for

    rewards = relabel.relabel(source_for(relabel, toy.dataset)).reshape(-1)
    # V's episode 5 is successful, but outside D_E: 0 there, as on every failure
    assert rewards.nonzero().reshape(-1).tolist() == positive


def mixed_toy(toy_timestep, labelled):
    """The toy's annotations as ``mixed`` supervision: ``labelled`` of D_E with step labels."""
    import dataclasses

    from srl.rewards.ground_truth import row_labels

    ids = torch.tensor(labelled, dtype=torch.int64)
    rows = toy_timestep.rows(ids)
    return dataclasses.replace(
        toy_timestep, supervision="mixed", labelled=ids, timestep_share=0.5,
        demo_labels=row_labels(toy_timestep.dataset, rows),
    )  # fmt: skip


def test_tgr_and_sup_reads_both_kinds_of_label(toy_timestep):
    a = mixed_toy(toy_timestep, [0, 1])
    p = pools("tgr_and_sup", a, t0=2, t0_mode="end")
    assert set(p) == {"demos_early", "demos_late", "demos_pos", "demos_neg", "unlabelled"}
    episode_only = [2, 3, 4, 6, 7]
    check(p["demos_late"], rows_of(episode_only, lambda t, n: t >= n - 2), 1)
    check(p["demos_early"], rows_of(episode_only, lambda t, n: t < n - 2), 0)
    check(p["demos_pos"], rows_of([0, 1], lambda t, n: t >= n - 4), 1)
    check(p["demos_neg"], rows_of([0, 1], lambda t, n: t < n - 4), 0)
    check(p["unlabelled"], rows_of(FAILURES), 0)


def test_tgr_and_sup_is_tgr_or_sup_and_flat_under_the_papers_supervisions(toy, toy_timestep):
    def as_lists(ps):
        return {k: (sorted(v.rows.tolist()), v.targets.tolist()) for k, v in ps.items()}

    assert as_lists(pools("tgr_and_sup", toy, t0=3)) == as_lists(pools("tgr", toy, t0=3))
    assert as_lists(pools("tgr_and_sup", toy_timestep, t0=3)) == as_lists(
        pools("sup_and_flat", toy_timestep)
    )


@pytest.mark.parametrize("method", ["sup_demo", "sup_and_flat"])
def test_step_label_methods_refuse_a_mix_without_step_labels(toy_timestep, method):
    a = mixed_toy(toy_timestep, [])
    with pytest.raises(
        ValueError, match="needs episodes with per-step labels .* raise supervision"
    ):
        make_reward_method(RewardConfig(method=method)).fit(a)
    assert len(pools(method, mixed_toy(toy_timestep, [6]))["demos_pos"].rows) == 4
