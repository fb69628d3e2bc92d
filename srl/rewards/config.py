"""The ``reward`` group's options: which method, its hyperparameters and how it trains.

One schema for every method; each option's docstring line says which method reads it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal, Optional, get_args

from srl.metrics import METRICS
from srl.metrics.reward_quality import Metric
from srl.nets.precision import PrecisionChoice

Method = Literal[
    "tgr_i",
    "tgr",
    "oril",
    "sqil",
    "sup_and_flat",
    "sup_demo",
    "gt",
    "constant",
    "gt_demos",
    "oril_i",
    "ot",
    "tgr_and_sup",
]
Regularizer = Literal["best", "none", "pu", "nnpu", "trail"]
T0Mode = Literal["step", "end"]
Combine = Literal["mean", "distill"]
#: What OT labelling compares: the feature rows, or a frozen pixel encoder's embedding.
OtInput = Literal["features", "embedding"]
METHODS: tuple[str, ...] = get_args(Method)
REGULARIZERS: tuple[str, ...] = get_args(Regularizer)
T0_MODES: tuple[str, ...] = get_args(T0Mode)
COMBINES: tuple[str, ...] = get_args(Combine)
OT_INPUTS: tuple[str, ...] = get_args(OtInput)

__all__ = [
    "COMBINES",
    "LEARNED_METHODS",
    "BINARY_METHODS",
    "takes_threshold",
    "METHODS",
    "METHOD_OPTIONS",
    "NETLESS_METHODS",
    "NET_OPTIONS",
    "OT_INPUTS",
    "RECORDED_FROM",
    "UNREAD_RECORDED_AS",
    "REGULARIZERS",
    "T0_MODES",
    "RewardConfig",
    "reads_option",
]

#: The methods that train a reward model on annotations (``gt`` reads the true reward,
#: ``constant`` and ``gt_demos`` are fixed): what model selection chooses among.
LEARNED_METHODS: tuple[str, ...] = (
    "sqil", "oril", "tgr", "tgr_i", "sup_demo", "sup_and_flat", "oril_i", "ot", "tgr_and_sup",
)  # fmt: skip
#: The methods whose R is {0, 1} by construction: SQIL's lookup of D_E (eq. 1), the true
#: reward (``gt`` unless ``learned``), the true reward on D_E only (``gt_demos``), and
#: ``constant``'s 1. ``[R >= threshold]`` is R itself for every threshold in (0, 1), so their
#: relabelling applies none (:attr:`RewardConfig.relabel_threshold`).
BINARY_METHODS: tuple[str, ...] = ("sqil", "gt", "gt_demos", "constant")
#: The learned methods that fit no net: SQIL memorises D_E (eq. 1), OT solves transport
#: problems; neither reads the net-training options (:data:`NET_OPTIONS`).
NETLESS_METHODS: tuple[str, ...] = ("sqil", "ot")
#: The options of training a reward net: read by every learned method that has one.
NET_OPTIONS: tuple[str, ...] = (
    "balance", "lr", "weight_decay", "steps", "batch_size", "eval_every", "patience",
    "metric", "hidden_dims", "augment", "pixel_channels", "pixel_precision",
)  # fmt: skip
_NET_METHODS = tuple(m for m in LEARNED_METHODS if m not in NETLESS_METHODS) + ("gt",)
#: Options only some methods read; every other option (``threshold``, ``relabel``, ...)
#: every method reads. ``gt`` reads the net options for ``learned=true``.
METHOD_OPTIONS: dict[str, tuple[str, ...]] = {
    **dict.fromkeys(NET_OPTIONS, _NET_METHODS),
    "regularizer": ("oril", "oril_i"),
    "candidates": ("oril", "oril_i"),
    "eta": ("oril", "oril_i"),
    "nnpu_beta": ("oril", "oril_i"),
    "trail_frames": ("oril", "oril_i"),
    "trail_weight": ("oril", "oril_i"),
    "t0": ("tgr", "tgr_i", "tgr_and_sup"),
    "t0_mode": ("tgr", "tgr_i", "tgr_and_sup"),
    "iterations": ("tgr_i", "oril_i"),
    "combine": ("tgr_i", "oril_i"),
    "flat_weight": ("sup_and_flat",),
    "ot_demos": ("ot",),
    "ot_reg": ("ot",),
    "ot_beta": ("ot",),
    "ot_input": ("ot",),
    "learned": ("gt",),
}
#: Options added after runs' records and the pipeline's stage keys were kept, with the value
#: every earlier record meant: :meth:`RewardConfig.record` leaves such an option out while
#: it holds that value, so the records made before it still match.
RECORDED_FROM: dict[str, object] = {"ot_input": "features"}
#: Options whose default changed for the methods that read them: a method that does not
#: read one (:meth:`RewardConfig.reads`) records it at the value every record made before
#: the change holds, so that the change runs again only the methods it concerns.
UNREAD_RECORDED_AS: dict[str, object] = {"pixel_precision": "fp32"}


def reads_option(method: str, option: str) -> bool:
    """Whether reward ``method`` reads ``reward.<option>`` (:data:`METHOD_OPTIONS`)."""
    return method in METHOD_OPTIONS.get(option, (method,))


def _choice(key: str, value, allowed) -> None:
    if value not in allowed:
        raise ValueError(
            f"reward.{key}={value!r} is not allowed; choose one of: {', '.join(allowed)}."
        )


def takes_threshold(method: str, learned: bool = False) -> bool:
    """Whether ``reward.threshold`` applies to ``method``'s relabelling: not to BC (no
    reward) nor to the {0, 1} rewards of :data:`BINARY_METHODS`, except GT learned as a
    classifier (``reward.learned``), whose R is continuous.

    Examples:
        >>> takes_threshold("tgr"), takes_threshold("sqil"), takes_threshold("gt", learned=True)
        (True, False, True)
    """
    return method != "bc" and (method not in BINARY_METHODS or (method == "gt" and learned))


@dataclass
class RewardConfig:
    """``reward``: the reward-learning method (paper Sec. 3.2-3.3) and its training.

    Attributes:
        method: ``tgr_i`` | ``tgr`` | ``oril`` | ``sqil`` | ``sup_and_flat`` |
            ``sup_demo`` | ``gt``; ``constant`` | ``gt_demos``: baselines of ours (R = 1
            everywhere; the true reward on D_E only, 0 elsewhere); ``oril_i``, ours: TGR-i's
            refinement (eq. 5-6) with ORIL (eq. 2) as iteration 0; ``ot``, ours: optimal-
            transport labelling after Luo et al. (2023), no reward net (srl.rewards.ot).
        regularizer: oril, oril_i: ``none`` (eq. 2), ``pu`` (unbiased PU with class prior
            ``eta``), ``nnpu`` (non-negative PU), ``trail`` (early frames as TRAIL's
            constraining set) or ``best`` (train ``candidates`` and keep the best on V).
        candidates: oril, oril_i with ``regularizer=best``: the regularisers tried.
        eta: oril PU: the class prior, the share of D_U that looks like D_E, in (0, 1).
        nnpu_beta: oril nnPU: the slack beta >= 0 of Kiryo et al. (2017).
        trail_frames: oril TRAIL: the first rows of every episode in the constraining set.
        trail_weight: oril TRAIL: the weight of the constraint.
        t0: tgr, tgr_i: the shared time (eq. 3), read as ``t0_mode`` says. The Hydra
            options ``reward=tgr`` and ``reward=tgr_i`` leave it ``null``, which
            :func:`srl.config.validate` fills with the task's ``task.tgr_t0``.
        t0_mode: ``step``: rows ``t >= t0`` of a demonstration are positive (the paper's
            wording); ``end``: its last ``t0`` rows are (a departure from the paper).
        iterations: tgr_i, oril_i: refinement iterations i (eq. 5-6); 0 is TGR (ORIL) on
            halves.
        combine: tgr_i, oril_i: the final model. ``distill``: one fresh model trained on all of D
            with the cross-applied labels, D^A's rows scored by R^B_i and D^B's by R^A_i;
            ``mean``: (R^A_i + R^B_i) / 2 (docs/results/rewards.md, "TGR-i's final model"). The
            paper does not say how the two make one reward: both are departures.
        learned: gt: train a classifier on the true labels of D instead of reading them.
        ot_demos: ot: at most this many demonstrations of D_E compared (a seeded draw).
        ot_reg: ot: the entropic regularisation of Sinkhorn's OT, > 0.
        ot_beta: ot: R = exp(-ot_beta * transport cost of the step), > 0.
        ot_input: ot: what it compares, each next state's ``features`` and ``proprio``
            (``features``), or a frozen pixel encoder's embedding of the cameras and
            ``proprio`` (``embedding``: ``obs.encoder``'s, cached beside the dataset, as an
            ``obs.policy=embedding`` policy reads them); standardised either way.
        flat_weight: sup_and_flat: the weight of eq. 8's flat term E_{D_U}[-log(1 - R)]
            (the paper's is 1).
        balance: sample positives and negatives equally where a loss term mixes them
            (eq. 5, 7, 8): a departure from the paper's one expectation over the set.
        lr, weight_decay: Adam's.
        steps: gradient steps per model (``None``: the scale's ``reward_steps``).
        batch_size: rows per step (``None``: the scale's ``reward_batch``).
        eval_every: steps between scores on V.
        patience: evaluations without improvement before stopping (0: never stop early).
        metric: the V metric that selects checkpoints and regularisers.
        hidden_dims: the reward head's MLP widths.
        augment: random shifts of the images while training (pixels).
        pixel_channels: the conv encoder's width (pixels).
        pixel_precision: the conv encoder's arithmetic, ``fp32`` or ``bf16`` (autocast;
            about 2x faster on CPUs with AMX, docs/results/speed.md; emulated, many times
            slower, on CPUs without native bfloat16), or ``auto``: ``bf16`` where the device
            has it natively (:func:`~srl.nets.precision.resolve_precision`).
        threshold: relabel with {0, 1} = [R >= threshold] (``None``: R itself), a
            departure of ours from the paper's r = R(s) (docs/results/training.md,
            "Learned rewards under CRR-MC's filter"). The model is trained and scored on V
            as R either way; only the relabelled copy is thresholded
            (:attr:`relabel_threshold`).
        relabel: ``srl-reward`` also writes a relabelled copy of the whole dataset D'.
        progress: tqdm bars.
        threads: torch threads while training.
    """

    method: Method = "tgr_i"
    regularizer: Regularizer = "best"
    candidates: list[str] = field(default_factory=lambda: ["pu", "nnpu", "trail"])
    eta: float = 0.5
    nnpu_beta: float = 0.0
    trail_frames: int = 10
    trail_weight: float = 1.0
    t0: Optional[int] = 150  # noqa: UP045 (null in a Hydra config: the task's tgr_t0)
    t0_mode: T0Mode = "step"
    iterations: int = 2
    combine: Combine = "distill"
    learned: bool = False
    flat_weight: float = 1.0
    ot_demos: int = 10
    ot_reg: float = 0.05
    ot_beta: float = 5.0
    ot_input: OtInput = "features"
    balance: bool = True
    lr: float = 3e-4
    weight_decay: float = 0.0
    # OmegaConf reads typing.Optional, not `int | None`.
    steps: Optional[int] = None  # noqa: UP045
    batch_size: Optional[int] = None  # noqa: UP045
    eval_every: int = 200
    patience: int = 10
    metric: Metric = "auc_pr"
    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])
    augment: bool = True
    pixel_channels: int = 32
    pixel_precision: PrecisionChoice = "fp32"
    threshold: Optional[float] = None  # noqa: UP045
    relabel: bool = True
    progress: bool = True
    threads: int = 1

    def __post_init__(self) -> None:
        _choice("method", self.method, METHODS)
        _choice("regularizer", self.regularizer, REGULARIZERS)
        for candidate in self.candidates:
            _choice("candidates[]", candidate, REGULARIZERS[1:])
        if not self.candidates:
            raise ValueError("reward.candidates must name at least one regulariser.")
        if not 0.0 < self.eta < 1.0:
            raise ValueError(f"reward.eta must lie in (0, 1), got {self.eta}.")
        if not self.flat_weight > 0.0:
            raise ValueError(f"reward.flat_weight must be > 0, got {self.flat_weight}.")
        for key in ("ot_reg", "ot_beta"):
            if not getattr(self, key) > 0.0 or not math.isfinite(getattr(self, key)):
                raise ValueError(
                    f"reward.{key} must be a positive number, got {getattr(self, key)}."
                )
        if self.ot_demos < 1:
            raise ValueError(f"reward.ot_demos must be >= 1, got {self.ot_demos}.")
        if not self.nnpu_beta >= 0.0:
            raise ValueError(f"reward.nnpu_beta must be >= 0, got {self.nnpu_beta}.")
        _choice("ot_input", self.ot_input, OT_INPUTS)
        _choice("t0_mode", self.t0_mode, T0_MODES)
        _choice("combine", self.combine, COMBINES)
        _choice("metric", self.metric, METRICS)
        _choice("pixel_precision", self.pixel_precision, get_args(PrecisionChoice))
        if self.t0 is None and reads_option(self.method, "t0"):
            raise ValueError(
                f"reward.t0 is null for reward.method={self.method!r}: give one, or validate "
                "the composed config (srl.config.validate), which takes the task's task.tgr_t0."
            )
        for key, low in (("t0", 0), ("iterations", 0), ("trail_frames", 1), ("eval_every", 1),
                         ("patience", 0), ("threads", 1), ("pixel_channels", 1)):  # fmt: skip
            if getattr(self, key) is not None and getattr(self, key) < low:
                raise ValueError(f"reward.{key} must be >= {low}, got {getattr(self, key)}.")
        for key in ("steps", "batch_size"):
            value = getattr(self, key)
            if value is not None and value < 1:
                raise ValueError(f"reward.{key} must be >= 1 (or null), got {value}.")
        if not self.lr > 0 or not math.isfinite(self.lr):
            raise ValueError(f"reward.lr must be a positive number, got {self.lr}.")
        if self.threshold is not None and not 0.0 < self.threshold < 1.0:
            raise ValueError(
                f"reward.threshold must lie in (0, 1) or be null, got {self.threshold}."
            )
        if any(width < 1 for width in self.hidden_dims):
            raise ValueError(f"reward.hidden_dims must be positive, got {self.hidden_dims}.")

    @property
    def relabel_threshold(self) -> float | None:
        """The threshold the relabelling applies: ``threshold``, or ``None`` for the methods
        of :data:`BINARY_METHODS`, whose R it would leave as it is.

        Examples:
            >>> RewardConfig(method="tgr", threshold=0.5).relabel_threshold
            0.5
            >>> RewardConfig(method="sqil", threshold=0.5).relabel_threshold is None
            True
            >>> RewardConfig(method="gt", learned=True, threshold=0.5).relabel_threshold
            0.5
        """
        return self.threshold if takes_threshold(self.method, self.learned) else None

    @property
    def reads_embedding(self) -> bool:
        """Whether this reward reads a frozen pixel encoder's embedding (``ot`` with
        ``ot_input=embedding``): the composition layer then opens the dataset with its
        cache of ``obs.encoder``'s embeddings (:func:`srl.jobs.reward.run_reward`)."""
        return self.method == "ot" and self.ot_input == "embedding"

    def reads(self, option: str) -> bool:
        """Whether this reward reads ``reward.<option>`` (:func:`reads_option`; ``gt``
        reads the net options only when ``learned``).

        Examples:
            >>> RewardConfig(method="tgr").reads("pixel_precision")
            True
            >>> RewardConfig(method="gt").reads("pixel_precision")
            False
            >>> RewardConfig(method="gt", learned=True).reads("pixel_precision")
            True
        """
        if self.method == "gt" and not self.learned and option in NET_OPTIONS:
            return False
        return reads_option(self.method, option)

    def record(self) -> dict:
        """Every option, JSON-ready, as a run's record and the pipeline's reward-stage key
        hold them: those of :data:`RECORDED_FROM` only where they depart from the value
        that the records made before them meant, and those of :data:`UNREAD_RECORDED_AS`
        at that value for a method that does not read them.

        Examples:
            >>> "ot_input" in RewardConfig(method="ot").record()
            False
            >>> RewardConfig(method="ot", ot_input="embedding").record()["ot_input"]
            'embedding'
        """
        options = {
            k: v for k, v in dataclasses.asdict(self).items()
            if k not in RECORDED_FROM or v != RECORDED_FROM[k]
        }  # fmt: skip
        for option, value in UNREAD_RECORDED_AS.items():
            if not self.reads(option):
                options[option] = value
        return options
