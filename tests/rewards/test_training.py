"""Training: balanced batches, losses, V-based selection and early stopping, checkpoints,
and TGR-i's halves never leaking (a model never trains on labels it produced)."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

import srl.rewards.methods as methods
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
from srl.rewards.methods import validation_quality
from srl.rewards.training import split_by_label, train_reward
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


@pytest.mark.parametrize("combine", ["mean", "distill"])
def test_tgr_i_halves_never_leak(toy, monkeypatch, combine):
    trained, scored, alive = {}, [], []  # alive: no id() is reused by a freed model
    real_train, real_score = methods.train_reward, methods.score_rows

    def spy_train(model, pools, **kw):
        alive.append(model)
        trained[id(model)] = set(torch.cat([p.rows for p in pools]).tolist())
        return real_train(model, pools, **kw)

    def spy_score(model, cache, rows):
        scored.append((id(model), set(rows.tolist())))
        return real_score(model, cache, rows)

    monkeypatch.setattr(methods, "train_reward", spy_train)
    monkeypatch.setattr(methods, "score_rows", spy_score)
    cfg = RewardConfig(method="tgr_i", t0=3, iterations=2, eval_every=30, combine=combine)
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
        own = report.name[len("tgr_i-")]
        other = "B" if own == "A" else "A"
        rows = set(toy.rows(torch.tensor(report.train_episodes)).tolist())
        assert rows <= half[own] and not rows & half[other]
        assert report.labeller == "tgr" or report.labeller.startswith(f"tgr_i-{other}")
    names = [f"tgr_i-{h}{i}" for i in range(3) for h in "AB"]
    if distill:
        assert [r.name for r in method.reports] == [*names, "tgr_i-distilled"]
        rows = set(toy.rows(torch.tensor(last.train_episodes)).tolist())
        assert rows == half["A"] | half["B"] and last.labeller == "tgr_i-A2,tgr_i-B2"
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
    monkeypatch.setattr(methods, "train_reward", lambda *a, **kw: trained.append(a))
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


def test_the_fused_loss_is_the_weighted_sum_of_pool_means(toy):
    cache = RowCache(toy.dataset, toy.rows(toy.reward), ("features", "proprio"))
    pools = [Pool("e", toy.rows(toy.demos), torch.ones(68), weight=2.0),
             Pool("u", toy.rows(toy.unlabelled), torch.zeros(80), weight=0.5)]  # fmt: skip
    losses = []
    for loss_fn in (None, weighted_bce({"e": 2.0, "u": 0.5})):
        torch.manual_seed(0)
        model = NetReward("features", features_dim=FEATURES_DIM)
        settings = TrainSettings(steps=1, batch_size=10, progress=False, eval_every=1)
        result = train_reward(model, pools, cache=cache, settings=settings, loss_fn=loss_fn)
        losses.append(result.history[0]["loss"])  # the same model, the same batch
    assert losses[0] == pytest.approx(losses[1], rel=1e-6) and losses[0] > 0
