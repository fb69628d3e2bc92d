"""Training: balanced batches, losses, V-based selection and early stopping, checkpoints,
TGR-i's halves never leaking (a model never trains on labels it produced) and its
per-iteration report, and results pinned against the code before issue 16's refactor."""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import pytest
import torch

import srl.rewards.training as training
from srl.metrics import RewardQuality, select_best
from srl.rewards import (
    NetReward,
    Pool,
    RewardConfig,
    RewardRelabel,
    RowCache,
    T0Error,
    TrainSettings,
    make_reward_method,
)
from srl.rewards.losses import nnpu_loss, pu_loss, trail_loss, weighted_bce
from srl.rewards.methods import QUALITY_KEYS, validation_quality
from srl.rewards.pools import PoolSampler, split_by_label
from srl.rewards.training import train_reward
from tests.rewards.toy import FEATURES_DIM

FAST = dict(progress=False, steps=60, batch_size=24)


def test_split_by_label_gives_each_class_its_own_pool():
    rows, targets = torch.arange(100), torch.zeros(100)
    targets[[3, 50]] = torch.tensor([1.0, 0.75])
    pos, neg = split_by_label("d", rows, targets)
    assert (pos.name, pos.rows.tolist(), pos.targets.tolist()) == ("d_pos", [3, 50], [1.0, 0.75])
    assert neg.name == "d_neg" and len(neg.rows) == 98
    assert [p.name for p in split_by_label("d", rows, torch.zeros(100))] == ["d_neg"]


def test_batches_draw_equally_from_every_pool(toy):
    cache = RowCache(toy.dataset, toy.rows(toy.reward), ("features", "proprio"))
    pools = split_by_label("d", torch.arange(100), (torch.arange(100) < 2).float())
    pools.append(Pool("u", torch.arange(100, 150), torch.zeros(50)))
    seen = []

    def spy(batch):
        seen.append({name: (len(lg), tg.tolist()) for name, (lg, tg) in batch.items()})
        return weighted_bce({p.name: 1.0 for p in pools})(batch)

    model = NetReward("features", features_dim=FEATURES_DIM)
    train_reward(model, pools, cache=cache, settings=TrainSettings(steps=3, batch_size=31,
                 progress=False), loss_fn=spy)  # fmt: skip
    assert len(seen) == 3
    for batch in seen:
        assert {k: n for k, (n, _) in batch.items()} == {"d_pos": 11, "d_neg": 10, "u": 10}
        assert set(batch["d_pos"][1]) == {1.0} and set(batch["d_neg"][1]) == {0.0}


def test_losses_by_hand():
    zero = torch.zeros(4)  # R = 1/2 everywhere: every cross-entropy is log 2
    batch = {"positive": (zero, torch.ones(4)), "unlabelled": (zero, torch.zeros(4))}
    log2 = math.log(2)
    assert float(pu_loss(0.3)(batch)[0]) == pytest.approx(0.3 * log2 + log2 - 0.3 * log2)
    assert float(weighted_bce({"positive": 2.0, "unlabelled": 1.0})(batch)[0]) == pytest.approx(
        3 * log2
    )
    # nnPU: a negative risk below -beta is pushed back up (the step descends -risk).
    confident = {"positive": (torch.full((4,), 5.0), torch.ones(4)), "unlabelled": (zero, zero)}
    risk = float(nnpu_loss(0.9)(confident)[1]["negative_risk"])
    assert risk < 0 and float(nnpu_loss(0.9)(confident)[0]) == pytest.approx(-risk)
    # TRAIL: separable early frames (accuracy 1) subtract the constraint's cross-entropy.
    early = {
        "early_positive": (torch.full((2,), 3.0), None),
        "early_unlabelled": (torch.full((2,), -3.0), None),
    }
    total, logs = trail_loss(1.0)({**batch, **early})
    sep = -math.log(torch.sigmoid(torch.tensor(3.0)).item()) * 2
    assert logs["trail_accuracy"] == 1.0 and float(total) == pytest.approx(2 * log2 - sep, rel=1e-5)


@pytest.mark.parametrize("eta", [0.0, 1.0, -0.2, 1.5])
def test_pu_losses_refuse_a_prior_outside_0_1(eta):
    for make in (pu_loss, nnpu_loss):
        with pytest.raises(ValueError, match=r"eta must lie in \(0, 1\)"):
            make(eta)


def test_learns_the_toy_reward_and_selects_on_v(toy_timestep, tmp_path):
    cfg = RewardConfig(method="sup_and_flat", eval_every=20, patience=0)
    method = make_reward_method(cfg, progress=False, steps=200, batch_size=48, out_dir=tmp_path)
    model = method.fit(toy_timestep)
    result = method.reports[0].result
    assert result.best_value == pytest.approx(1.0)  # features[0] is the success itself
    assert [h["step"] for h in result.history] == list(range(20, 201, 20))
    assert (
        result.best_step == result.history[[h["auc_pr"] for h in result.history].index(1.0)]["step"]
    )
    assert (tmp_path / "checkpoints" / "sup_and_flat.pt").exists()
    assert not model.training


def test_early_stopping_and_resume(toy, tmp_path):
    cache = RowCache(toy.dataset, toy.rows(toy.reward), ("features", "proprio"))
    pools = [
        Pool("e", toy.rows(toy.demos), torch.ones(68)),
        Pool("u", toy.rows(toy.unlabelled), torch.zeros(80)),
    ]
    validation = (toy.rows(toy.validation), toy.validation_labels)
    settings = TrainSettings(steps=400, batch_size=16, eval_every=10, patience=2, lr=0.0,
                             progress=False, checkpoint=tmp_path / "c.pt")  # fmt: skip
    model = NetReward("features", features_dim=FEATURES_DIM)
    result = train_reward(model, pools, cache=cache, settings=settings, validation=validation)
    # lr = 0: nothing improves after the first evaluation, so it stops after 2 more.
    assert result.stopped_early and result.steps_done == 30 and result.best_step == 10
    resumed = train_reward(model, pools, cache=cache, settings=settings, validation=validation)
    # Resumed from the checkpoint: it had stopped early, so it stays stopped.
    assert resumed.history == result.history and resumed.steps_done == 30 and resumed.stopped_early
    more = TrainSettings(**{**settings.__dict__, "patience": 0, "steps": 50})
    continued = train_reward(model, pools, cache=cache, settings=more, validation=validation)
    assert continued.history[:3] == result.history and continued.steps_done == 50


REFINED = [("tgr_i", {"t0": 3}, "tgr", ""), ("oril_i", {"regularizer": "pu"}, "oril", "-pu")]


@pytest.mark.parametrize(("name", "options", "base", "suffix"), REFINED)
@pytest.mark.parametrize("combine", ["mean", "distill"])
def test_refined_halves_never_leak(toy, monkeypatch, combine, name, options, base, suffix):
    """TGR-i, and ORIL-i (ours: the same refinement over ORIL), never label a row with a
    model that trained on it."""
    trained, scored, alive = {}, [], []  # alive: no id() is reused by a freed model
    real_train, real_score = training.train_reward, training.score_rows

    def spy_train(model, pools, **kw):
        alive.append(model)
        trained[id(model)] = set(torch.cat([p.rows for p in pools]).tolist())
        return real_train(model, pools, **kw)

    def spy_score(model, cache, rows):
        scored.append((id(model), set(rows.tolist())))
        return real_score(model, cache, rows)

    monkeypatch.setattr(training, "train_reward", spy_train)
    monkeypatch.setattr(training, "score_rows", spy_score)
    cfg = RewardConfig(method=name, iterations=2, eval_every=30, combine=combine, **options)
    method = make_reward_method(cfg, **FAST)
    model = method.fit(toy)
    v_rows = set(toy.rows(toy.validation).tolist())
    labelling = [(m, rows) for m, rows in scored if rows != v_rows]  # the rest score V
    distill = combine == "distill"
    # A0 B0, A1 B1, A2 B2 (and the distilled model, whose labels come from A2 and B2)
    assert len(trained) == 6 + distill and len(labelling) == 4 + 2 * distill
    for labeller, rows in scored:
        assert not trained[labeller] & rows  # the labeller never trained on what it labels
    half = {"A": set(toy.rows(torch.cat([toy.demos_a, toy.unlabelled_a])).tolist()),
            "B": set(toy.rows(torch.cat([toy.demos_b, toy.unlabelled_b])).tolist())}  # fmt: skip
    *halves, last = method.reports
    for report in halves if distill else method.reports:
        own = report.name[len(f"{name}-")]
        other = "B" if own == "A" else "A"
        rows = set(toy.rows(torch.tensor(report.train_episodes)).tolist())
        assert rows <= half[own] and not rows & half[other]
        assert report.labeller == base or report.labeller.startswith(f"{name}-{other}")
    names = [f"{name}-{h}0{suffix}" for h in "AB"]
    names += [f"{name}-{h}{i}" for i in range(1, 3) for h in "AB"]
    if distill:
        assert [r.name for r in method.reports] == [*names, f"{name}-distilled"]
        rows = set(toy.rows(torch.tensor(last.train_episodes)).tolist())
        assert rows == half["A"] | half["B"] and last.labeller == f"{name}-A2,{name}-B2"
        assert trained[id(model)] == rows and type(model).__name__ == "NetReward"
        # D^A's rows were labelled by B2 (trained on D^B only), D^B's by A2
        final = labelling[-2:]
        assert {frozenset(r) for _, r in final} == {frozenset(half["A"]), frozenset(half["B"])}
    else:
        assert [r.name for r in method.reports] == names
        assert type(model).__name__ == "MeanReward" and len(model.members) == 2


def test_tgr_i_t0_beyond_one_half_fails_before_training(toy, monkeypatch):
    lengths = {int(e): len(toy.rows(torch.tensor([int(e)]))) for e in toy.demos}
    short = torch.tensor([e for e, n in lengths.items() if n == min(lengths.values())])
    long = torch.tensor([e for e, n in lengths.items() if n > min(lengths.values())])
    halves = dataclasses.replace(toy, demos_a=long, demos_b=short)  # B's longest: 8 rows
    trained = []
    monkeypatch.setattr(training, "train_reward", lambda *a, **kw: trained.append(a))
    method = make_reward_method(RewardConfig(method="tgr_i", t0=10), **FAST)
    with pytest.raises(T0Error, match=rf"tgr_i: half B of D_E \({len(short)} of 7 demonstrations\)"
                       r": t0=10 .* the longest has 8 steps"):  # fmt: skip
        method.fit(halves)
    assert trained == []  # half A's model, first in line, was not trained before B failed
    make_reward_method(RewardConfig(method="tgr", t0=10), **FAST).pools(halves)  # D_E is fine


def test_tgr_i_scores_the_combined_model_of_every_iteration(toy):
    assert RewardConfig(method="tgr_i").combine == "distill"  # the default
    cfg = RewardConfig(method="tgr_i", t0=3, iterations=2, eval_every=30, combine="mean")
    method = make_reward_method(cfg, **FAST)
    model = method.fit(toy)
    assert [row["iteration"] for row in method.iterations] == [0, 1, 2]
    final = validation_quality(RewardRelabel(model), toy)
    for key in ("auc_pr", "roc_auc", "precision", "recall", "f_score"):
        assert method.iterations[-1][key] == pytest.approx(getattr(final, key), abs=1e-6)
    assert make_reward_method(RewardConfig(method="tgr", t0=3), **FAST).iterations == []


def test_oril_i_picks_each_halfs_regulariser_on_v_and_refines(toy):
    cfg = RewardConfig(method="oril_i", regularizer="best", candidates=["pu", "nnpu"],
                       iterations=1, eval_every=30, combine="mean")  # fmt: skip
    method = make_reward_method(cfg, **FAST)
    method.fit(toy)
    first = [r.name for r in method.reports[:4]]
    assert first == ["oril_i-A0-pu", "oril_i-A0-nnpu", "oril_i-B0-pu", "oril_i-B0-nnpu"]
    for half, reports in (("A", method.reports[:2]), ("B", method.reports[2:4])):
        scores = {r.name.rsplit("-", 1)[1]: r.result.best for r in reports}
        qualities = {reg: RewardQuality(**{k: b[k] for k in RewardQuality.__dataclass_fields__})
                     for reg, b in scores.items()}  # fmt: skip
        assert f"{half}:{select_best(qualities, 'auc_pr')}" in method.chosen.split(",")
    assert [r.name for r in method.reports[4:]] == ["oril_i-A1", "oril_i-B1"]
    assert [row["iteration"] for row in method.iteration_report()] == [0, 1]


@pytest.mark.parametrize("name", ["tgr_i", "oril_i"])
def test_refinement_with_an_empty_half_of_d_e_says_to_raise_the_budget(toy, name):
    empty = dataclasses.replace(toy, demos_b=toy.demos_b[:0])
    method = make_reward_method(RewardConfig(method=name, t0=3), **FAST)
    with pytest.raises(
        ValueError, match=rf"{name}: half B of D_E is empty .* raise supervision.budget"
    ):
        method.fit(empty)
    cfg = RewardConfig(method="tgr_i", t0=3, iterations=1, eval_every=30, combine="distill")
    method = make_reward_method(cfg, **FAST)
    distilled = method.fit(toy)
    assert [row["iteration"] for row in method.iterations] == [0, 1]  # the means A_i, B_i
    assert isinstance(distilled, NetReward)


@pytest.mark.parametrize("method", ["oril", "tgr", "sup_demo", "gt"])
def test_every_learned_method_fits(toy, toy_timestep, method):
    annotations = toy_timestep if method == "sup_demo" else toy
    cfg = RewardConfig(method=method, t0=3, eval_every=30, learned=True, candidates=["pu", "trail"],
                       trail_frames=2)  # fmt: skip
    m = make_reward_method(cfg, **FAST)
    model = m.fit(annotations)
    assert isinstance(model, NetReward)
    if method == "oril":
        assert m.chosen in ("pu", "trail") and [r.name for r in m.reports] == [
            "oril-pu",
            "oril-trail",
        ]


def bce_by_hand(model, cache, rows, targets) -> torch.Tensor:
    """``-r̄ log R - (1 - r̄) log(1 - R)`` per row, R = sigmoid of the head, written out."""
    with torch.no_grad():
        r = 1 / (1 + torch.exp(-model.logits(*cache.get(rows)).reshape(-1).double()))
    y = targets.double()
    return -(y * torch.log(r) + (1 - y) * torch.log(1 - r))


def test_the_trainers_loss_is_the_papers_sum_of_pool_means_on_a_known_batch(toy):
    """Pools of one row: every slot of a pool draws it, so the batch is known without the
    sampler. Eq. 4/5's ``sum_k w_k E_k[BCE]`` (soft label 0.3 as TGR-i's), by hand."""
    cache = RowCache(toy.dataset, toy.rows(toy.reward), ("features", "proprio"))
    e, u = toy.rows(toy.demos), toy.rows(toy.unlabelled)
    pools = [Pool("late", e[-1:], [1.0], weight=2.0), Pool("early", e[:1], [0.0]),
             Pool("soft", u[:1], [0.3], weight=0.5)]  # fmt: skip
    torch.manual_seed(0)
    model = NetReward("features", features_dim=FEATURES_DIM)
    before = copy.deepcopy(model)
    settings = TrainSettings(steps=1, batch_size=7, eval_every=1, progress=False)  # 3, 2, 2 rows
    result = train_reward(model, pools, cache=cache, settings=settings)
    expected = sum(p.weight * float(bce_by_hand(before, cache, p.rows, p.targets)) for p in pools)
    assert result.history[0]["loss"] == pytest.approx(expected, rel=1e-5)


def test_the_trainers_loss_is_the_weighted_sum_of_pool_means(toy):
    """Pools of many rows: the batch's rows come from a sampler of the same seed; each
    pool's mean and weight is then computed by hand, for the fused default and the
    ``weighted_bce`` LossFn alike (one implementation, :func:`pooled_bce`)."""
    cache = RowCache(toy.dataset, toy.rows(toy.reward), ("features", "proprio"))
    soft = torch.linspace(0.1, 0.9, 80)
    pools = [Pool("e", toy.rows(toy.demos), torch.ones(68), weight=2.0),
             Pool("u", toy.rows(toy.unlabelled), soft, weight=0.5)]  # fmt: skip
    rows = PoolSampler(pools, 10, cache, seed=7).rows[PoolSampler(pools, 10, cache, seed=7).draw()]
    expected = 0.0
    for pool in pools:
        target_of = dict(zip(pool.rows.tolist(), pool.targets.tolist()))
        mine = rows[torch.isin(rows, pool.rows)]
        assert len(mine) == 5  # batch_size / len(pools)
        targets = torch.tensor([target_of[r] for r in mine.tolist()])
        torch.manual_seed(0)
        net = NetReward("features", features_dim=FEATURES_DIM)
        expected += pool.weight * float(bce_by_hand(net, cache, mine, targets).mean())
    for loss_fn in (None, weighted_bce({"e": 2.0, "u": 0.5})):
        torch.manual_seed(0)
        model = NetReward("features", features_dim=FEATURES_DIM)
        settings = TrainSettings(steps=1, batch_size=10, progress=False, eval_every=1, seed=7)
        result = train_reward(model, pools, cache=cache, settings=settings, loss_fn=loss_fn)
        assert result.history[0]["loss"] == pytest.approx(expected, rel=1e-5)


#: Computed on this toy with the code before issue 16's refactor (commit 61be577):
#: sum |weights| of the returned model, and the loss of every evaluation of every head.
PINNED = {
    "sup_and_flat": (3397.8303970992465, [1.015517, 0.462765, 0.143967]),
    "oril": (3396.024937382368, [1.272148, 1.14547, 0.875395]),
    "tgr_i": (
        6832.919250952747,
        [0.745696, 0.317772, 0.514998, 0.153093, 0.96425, 0.850645, 1.243403, 1.210711],
    ),
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_the_same_seed_trains_the_same_weights_as_before_the_refactor(toy, toy_timestep, name):
    cfg = {
        "sup_and_flat": dict(method="sup_and_flat", eval_every=20),
        "oril": dict(method="oril", regularizer="trail", trail_frames=2, eval_every=20),
        "tgr_i": dict(method="tgr_i", t0=3, iterations=1, eval_every=30, combine="mean"),
    }[name]
    method = make_reward_method(RewardConfig(**cfg), **FAST)
    model = method.fit(toy_timestep if name == "sup_and_flat" else toy)
    weights = sum(float(p.detach().double().abs().sum()) for p in model.parameters())
    losses = [h["loss"] for r in method.reports for h in r.result.history]
    pinned_weights, pinned_losses = PINNED[name]
    assert weights == pytest.approx(pinned_weights, rel=1e-7)
    assert losses == pytest.approx(pinned_losses, abs=2e-6)


@pytest.mark.parametrize("combine", ["mean", "distill"])
def test_tgr_i_reports_its_iterations_and_heads(toy, combine):
    cfg = RewardConfig(method="tgr_i", t0=3, iterations=1, eval_every=30, combine=combine)
    method = make_reward_method(cfg, **FAST)
    assert method.iteration_report() == []  # nothing fit yet
    model = method.fit(toy)
    rows = method.iteration_report()
    assert [row["iteration"] for row in rows] == [0, 1]
    heads = {r.name: r.result for r in method.reports}
    for row, combined in zip(rows, method.iterations):
        assert list(row) == ["iteration", *QUALITY_KEYS, "heads"]
        assert {k: row[k] for k in QUALITY_KEYS} == {k: combined[k] for k in QUALITY_KEYS}
        assert list(row["heads"]) == ["A", "B"]
        for half, scores in row["heads"].items():
            result = heads[f"tgr_i-{half}{row['iteration']}"]
            best = next(h for h in result.history if h["step"] == result.best_step)
            assert scores == {k: best[k] for k in QUALITY_KEYS}
            assert scores["auc_pr"] == result.best_value  # its selected checkpoint
    if combine == "mean":  # the last iteration's model is the one fit returned
        final = validation_quality(RewardRelabel(model), toy)
        assert rows[-1]["auc_pr"] == pytest.approx(final.auc_pr, abs=1e-6)
    assert json.loads(json.dumps(rows)) == rows  # metrics.json-ready
    for other in ("tgr", "oril", "sqil", "sup_demo", "sup_and_flat", "gt"):
        assert make_reward_method(RewardConfig(method=other, t0=3)).iteration_report() is None
