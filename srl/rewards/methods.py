"""The seven reward-learning methods, ORIL-i, OT labelling and TGR-and-sup (ours), two baselines of ours, behind one interface: ``fit(annotations) -> RewardModel``.

Each method is its label scheme: ``pools`` (which rows, which synthetic labels, which
loss terms, and the paper's equation they make) and ``loss``; how a head trains on
them is :class:`~srl.rewards.training.HeadTrainer`'s. :func:`make_reward_method`
builds one from the ``reward`` config.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import ClassVar

import torch
from torch import Tensor

from srl.data.annotate import Annotations
from srl.metrics import RewardQuality, reward_quality, select_best
from srl.rewards.config import RewardConfig
from srl.rewards.ground_truth import DemoGroundTruthReward, GroundTruthReward, row_labels
from srl.rewards.labels import T0Error, flat_labels, tgr_labels
from srl.rewards.losses import LossFn, nnpu_loss, pu_loss, trail_loss
from srl.rewards.models import (
    ConstantReward,
    DemoLookupReward,
    MeanReward,
    NetReward,
    RewardModel,
)
from srl.rewards.pools import Pool, split_by_label
from srl.rewards.relabel import source_for
from srl.rewards.training import FitReport, HeadTrainer, TrainResult

log = logging.getLogger(__name__)

#: The V scores of every row of :meth:`RewardMethod.iteration_report`, in its order.
QUALITY_KEYS = ("auc_pr", "precision", "recall", "f_score", "roc_auc")

__all__ = [
    "METHOD_CLASSES",
    "QUALITY_KEYS",
    "ConstantMethod",
    "DemoGroundTruthMethod",
    "GroundTruthMethod",
    "OrilIMethod",
    "OrilMethod",
    "OtMethod",
    "RefinedMethod",
    "RewardMethod",
    "SqilMethod",
    "SupAndFlatMethod",
    "SupDemoMethod",
    "TgrAndSupMethod",
    "TgrIMethod",
    "TgrMethod",
    "make_reward_method",
    "validation_quality",
]


class RewardMethod:
    """A reward-learning method: a label scheme, fit by a :class:`~srl.rewards.training.HeadTrainer`.

    Args:
        config: the ``reward`` options.
        obs: ``"features"`` or ``"pixels"``: what a learned model reads.
        steps, batch_size: training size per model (``config.steps`` and
            ``config.batch_size`` win when set).
        seed: initialisation and batches.
        progress: show tqdm bars.
        out_dir: where checkpoints go (``<out_dir>/checkpoints/<model>.pt``), if given.
        preload_bytes: :class:`~srl.rewards.pools.RowCache`'s RAM limit.
        device: where models train (``"cuda"`` for pixels at scale); models come back there.

    Attributes:
        trainer: builds and trains the heads.
        iterations: TGR-i only: per refinement iteration ``i``, the V scores of the model
            it would return after ``i`` (the mean of ``R^A_i`` and ``R^B_i``), as
            ``{"iteration": i, **RewardQuality}``; with ``combine=distill`` as well (the
            distilled model's own scores are in its :class:`FitReport`); empty for other
            methods. :meth:`iteration_report` adds each head's scores.
    """

    name: ClassVar[str]
    supervisions: ClassVar[tuple[str, ...]] = ("episode", "timestep", "mixed")

    def __init__(
        self,
        config: RewardConfig,
        *,
        obs: str = "features",
        steps: int = 2000,
        batch_size: int = 256,
        seed: int = 0,
        progress: bool = True,
        out_dir: str | Path | None = None,
        preload_bytes: int = 2 * 1024**3,
        device: str = "cpu",
    ) -> None:
        self.config = config
        self.trainer = HeadTrainer(
            config, obs=obs, steps=config.steps or steps,
            batch_size=config.batch_size or batch_size, seed=seed, progress=progress,
            out_dir=out_dir, preload_bytes=preload_bytes, device=device,
        )  # fmt: skip
        self.iterations: list[dict] = []

    @property
    def reports(self) -> list[FitReport]:
        """One :class:`FitReport` per trained head, filled by :meth:`fit`."""
        return self.trainer.reports

    # ---------------------------------------------------------------- label scheme
    def pools(self, annotations: Annotations) -> list[Pool]:
        """The rows and synthetic labels of every loss term (the method's label scheme)."""
        raise NotImplementedError

    def loss(self) -> LossFn | None:
        """The loss over the pools (``None``: the weighted sum of cross-entropies)."""
        return None

    def balanced(self, name: str, rows: Tensor, targets: Tensor) -> list[Pool]:
        """One loss term; split into positives and negatives when ``balance`` is on.

        Departure from the paper: with ``reward.balance`` (the default) a term whose
        labels mix both classes (sup-demo's and sup-and-flat's E_{D_0}, eq. 7-8; TGR-i's
        soft-labelled E_{D^A}, eq. 5) samples its positives and negatives equally, as two
        expectations of the same weight, instead of one expectation over the set.
        """
        if self.config.balance:
            return split_by_label(name, rows, targets)
        return [Pool(name, rows, targets)]

    # ---------------------------------------------------------------- fitting
    def check(self, annotations: Annotations) -> None:
        """Raises ``ValueError`` when ``annotations``' supervision is not one this method reads."""
        if annotations.supervision not in self.supervisions:
            raise ValueError(
                f"reward={self.name} needs supervision={' or '.join(self.supervisions)} "
                f"(per-step labels of D_0), got supervision={annotations.supervision}."
            )

    def fit(self, annotations: Annotations) -> RewardModel:
        """Fits the reward model of this method to ``annotations``."""
        self.check(annotations)
        self.trainer.reports, self.iterations = [], []
        return self._fit(annotations)

    def _fit(self, annotations: Annotations) -> RewardModel:
        pools = self.pools(annotations)
        model, _ = self.trainer.train(annotations, pools, self.loss(), tag=self.name)
        return model

    def iteration_report(self) -> list[dict] | None:
        """TGR-i's V scores per refinement iteration (:meth:`TgrIMethod.iteration_report`).

        ``None``: this method has no iterations.
        """
        return None


def _quality(result: TrainResult) -> RewardQuality:
    """The V scores of a head at its selected checkpoint."""
    return RewardQuality(**{k: result.best[k] for k in RewardQuality.__dataclass_fields__})


# -------------------------------------------------------------------- episode level
class SqilMethod(RewardMethod):
    """SQIL (eq. 1): r̄ = 1 on every step of D_E, 0 elsewhere, memorised, not learned."""

    name = "sqil"

    def pools(self, annotations):
        e, u = annotations.rows(annotations.demos), annotations.rows(annotations.unlabelled)
        return [
            Pool("demos", e, flat_labels(len(e), 1)),
            Pool("unlabelled", u, flat_labels(len(u), 0)),
        ]

    def _fit(self, annotations):
        return DemoLookupReward(annotations.demos.tolist())


class OrilMethod(RewardMethod):
    """ORIL (eq. 2): a classifier of D_E (1) against D_U (0), with a regulariser.

    ``none`` is eq. 2; ``pu``/``nnpu`` treat D_U as unlabelled with class prior eta;
    ``trail`` adds the early-frames constraint; ``best`` fits each of ``candidates`` and
    keeps the one with the best V ``metric``, as the paper picks ORIL's best.
    """

    name = "oril"

    def pools(self, annotations, regularizer: str | None = None, demos=None, unlabelled=None):
        """Eq. 2's pools on D_E and D_U (or the given ``demos`` and ``unlabelled`` episodes,
        e.g. one half of each)."""
        regularizer = regularizer or self.config.regularizer
        demos = annotations.demos if demos is None else demos
        unlabelled = annotations.unlabelled if unlabelled is None else unlabelled
        e, u = annotations.rows(demos), annotations.rows(unlabelled)
        pools = [
            Pool("positive", e, flat_labels(len(e), 1)),
            Pool("unlabelled", u, flat_labels(len(u), 0)),
        ]
        if regularizer == "trail":
            n = self.config.trail_frames
            for name, ids in (("early_positive", demos), ("early_unlabelled", unlabelled)):
                t, _ = annotations.step_index(ids)
                rows = annotations.rows(ids)[t < n]
                pools.append(
                    Pool(name, rows, flat_labels(len(rows), 1 if name == "early_positive" else 0))
                )
        return pools

    def regularizer_loss(self, regularizer: str) -> LossFn | None:
        cfg = self.config
        return {
            "none": None,
            "pu": pu_loss(cfg.eta),
            "nnpu": nnpu_loss(cfg.eta, cfg.nnpu_beta),
            "trail": trail_loss(cfg.trail_weight),
        }[regularizer]

    def candidates(self) -> list[str]:
        """The regularisers fitted: ``candidates`` with ``regularizer=best``, else the one."""
        if self.config.regularizer == "best":
            return list(self.config.candidates)
        return [self.config.regularizer]

    def _fit(self, annotations):
        models, qualities = {}, {}
        for index, regularizer in enumerate(self.candidates()):
            tag = f"oril-{regularizer}"
            model, result = self.trainer.train(
                annotations, self.pools(annotations, regularizer),
                self.regularizer_loss(regularizer), tag=tag, index=index,
            )  # fmt: skip
            models[regularizer] = model
            qualities[regularizer] = _quality(result)
        self.chosen = select_best(qualities, self.config.metric)
        log.info("oril: regulariser %s has the best V %s", self.chosen, self.config.metric)
        return models[self.chosen]


class TgrMethod(RewardMethod):
    """TGR (eq. 3-4): D_E rows 0 up to t0 and 1 after, D_U rows 0; three loss terms.

    The labels are eq. 3's (:func:`~srl.rewards.labels.tgr_labels`, which also holds the
    ``t0_mode=end`` departure); the pools are eq. 4's three expectations.
    """

    name = "tgr"

    def tgr_pools(
        self, annotations, demos: Tensor, unlabelled: Tensor, suffix: str = ""
    ) -> list[Pool]:
        t, length = annotations.step_index(demos)
        labels = tgr_labels(t, length, self.config.t0, self.config.t0_mode)
        e, u = annotations.rows(demos), annotations.rows(unlabelled)
        late = labels == 1
        pools = [
            Pool(f"demos_early{suffix}", e[~late], labels[~late]),
            Pool(f"demos_late{suffix}", e[late], labels[late]),
            Pool(f"unlabelled{suffix}", u, flat_labels(len(u), 0)),
        ]
        return [p for p in pools if len(p.rows)]

    def pools(self, annotations):
        return self.tgr_pools(annotations, annotations.demos, annotations.unlabelled)


class RefinedMethod(RewardMethod):
    """The paper's iterative refinement (eq. 5-6) over an episode-level method's model:
    A/B co-training, where R^A_i learns on D^A from R^B_(i-1)'s labels.

    Iteration 0 is the base method on each half (:meth:`initial_models`: TGR's eq. 4 for
    TGR-i, ORIL's eq. 2 for ORIL-i); at each iteration every model is retrained from
    scratch on its own half, labelled (softly) by the other half's previous model (eq. 5's
    L_i(D^A), and L_i(D^B) likewise; their sum is eq. 6), so no model ever trains on
    labels it produced. The result is one fresh model trained on all of D with the
    cross-applied labels of R^A_i and R^B_i (``combine=distill``, the default), or their
    mean (``combine=mean``).

    Departure from the paper: the paper does not say how R^A_i and R^B_i make one reward;
    ``combine=distill`` trains one more model on their cross-applied labels, ``mean``
    averages them. With ``balance`` each refinement term is also split at 0.5
    (:meth:`RewardMethod.balanced`).
    """

    base: ClassVar[str]  # the method iteration 0 is, on each half
    other = {"A": "B", "B": "A"}  # each half's labeller is the other half's model

    def __init__(self, config: RewardConfig, **kwargs) -> None:
        super().__init__(config, **kwargs)
        self._heads: dict[int, dict[str, TrainResult]] = {}  # iteration -> half -> result

    def halves(self, annotations):
        return {
            "A": (annotations.demos_a, annotations.unlabelled_a),
            "B": (annotations.demos_b, annotations.unlabelled_b),
        }

    def initial_models(self, annotations, halves: dict) -> dict[str, tuple[NetReward, TrainResult]]:
        """Iteration 0: the base method's model on each half, ``half -> (model, result)``."""
        raise NotImplementedError

    def initial_heads(self) -> int:
        """How many heads :meth:`initial_models` trains (their seed indices come first)."""
        return 2

    def _fit(self, annotations):
        halves = self.halves(annotations)
        for half, (demos, _) in halves.items():
            if len(demos) == 0:
                raise ValueError(
                    f"{self.name}: half {half} of D_E is empty ({len(annotations.demos)} "
                    "demonstrations); it needs at least 2; raise supervision.budget."
                )
        initial = self.initial_models(annotations, halves)
        models = {half: model for half, (model, _) in initial.items()}
        self._heads = {0: {half: result for half, (_, result) in initial.items()}}
        self.score_iteration(0, models, annotations)
        offset = self.initial_heads() - 2  # refinement heads' seed indices follow iteration 0's
        for i in range(1, self.config.iterations + 1):
            new, self._heads[i] = {}, {}
            for index, half in enumerate(halves):
                rows, targets = self.cross_labels(annotations, halves, models, [half])
                new[half], self._heads[i][half] = self.trainer.train(
                    annotations, self.refinement_pools(f"D{half}", rows, targets, f"{half}{i}"),
                    None, tag=f"{self.name}-{half}{i}", index=offset + 2 * i + index,
                    labeller=f"{self.name}-{self.other[half]}{i - 1}",
                )  # fmt: skip
            models = new
            self.score_iteration(i, models, annotations)
        if self.config.combine == "mean":
            return MeanReward([models["A"], models["B"]]).eval()
        i = self.config.iterations
        rows, targets = self.cross_labels(annotations, halves, models, ["A", "B"])
        model, _ = self.trainer.train(
            annotations, self.refinement_pools("D", rows, targets, "distilled"), None,
            tag=f"{self.name}-distilled", index=offset + 2 * i + 2,
            labeller=f"{self.name}-A{i},{self.name}-B{i}",
            checkpoint=f"{self.name}-distilled{i}",  # after i iterations: another head per i
        )  # fmt: skip
        return model

    def cross_labels(
        self, annotations, halves: dict, models: dict, which: list[str]
    ) -> tuple[Tensor, Tensor]:
        """The rows of the halves ``which``, each scored by the other half's model.

        These are eq. 5's soft targets: D^A's rows labelled R^B_(i-1)(s), D^B's R^A_(i-1)(s).
        """
        rows, targets = [], []
        for half in which:
            demos, unlabelled = halves[half]
            half_rows = annotations.rows(torch.cat([demos, unlabelled]))
            rows.append(half_rows)
            targets.append(self.trainer.score(models[self.other[half]], annotations, half_rows))
        return torch.cat(rows), torch.cat(targets)

    def refinement_pools(self, name: str, rows: Tensor, targets: Tensor, model: str) -> list[Pool]:
        """Soft-label pools of one refinement term, with a warning when they cannot balance."""
        pools = self.balanced(name, rows, targets)
        if self.config.balance and len(pools) < 2:
            log.warning(
                "%s: the labels of %s lie on one side of 0.5; model %s trains on one "
                "unbalanced pool", self.name, name, model,
            )  # fmt: skip
        return pools

    def score_iteration(self, i: int, models: dict, annotations: Annotations) -> None:
        """Records V's scores of ``(R^A_i + R^B_i) / 2``, the model iteration ``i`` gives."""
        rows, score = annotations.rows(annotations.validation), self.trainer.score
        scores = (score(models["A"], annotations, rows) + score(models["B"], annotations, rows)) / 2
        quality = reward_quality(scores, annotations.validation_labels)
        self.iterations.append({"iteration": i, **dataclasses.asdict(quality)})

    def iteration_report(self) -> list[dict]:
        """V's scores per refinement iteration ``i`` of the last :meth:`fit`, in order.

        Each row is ``{"iteration": i, "auc_pr", "precision", "recall", "f_score",
        "roc_auc", "heads": {"A": {...}, "B": {...}}}``: at the top level the scores of
        the model iteration ``i`` gives, ``(R^A_i + R^B_i) / 2`` (:attr:`iterations`),
        under ``"heads"`` those of R^A_i and R^B_i at their selected (best on V)
        checkpoints, each with the same five keys (:data:`QUALITY_KEYS`).
        ``combine=distill``'s final model is no iteration's: its scores are its own
        :class:`FitReport`'s. Empty before :meth:`fit`.
        """
        return [
            {
                "iteration": row["iteration"],
                **{k: float(row[k]) for k in QUALITY_KEYS},
                "heads": {
                    half: {k: float(result.best[k]) for k in QUALITY_KEYS}
                    for half, result in self._heads[row["iteration"]].items()
                },
            }
            for row in self.iterations
        ]


class TgrIMethod(RefinedMethod, TgrMethod):
    """TGR-i (eq. 5-6): the refinement (:class:`RefinedMethod`) with TGR (eq. 4) on each
    half as iteration 0."""

    name, base = "tgr_i", "tgr"

    def initial_models(self, annotations, halves):
        pools = {}  # both halves' TGR labels first: a t0 that fails one fails before training
        for half, (demos, unlabelled) in halves.items():
            try:
                pools[half] = self.tgr_pools(annotations, demos, unlabelled)
            except T0Error as error:
                raise T0Error(
                    f"tgr_i: half {half} of D_E ({len(demos)} of {len(annotations.demos)} "
                    f"demonstrations): {error}"
                ) from None
        return {
            half: self.trainer.train(
                annotations,
                pools[half],
                None,
                tag=f"tgr_i-{half}0",
                index=index,
                labeller="tgr",
            )  # fmt: skip
            for index, half in enumerate(halves)
        }


class OrilIMethod(RefinedMethod, OrilMethod):
    """ORIL-i, ours: the paper's refinement (eq. 5-6, :class:`RefinedMethod`) with ORIL
    (eq. 2, its ``regularizer``; ``best`` picks each half's on V by ``metric``) on each half
    as iteration 0. The paper names applying the refinement to other methods as future
    work (Sec. 6)."""

    name, base = "oril_i", "oril"

    def initial_models(self, annotations, halves):
        out, chosen_by_half = {}, {}
        for h, (half, (demos, unlabelled)) in enumerate(halves.items()):
            trained = {}
            for c, regularizer in enumerate(self.candidates()):
                trained[regularizer] = self.trainer.train(
                    annotations, self.pools(annotations, regularizer, demos, unlabelled),
                    self.regularizer_loss(regularizer), tag=f"oril_i-{half}0-{regularizer}",
                    index=h * len(self.candidates()) + c, labeller="oril",
                )  # fmt: skip
            chosen = select_best(
                {reg: _quality(result) for reg, (_, result) in trained.items()}, self.config.metric
            )
            log.info("oril_i: half %s: regulariser %s has the best V %s", half, chosen,
                     self.config.metric)  # fmt: skip
            out[half], chosen_by_half[half] = trained[chosen], chosen
        self.chosen = ",".join(f"{half}:{reg}" for half, reg in chosen_by_half.items())
        return out

    def initial_heads(self) -> int:
        return 2 * len(self.candidates())


class OtMethod(RewardMethod):
    """OT labelling, ours after OTR (Luo et al., 2023): each row's reward from the optimal
    coupling between its episode and the demonstrations (:mod:`srl.rewards.ot`); nothing is
    learned. It compares the standardised next states that ``reward.ot_input`` names
    (:data:`~srl.rewards.ot.OT_INPUT_KEYS`): ``features`` and ``proprio``, or a frozen pixel
    encoder's ``pixel_embedding`` and ``proprio``, which the annotations' dataset must carry
    (an :class:`~srl.data.embeddings.EmbeddedDataset`; ``srl-reward`` opens one from
    ``obs.encoder``). Up to ``ot_demos`` demonstrations of D_E (a seeded draw) are compared."""

    name = "ot"
    supervisions = ("episode", "mixed")

    def pools(self, annotations):
        return []  # no loss: the rewards are the transport's

    def _fit(self, annotations):
        from srl.rewards.ot import StepLookupReward, ot_rewards, ot_rows

        cfg, dataset = self.config, annotations.dataset
        x = ot_rows(dataset, cfg.ot_input)
        starts = dataset.episodes.get("start").reshape(-1)
        lengths = dataset.episodes.get("length").reshape(-1)
        demos = annotations.demos.tolist()
        if len(demos) > cfg.ot_demos:
            pick = torch.randperm(len(demos), generator=torch.Generator().manual_seed(
                self.trainer.seed))[: cfg.ot_demos]  # fmt: skip
            demos = sorted(demos[i] for i in pick.tolist())
        log.info("ot: %d episodes against %d demonstrations, on %s", len(starts), len(demos),
                 cfg.ot_input)  # fmt: skip
        values = ot_rewards(x, starts.tolist(), lengths.tolist(), demos, reg=cfg.ot_reg,
                            beta=cfg.ot_beta)  # fmt: skip
        self.compared = demos
        return StepLookupReward.from_table(starts, lengths, torch.from_numpy(values))


def labelled_pools(method: RewardMethod, annotations: Annotations) -> list[Pool]:
    """sup-demo's term (eq. 7) on D_0, the episodes with per-step labels (``labelled``).

    Raises:
        ValueError: no episode has step labels (``mixed`` with ``timestep_share`` 0, or too
            few successful episodes for the share).
    """
    if len(annotations.labelled) == 0:
        raise ValueError(
            f"reward={method.name} needs episodes with per-step labels (D_0), and none was "
            f"drawn ({annotations.supervision} supervision, timestep_share="
            f"{annotations.timestep_share:g}, {len(annotations.demos)} demonstrations): raise "
            "supervision.timestep_share or supervision.budget."
        )
    rows = annotations.rows(annotations.labelled)
    return method.balanced("demos", rows, annotations.demo_labels)


class SupDemoMethod(RewardMethod):
    """sup-demo (eq. 7): L_sup on D_0 = D_E's per-step labels only (timestep supervision).

    With ``balance`` (the default) D_0's positives and negatives are two pools
    (:meth:`RewardMethod.balanced`'s departure). Under ``mixed`` supervision D_0 is the
    annotated episodes with step labels; the others are not read.
    """

    name = "sup_demo"
    supervisions = ("timestep", "mixed")

    def pools(self, annotations):
        return labelled_pools(self, annotations)


class SupAndFlatMethod(SupDemoMethod):
    """sup-and-flat (eq. 8): D_0's per-step labels plus flat 0 labels on D_U.

    The flat term weighs ``flat_weight``; the paper's eq. 8 is ``flat_weight=1`` (the
    default). With ``balance`` (the default) D_0's positives and negatives are two pools
    (:meth:`RewardMethod.balanced`'s departure).
    """

    name = "sup_and_flat"

    def pools(self, annotations):
        u = annotations.rows(annotations.unlabelled)
        flat = Pool("unlabelled", u, flat_labels(len(u), 0), weight=self.config.flat_weight)
        return [*super().pools(annotations), flat]


class GroundTruthMethod(RewardMethod):
    """GT: the true success of the next state (the upper bound, CRR-GT's reward).

    With ``learned=True`` it instead trains a classifier on the true labels of every
    step of D minus V (the ceiling of a learned reward).
    """

    name = "gt"

    def pools(self, annotations):
        ids = torch.cat([annotations.demos, annotations.unlabelled]).sort().values
        rows = annotations.rows(ids)
        return self.balanced("all", rows, row_labels(annotations.dataset, rows))

    def _fit(self, annotations):
        if not self.config.learned:
            return GroundTruthReward()
        return super()._fit(annotations)


class TgrAndSupMethod(TgrMethod):
    """TGR-and-sup, ours: one reward from both kinds of label (``supervision=mixed``).

    TGR's terms (eq. 3-4, its ``t0``) on the demonstrations with an episode label only
    (D_E minus D_0), sup-demo's term (eq. 7) on D_0's per-step labels, and one flat 0 term
    on D_U. With episode supervision it is TGR; with timestep supervision, sup-and-flat.
    The paper asks which mix of the two kinds of label is worth its cost (Sec. 6); the
    ``mixed`` supervision's ``timestep_share`` varies it at equal cost.
    """

    name = "tgr_and_sup"

    def pools(self, annotations):
        demos, labelled = annotations.demos, annotations.labelled
        episode_only = demos[~torch.isin(demos, labelled)]
        pools = []
        if len(episode_only):
            pools += self.tgr_pools(annotations, episode_only, annotations.unlabelled)
        else:
            u = annotations.rows(annotations.unlabelled)
            pools.append(Pool("unlabelled", u, flat_labels(len(u), 0)))
        if len(labelled):
            pools += labelled_pools(self, annotations)
        return pools


# ------------------------------------------------------- baselines the paper lacks
class ConstantMethod(RewardMethod):
    """``constant`` (ours, a baseline): R = 1 on every step, nothing learned or annotated.

    Offline RL can do well with a reward that says nothing on some benchmarks (Shin et
    al. 2023): where CRR with it matches CRR-GT, the task does not test the reward.
    """

    name = "constant"

    def pools(self, annotations):
        rows = annotations.rows(torch.cat([annotations.demos, annotations.unlabelled]))
        return [Pool("all", rows, flat_labels(len(rows), 1))]

    def _fit(self, annotations):
        return ConstantReward(1.0)


class DemoGroundTruthMethod(RewardMethod):
    """``gt_demos`` (ours, a baseline): the true reward on D_E's steps, 0 on D_U's and on
    every other step, nothing learned (Yu et al. 2022 label unlabelled data with zero
    reward). It tells what the unlabelled successes add: the methods that learn from D_U
    should beat it.
    """

    name = "gt_demos"

    def pools(self, annotations):
        e, u = annotations.rows(annotations.demos), annotations.rows(annotations.unlabelled)
        return [
            Pool("demos", e, row_labels(annotations.dataset, e)),
            Pool("unlabelled", u, flat_labels(len(u), 0)),
        ]

    def _fit(self, annotations):
        return DemoGroundTruthReward(annotations.demos.tolist())


METHOD_CLASSES: dict[str, type[RewardMethod]] = {
    cls.name: cls
    for cls in (
        GroundTruthMethod,
        SqilMethod,
        OrilMethod,
        TgrMethod,
        TgrIMethod,
        OrilIMethod,
        OtMethod,
        SupDemoMethod,
        SupAndFlatMethod,
        TgrAndSupMethod,
        ConstantMethod,
        DemoGroundTruthMethod,
    )
}


def make_reward_method(config: RewardConfig, **kwargs) -> RewardMethod:
    """The method ``config.method`` names; keyword arguments as :class:`RewardMethod`'s."""
    return METHOD_CLASSES[config.method](config, **kwargs)


def validation_quality(
    transform, annotations: Annotations, *, batch_size: int | None = None
) -> RewardQuality:
    """The :mod:`srl.metrics` scores of a relabelling transform's R on V's step labels.

    R is what the transform writes (thresholded if it thresholds, so a thresholded
    transform's AUC-PR is that of its {0, 1} rewards; ``srl-reward`` and the pipeline score
    the model's R itself).
    """
    rows = annotations.rows(annotations.validation)
    source = source_for(transform, annotations.dataset)
    scores = transform.relabel(source, rows=rows, batch_size=batch_size).reshape(-1)
    return reward_quality(scores, annotations.validation_labels)
