"""srl.metrics against scikit-learn and numpy: values, ties, imbalance, edge cases, errors."""

from __future__ import annotations

import doctest
import importlib
import itertools
import math

import numpy as np
import pytest
import torch
from sklearn import metrics as skm

from srl.metrics import (
    METRICS,
    RewardQuality,
    auc_pr,
    f_score,
    pearson,
    precision,
    recall,
    reward_quality,
    roc_auc,
    select_best,
)

SEEDS = range(40)


def random_case(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Scores in [0, 1] and labels with both classes, varying size, balance and ties.

    Every fourth case has the paper's per-step imbalance (~2% positives); scores are
    rounded to 1-3 decimals in most cases so that ties, also at 0.5, are common.
    """
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 3000))
    p = 0.02 if seed % 4 == 0 else float(rng.uniform(0.05, 0.95))
    labels = (rng.random(n) < p).astype(np.int64)
    labels[rng.choice(n, size=2, replace=False)] = [0, 1]
    scores = 1 / (1 + np.exp(-(rng.normal(size=n) + rng.uniform(0, 3) * labels - 1)))
    decimals = (1, 2, 3, None)[(seed // 4) % 4]
    if decimals is not None:
        scores = np.round(scores, decimals)
    return scores, labels


@pytest.fixture(params=SEEDS, ids=lambda s: f"seed{s}")
def case(request) -> tuple[np.ndarray, np.ndarray]:
    return random_case(request.param)


def test_cases_cover_ties_and_imbalance():
    cases = [random_case(s) for s in SEEDS]
    assert sum(len(np.unique(s)) < len(s) / 2 for s, _ in cases) >= 10
    assert sum(y.mean() < 0.05 for _, y in cases) >= 8
    assert sum((s == 0.5).any() for s, _ in cases) >= 5


# --- against scikit-learn on random data ------------------------------------------------


@pytest.mark.parametrize("threshold", [0.5, 0.3, 0.8])
def test_thresholded_metrics_match_sklearn(case, threshold):
    scores, labels = case
    pred = (scores >= threshold).astype(np.int64)
    kw = dict(zero_division=0.0)
    assert precision(scores, labels, threshold=threshold) == pytest.approx(
        skm.precision_score(labels, pred, **kw), abs=1e-12
    )
    assert recall(scores, labels, threshold=threshold) == pytest.approx(
        skm.recall_score(labels, pred, **kw), abs=1e-12
    )
    assert f_score(scores, labels, threshold=threshold) == pytest.approx(
        skm.f1_score(labels, pred, **kw), abs=1e-12
    )
    for beta in (0.0, 0.5, 2.0, math.inf):
        assert f_score(scores, labels, beta=beta, threshold=threshold) == pytest.approx(
            skm.fbeta_score(labels, pred, beta=beta, **kw), abs=1e-12
        ), beta


def test_ranking_metrics_match_sklearn(case):
    scores, labels = case
    assert auc_pr(scores, labels) == pytest.approx(
        skm.average_precision_score(labels, scores), abs=1e-12
    )
    assert roc_auc(scores, labels) == pytest.approx(skm.roc_auc_score(labels, scores), abs=1e-12)


def test_ranking_metrics_match_sklearn_on_float32_ties():
    # A reward head outputs float32; its ties must survive the cast to float64.
    rng = np.random.default_rng(0)
    scores = rng.integers(0, 7, size=500).astype(np.float32) / np.float32(7)
    labels = (rng.random(500) < scores).astype(np.int64)
    t = torch.from_numpy(scores)
    assert auc_pr(t, labels) == pytest.approx(skm.average_precision_score(labels, scores))
    assert roc_auc(t, labels) == pytest.approx(skm.roc_auc_score(labels, scores))


def test_auc_pr_is_step_wise_not_trapezoidal():
    scores, labels = [0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]
    assert auc_pr(scores, labels) == pytest.approx(5 / 6)
    precisions, recalls, _ = skm.precision_recall_curve(labels, scores)
    assert auc_pr(scores, labels) != pytest.approx(skm.auc(recalls, precisions))


def test_known_values():
    labels = [0, 0, 0, 1, 1]
    ranked = [0.1, 0.2, 0.3, 0.8, 0.9]
    assert roc_auc(ranked, labels) == 1.0 and auc_pr(ranked, labels) == 1.0
    assert roc_auc(ranked[::-1], labels) == 0.0
    # All scores tied: one threshold, chance-level ranking.
    assert roc_auc([0.5] * 5, labels) == 0.5
    assert auc_pr([0.5] * 5, labels) == pytest.approx(0.4)
    # A positive tied with a negative counts half a correctly ordered pair.
    assert roc_auc([0.2, 0.7, 0.7], [0, 0, 1]) == pytest.approx(0.75)


def test_threshold_is_inclusive():
    assert precision([0.5, 0.5, 0.4], [1, 0, 1]) == 0.5
    assert recall([0.5, 0.5, 0.4], [1, 0, 1]) == 0.5
    assert recall([0.5, 0.5, 0.4], [1, 0, 1], threshold=0.3) == 1.0


# --- input types --------------------------------------------------------------------------


def test_accepts_tensors_arrays_lists_bools_and_columns():
    scores, labels = random_case(3)
    expected = (precision(scores, labels), auc_pr(scores, labels), roc_auc(scores, labels))
    variants = [
        (torch.tensor(scores), torch.tensor(labels)),
        (torch.tensor(scores, requires_grad=True), torch.tensor(labels, dtype=torch.bool)),
        (scores.tolist(), labels.tolist()),
        (scores[:, None], labels.astype(bool)),
        (torch.tensor(scores)[:, None], torch.tensor(labels, dtype=torch.float32)[:, None]),
    ]
    for s, y in variants:
        assert (precision(s, y), auc_pr(s, y), roc_auc(s, y)) == expected


# --- edge cases -----------------------------------------------------------------------------


@pytest.mark.parametrize("zero_division", [0.0, 1.0, math.nan])
def test_zero_division_matches_sklearn(zero_division):
    def same(ours, theirs):
        return (math.isnan(ours) and math.isnan(theirs)) or ours == theirs

    kw = dict(zero_division=zero_division)
    nothing_predicted = ([0.1, 0.2, 0.3], [1, 0, 1])
    no_positive = ([0.9, 0.2, 0.3], [0, 0, 0])
    neither = ([0.1, 0.2], [0, 0])
    for s, y in (nothing_predicted, no_positive, neither):
        pred = (np.asarray(s) >= 0.5).astype(int)
        assert same(precision(s, y, **kw), skm.precision_score(y, pred, **kw))
        assert same(recall(s, y, **kw), skm.recall_score(y, pred, **kw))
        assert same(f_score(s, y, **kw), skm.f1_score(y, pred, **kw))
    assert same(precision(*nothing_predicted, **kw), zero_division)
    assert same(recall(*no_positive, **kw), zero_division)
    # F is defined (0) when only one of precision and recall is undefined.
    assert f_score(*nothing_predicted, **kw) == 0.0
    assert f_score(*no_positive, **kw) == 0.0
    assert same(f_score(*neither, **kw), zero_division)


def test_default_zero_division_is_zero():
    assert precision([0.1, 0.2], [1, 0]) == 0.0
    assert recall([0.9, 0.2], [0, 0]) == 0.0
    assert f_score([0.1, 0.2], [0, 0]) == 0.0


def test_auc_pr_without_positives_warns_and_is_zero_like_sklearn():
    with pytest.warns(UserWarning, match="no positive label among 3 steps"):
        assert auc_pr([0.1, 0.5, 0.9], [0, 0, 0]) == 0.0
    assert auc_pr([0.1, 0.5, 0.9], [1, 1, 1]) == 1.0


@pytest.mark.parametrize(
    "labels, counts", [([0, 0, 0], "0 positive and 3 negative"), ([1, 1], "2 positive and 0")]
)
def test_roc_auc_with_one_class_raises_with_counts(labels, counts):
    with pytest.raises(ValueError, match=f"one class only: got {counts}"):
        roc_auc([0.3] * len(labels), labels)


# --- input errors ---------------------------------------------------------------------------


@pytest.mark.parametrize("metric", [precision, recall, f_score, auc_pr, roc_auc])
@pytest.mark.parametrize(
    "scores, labels, error, match",
    [
        ([0.1, 0.9], [0, 1, 1], ValueError, "same length, got 2 and 3"),
        ([], [], ValueError, "empty"),
        ([0.1, 0.9], [0, 2], ValueError, r"binary .*\[2\.0\]"),
        ([0.1, 0.9], [-1, 1], ValueError, "binary"),
        ([0.1, 0.9], [0.5, 1.0], ValueError, "binary"),
        ([0.1, 0.9], [math.nan, 1.0], ValueError, "binary"),
        ([0.1, math.nan], [0, 1], ValueError, "finite, got 1 NaN"),
        ([0.1, math.inf], [0, 1], ValueError, "finite"),
        ([[0.1, 0.9], [0.2, 0.3]], [0, 1], ValueError, r"1-D .*shape \(2, 2\)"),
        (np.array(["a", "b"]), [0, 1], TypeError, "numeric"),
    ],
)
def test_invalid_inputs_raise(metric, scores, labels, error, match):
    with pytest.raises(error, match=match):
        metric(scores, labels)


def test_invalid_options_raise():
    s, y = [0.1, 0.9], [0, 1]
    with pytest.raises(ValueError, match="threshold must be finite"):
        precision(s, y, threshold=math.nan)
    with pytest.raises(ValueError, match="zero_division must be 0.0, 1.0 or nan, got 0.5"):
        recall(s, y, zero_division=0.5)
    with pytest.raises(ValueError, match="beta must be >= 0, got -1"):
        f_score(s, y, beta=-1.0)


# --- reward_quality ---------------------------------------------------------------------------


def test_reward_quality_matches_sklearn(case):
    scores, labels = case
    q = reward_quality(torch.tensor(scores, dtype=torch.float32), labels)
    s32 = scores.astype(np.float32)
    pred = (s32 >= 0.5).astype(int)
    assert q.precision == pytest.approx(skm.precision_score(labels, pred, zero_division=0))
    assert q.recall == pytest.approx(skm.recall_score(labels, pred, zero_division=0))
    assert q.f_score == pytest.approx(skm.f1_score(labels, pred, zero_division=0))
    assert q.auc_pr == pytest.approx(skm.average_precision_score(labels, s32))
    assert q.roc_auc == pytest.approx(skm.roc_auc_score(labels, s32))
    assert (q.n_steps, q.n_positive) == (len(labels), int(labels.sum()))


def test_reward_quality_threshold_is_forwarded():
    scores, labels = [0.9, 0.6, 0.4, 0.1], [1, 1, 0, 0]
    assert reward_quality(scores, labels).precision == 1.0
    q = reward_quality(scores, labels, threshold=0.3)
    assert (q.precision, q.recall) == (pytest.approx(2 / 3), 1.0)
    assert q.roc_auc == reward_quality(scores, labels).roc_auc == 1.0


@pytest.mark.parametrize("bad", [-0.1, 1.5])
def test_reward_quality_rejects_scores_outside_unit_interval(bad):
    with pytest.raises(ValueError, match=r"in \[0, 1\].*not logits"):
        reward_quality([0.2, bad], [0, 1])


def test_reward_quality_needs_both_classes():
    with pytest.raises(ValueError, match="both successful and failed steps: got 0 positive"):
        reward_quality([0.2, 0.9], [0, 0])


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(auc_pr=1.2), "auc_pr must be a number in"),
        (dict(precision=math.nan), "precision must be a number in"),
        (dict(n_steps=0), "n_steps must be >= 1"),
        (dict(n_positive=11), r"n_positive must be in \[0, n_steps=10\]"),
    ],
)
def test_reward_quality_fields_are_validated(change, match):
    fields = dict(
        precision=0.5, recall=0.5, f_score=0.5, auc_pr=0.5, roc_auc=0.5, n_steps=10, n_positive=2
    )
    with pytest.raises(ValueError, match=match):
        RewardQuality(**(fields | change))


# --- select_best ------------------------------------------------------------------------------


def quality(**values: float) -> RewardQuality:
    base = dict(precision=0.5, recall=0.5, f_score=0.5, auc_pr=0.5, roc_auc=0.5)
    return RewardQuality(**(base | values), n_steps=100, n_positive=2)


@pytest.mark.parametrize("metric", METRICS)
def test_select_best_picks_the_highest_of_each_metric(metric):
    rng = np.random.default_rng(METRICS.index(metric))
    models = {
        f"m{i}": quality(**{m: float(v) for m, v in zip(METRICS, rng.random(len(METRICS)))})
        for i in range(8)
    }
    best = max(models, key=lambda name: getattr(models[name], metric))
    assert select_best(models, metric) == best
    assert select_best(list(models.items()), metric) == best


def test_select_best_breaks_ties_by_smallest_name_in_any_order():
    models = [("b", quality(auc_pr=0.9)), ("a", quality(auc_pr=0.9)), ("c", quality(auc_pr=0.1))]
    for order in itertools.permutations(models):
        assert select_best(list(order), "auc_pr") == "a"
        assert select_best(dict(order), "auc_pr") == "a"


def test_select_best_errors():
    models = {"a": quality()}
    with pytest.raises(ValueError, match="metric='accuracy' is not allowed; choose one of: "):
        select_best(models, "accuracy")
    with pytest.raises(ValueError, match="no models"):
        select_best({}, "precision")
    with pytest.raises(ValueError, match="no models"):
        select_best([], "precision")
    with pytest.raises(ValueError, match="'a' appears more than once"):
        select_best([("a", quality()), ("a", quality())], "precision")
    with pytest.raises(TypeError, match="model 'a' has a float, not a RewardQuality"):
        select_best({"a": 0.5}, "precision")
    with pytest.raises(TypeError, match=r"\(name, RewardQuality\) pairs"):
        select_best([quality()], "precision")


# --- pearson ----------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(20))
def test_pearson_matches_numpy(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 50))
    x = rng.random(n)
    y = rng.uniform(-1, 1) * x + rng.normal(scale=rng.uniform(0.01, 1), size=n)
    assert pearson(x, y) == pytest.approx(np.corrcoef(x, y)[0, 1], abs=1e-12)
    assert pearson(torch.tensor(x), y.tolist()) == pytest.approx(pearson(x, y), abs=1e-15)


def test_pearson_perfect_correlation():
    x = [0.1, 0.4, 0.7]
    assert pearson(x, [3.0, 9.0, 15.0]) == 1.0
    assert pearson(x, [1.0, 0.0, -1.0]) == -1.0
    assert pearson([0.0, 1.0], [5.0, 2.0]) == -1.0


@pytest.mark.parametrize(
    "x, y, match",
    [
        ([0.5], [1.0], "at least 2 points, got 1"),
        ([0.1, 0.2], [1.0, 2.0, 3.0], "same length, got 2 and 3"),
        ([0.1, 0.1, 0.1], [1.0, 2.0, 3.0], "x is constant"),
        ([0.1, 0.2, 0.3], [7.0, 7.0, 7.0], "y is constant"),
        ([0.1, math.nan], [1.0, 2.0], "x must be finite"),
    ],
)
def test_pearson_errors(x, y, match):
    with pytest.raises(ValueError, match=match):
        pearson(x, y)


# --- docstring examples -----------------------------------------------------------------------


@pytest.mark.parametrize("module", ["classification", "reward_quality", "selection"])
def test_docstring_examples_run(module):
    result = doctest.testmod(importlib.import_module(f"srl.metrics.{module}"))
    assert result.attempted > 0 and result.failed == 0
