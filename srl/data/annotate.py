"""The annotation simulator: what the paper's human annotators would give, from the hidden truth.

Splits a dataset D' into the reward-learning half D, the demonstrations D_E (or the
timestep-annotated D_0), the validation set V, the unlabelled rest D_U and TGR-i's halves.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Literal, Optional, get_args

import torch

from srl.data.dataset import TrajectoryDataset

log = logging.getLogger(__name__)

Supervision = Literal["episode", "timestep", "mixed"]
SUPERVISIONS: tuple[str, ...] = get_args(Supervision)
#: What ``supervision.kind`` may ask for: one of the simulator's supervisions, or ``active``
#: (ours): episode labels of the episodes a reward ensemble disagrees on most
#: (:mod:`srl.rewards.active`), whose annotations are episode-level.
SupervisionKind = Literal["episode", "timestep", "mixed", "active"]
SUPERVISION_KINDS: tuple[str, ...] = get_args(SupervisionKind)
Chooser = Literal["disagreement", "random"]
CHOOSERS: tuple[str, ...] = get_args(Chooser)
Member = Literal["tgr", "oril"]
MEMBERS: tuple[str, ...] = get_args(Member)
#: The paper's draw probabilities of a successful episode into D_E (Sec. 4.1); ``mixed``
#: spends the episode level's budget on both kinds of label.
PROBABILITY = {"episode": Fraction(1, 16), "timestep": Fraction(1, 128), "mixed": Fraction(1, 16)}
BUDGETS = (1, 2, 4, 8)
#: What one timestep-annotated episode costs in episode labels, by default: the paper's
#: ratio of the two draw probabilities (1/16 against 1/128).
TIMESTEP_COST = 8.0

__all__ = [
    "ACTIVE_KEYS",
    "BUDGETS",
    "CHOOSERS",
    "MEMBERS",
    "MIX_KEYS",
    "PROBABILITY",
    "SUPERVISIONS",
    "SUPERVISION_KINDS",
    "AnnotationError",
    "Annotations",
    "Supervision",
    "SupervisionConfig",
    "TIMESTEP_COST",
    "annotate",
    "annotate_shown",
    "reveal_success",
    "unused_keys",
]


#: The episode-id sets of :class:`Annotations`, as saved.
_SETS = ("reward", "policy_only", "demos", "labelled", "validation", "unlabelled") + (
    "demos_a",
    "demos_b",
    "unlabelled_a",
    "unlabelled_b",
)


class AnnotationError(ValueError):
    """The simulated annotators cannot give what a method needs (e.g. no demonstration)."""


@dataclass
class SupervisionConfig:
    """``supervision``: what the simulated annotators give (the paper's Sec. 4.1).

    Attributes:
        kind: ``episode`` (D_E: successful episodes, p = 1/16), ``timestep`` (D_0:
            successful episodes with per-step labels, p = 1/128), ``mixed`` (ours: both,
            at the episode level's annotation cost; see :func:`annotate`) or ``active``
            (ours: the annotator is shown ``episodes`` episodes of D minus V, chosen round
            by round by a reward ensemble's disagreement; :mod:`srl.rewards.active`).
        budget: the multiplier of p: 1, 2, 4 or 8 (the supplementary study).
        probability: p; the supervision group sets the scale's (``scale.episode_probability``
            or ``scale.timestep_probability``); ``None``: the paper's.
        timestep_share: ``mixed`` only: the share of the annotation cost spent on
            timestep labels (0: all episode labels, 1: all timestep labels).
        timestep_cost: ``mixed`` only: k, what one timestep-annotated episode costs in
            episode labels (the paper's ratio of p's: 8).
        reward_fraction: the share of D' that reward learning sees (D).
        validation_fraction: the share of D annotated per step as V; the supervision group
            sets the scale's (``scale.validation_fraction``).
        episodes: ``active`` only: the budget, the number of episodes shown to the
            annotator (successes and failures alike), >= 1.
        rounds: ``active`` only: the rounds they are shown in (round 0 at random), at most
            ``episodes``.
        ensemble: ``active`` only: the reward models whose disagreement chooses, >= 2.
        chooser: ``active`` only: ``disagreement`` (the ensemble's) or ``random`` (the
            same rounds and counts, chosen at random: the baseline).
        member: ``active`` only: the ensemble's episode-level method, ``tgr`` or ``oril``
            (ORIL without a regulariser).
        member_t0: ``active`` only, with ``member=tgr``: TGR's t0 (the group sets the
            task's ``task.tgr_t0``).
        member_steps: ``active`` only: gradient steps per ensemble model and round.
        member_batch: ``active`` only: rows per step of an ensemble model.
        member_obs: ``active`` only: what the ensemble reads, ``features`` or ``pixels``
            (the group sets ``obs.reward``).
    """

    kind: SupervisionKind = "episode"
    budget: int = 1
    probability: Optional[float] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    reward_fraction: float = 0.5
    validation_fraction: float = 0.025
    timestep_share: float = 0.5
    timestep_cost: float = TIMESTEP_COST
    episodes: int = 64
    rounds: int = 4
    ensemble: int = 3
    chooser: Chooser = "disagreement"
    member: Member = "tgr"
    member_t0: int = 150
    member_steps: int = 300
    member_batch: int = 128
    member_obs: Literal["features", "pixels"] = "features"

    def __post_init__(self) -> None:
        if self.kind not in SUPERVISION_KINDS:
            raise ValueError(
                f"supervision.kind={self.kind!r} is not allowed; choose one of: "
                f"{', '.join(SUPERVISION_KINDS)}."
            )
        if self.budget not in BUDGETS:
            raise ValueError(
                f"supervision.budget={self.budget!r} is not allowed; choose one of: 1, 2, 4, 8."
            )
        for key in ("probability", "reward_fraction", "validation_fraction"):
            value = getattr(self, key)
            if value is not None and not 0.0 < value <= 1.0:
                raise ValueError(f"supervision.{key} must lie in (0, 1], got {value}.")
        _check_mix(self.timestep_share, self.timestep_cost, "supervision.")
        self._check_active()

    def _check_active(self) -> None:
        for key, allowed in (("chooser", CHOOSERS), ("member", MEMBERS),
                             ("member_obs", ("features", "pixels"))):  # fmt: skip
            if getattr(self, key) not in allowed:
                raise ValueError(
                    f"supervision.{key}={getattr(self, key)!r} is not allowed; choose one of: "
                    f"{', '.join(allowed)}."
                )
        for key, low in (("episodes", 1), ("rounds", 1), ("ensemble", 2), ("member_t0", 0),
                         ("member_steps", 1), ("member_batch", 1)):  # fmt: skip
            if getattr(self, key) < low:
                raise ValueError(f"supervision.{key} must be >= {low}, got {getattr(self, key)}.")
        if self.rounds > self.episodes:
            raise ValueError(
                f"supervision.rounds={self.rounds} is more than supervision.episodes="
                f"{self.episodes}: every round shows at least one episode."
            )

    def kwargs(self) -> dict:
        """The keyword arguments of :func:`annotate`; with ``active``, of the draw of D, V
        and the policy's half that the active loop starts from (episode level, p = 1: its
        D_E is not used, and V does not depend on p)."""
        if self.kind == "active":
            return {
                "supervision": "episode", "budget": 1, "probability": 1.0,
                "reward_fraction": self.reward_fraction,
                "validation_fraction": self.validation_fraction,
            }  # fmt: skip
        mixed = (
            {"timestep_share": self.timestep_share, "timestep_cost": self.timestep_cost}
            if self.kind == "mixed" else {}
        )  # fmt: skip
        return {
            "supervision": self.kind, "budget": self.budget, "probability": self.probability,
            "reward_fraction": self.reward_fraction,
            "validation_fraction": self.validation_fraction, **mixed,
        }  # fmt: skip

    def active_kwargs(self) -> dict:
        """``active``'s options: the keyword arguments of
        :func:`srl.rewards.active.annotate_actively` that this group decides."""
        return {key: getattr(self, key) for key in ACTIVE_KEYS}

    def result_tag(self) -> tuple[str, int]:
        """How a result names these annotations, ``(supervision, budget)``: the kind and
        the multiplier; with ``active``, ``active_<chooser>`` and the episodes shown; with
        ``mixed``, ``mixed_f<share>_k<cost>`` (e.g. ``mixed_f0.25_k8``) and the multiplier.

        Examples:
            >>> SupervisionConfig(kind="mixed", timestep_share=0.25).result_tag()
            ('mixed_f0.25_k8', 1)
        """
        if self.kind == "active":
            return f"active_{self.chooser}", int(self.episodes)
        if self.kind == "mixed":
            return f"mixed_f{self.timestep_share:g}_k{self.timestep_cost:g}", int(self.budget)
        return str(self.kind), int(self.budget)

    def result_fields(self) -> dict:
        """:meth:`result_tag` as the ``supervision`` and ``budget`` fields of a result
        (srl-reward's metrics.json, srl-pipeline's result.json)."""
        return dict(zip(("supervision", "budget"), self.result_tag()))

    def record(self) -> dict:
        """The options that decide the annotations, JSON-ready: ``mixed``'s and ``active``'s
        own (:func:`unused_keys`) only with them, so the paper's two kinds keep their records."""
        drop = unused_keys(self.kind)
        return {k: v for k, v in dataclasses.asdict(self).items() if k not in drop}


#: The options of ``supervision`` that only ``mixed`` reads.
MIX_KEYS = ("timestep_share", "timestep_cost")
#: The options of ``supervision`` that only ``active`` reads.
ACTIVE_KEYS = (
    "episodes", "rounds", "ensemble", "chooser", "member", "member_t0", "member_steps",
    "member_batch", "member_obs",
)  # fmt: skip


def unused_keys(kind: str) -> tuple[str, ...]:
    """The options of ``supervision`` that decide nothing for ``kind``: left out of its
    records and hashes, so the kinds that do not read them keep theirs."""
    return (() if kind == "mixed" else MIX_KEYS) + (() if kind == "active" else ACTIVE_KEYS)


def _check_mix(share: float, cost: float, prefix: str = "") -> None:
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"{prefix}timestep_share must lie in [0, 1], got {share}.")
    if not cost > 0.0:
        raise ValueError(f"{prefix}timestep_cost must be positive, got {cost}.")


def _ids(t: torch.Tensor) -> list[int]:
    return [int(i) for i in t.tolist()]


@dataclass
class Annotations:
    """Episode ids of each set, and the step labels the annotators gave.

    All ids index ``dataset``'s episodes. Step labels are float 0/1 tensors of shape
    ``(rows,)``, one per row of ``dataset.episode_rows(ids)`` in that order; a row's label
    is the success of the state *after* it, the state its ``("next", "reward")`` scores.

    Attributes:
        dataset: the dataset, opened without the hidden ground truth.
        supervision: ``"episode"`` (D_E: whole successful episodes), ``"timestep"``
            (D_0: successful episodes with per-step labels) or ``"mixed"`` (both).
        budget: the multiplier of the draw probability (1, 2, 4 or 8).
        probability: the draw probability of a successful episode of D into D_E (``mixed``:
            the annotation cost's rate, in episode labels per successful episode).
        seed: the seed every draw was made with.
        reward: D, the episodes the reward may learn from (including V).
        policy_only: D' minus D: never seen by reward learning.
        demos: D_E (or D_0), successful episodes of D minus V; with ``mixed``, every
            annotated one, with or without step labels.
        labelled: the episodes of ``demos`` with per-step labels (D_0): all of them with
            ``timestep``, none with ``episode``, a subset with ``mixed``.
        validation: V, held out of reward training, with per-step labels.
        unlabelled: D_U = D minus (D_E and V).
        demos_a, demos_b, unlabelled_a, unlabelled_b: TGR-i's random halves.
        validation_labels: per-step labels of V.
        demo_labels: per-step labels of D_0, one per row of ``labelled`` (``None`` with
            episode supervision).
        timestep_share, timestep_cost: ``mixed``'s (see :func:`annotate`); 1 and 8 with
            ``timestep``, 0 and 8 with ``episode``.
    """

    dataset: TrajectoryDataset
    supervision: Supervision
    budget: int
    probability: float
    seed: int
    reward: torch.Tensor
    policy_only: torch.Tensor
    demos: torch.Tensor
    validation: torch.Tensor
    unlabelled: torch.Tensor
    demos_a: torch.Tensor
    demos_b: torch.Tensor
    unlabelled_a: torch.Tensor
    unlabelled_b: torch.Tensor
    validation_labels: torch.Tensor
    demo_labels: torch.Tensor | None = None
    counts: dict = field(default_factory=dict)
    labelled: torch.Tensor = field(default_factory=lambda: torch.zeros(0, dtype=torch.int64))
    timestep_share: float = 0.0
    timestep_cost: float = TIMESTEP_COST

    def rows(self, ids: torch.Tensor) -> torch.Tensor:
        """Storage rows of episodes ``ids`` (in order)."""
        return self.dataset.episode_rows(ids)

    def step_index(self, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """For each row of ``ids``' episodes, its step within the episode and the length.

        Returns:
            ``(t, length)``, both ``(rows,)`` int64: ``t`` in ``[0, length)``.
        """
        lengths = self.dataset.episodes.get("length")[ids].reshape(-1)
        t = torch.cat([torch.arange(n) for n in lengths.tolist()]) if len(ids) else lengths[:0]
        return t, torch.repeat_interleave(lengths, lengths)

    def summary(self) -> str:
        """One line of counts, like the paper's "181, 199, 206, 371" (Sec. 4.1)."""
        c = self.counts
        kind = {"episode": "D_E", "timestep": "D_0 (timestep labels)", "mixed": "D_E"}[
            self.supervision
        ]
        mixed = (
            f", {c['labelled']} of them with step labels (D_0; share {self.timestep_share:g} "
            f"of the cost, k={self.timestep_cost:g}; cost {c['annotation_cost']:g} episode labels)"
            if self.supervision == "mixed" else ""
        )  # fmt: skip
        return (
            f"D'={c['episodes']} episodes; D={c['reward']} ({c['reward_successful']} successful); "
            f"{kind}={c['demos']} episodes, {c['demo_steps']} steps{mixed} "
            f"(p={self.probability:.4g}, budget {self.budget}x, "
            f"{c['demos_expected']:.1f} expected); V={c['validation']} episodes "
            f"({c['validation_successful']} successful, {c['validation_positive_steps']}/"
            f"{c['validation_steps']} positive steps); D_U={c['unlabelled']}; "
            f"halves D_E {c['demos_a']}/{c['demos_b']}, D_U {c['unlabelled_a']}/"
            f"{c['unlabelled_b']}"
        )

    def to_dict(self) -> dict:
        """The ids, settings and counts, JSON-ready (the labels stay out)."""
        names = _SETS
        return {
            "dataset": str(self.dataset.root),
            "content_hash": self.dataset.manifest.content_hash,
            "supervision": self.supervision,
            "budget": self.budget,
            "probability": self.probability,
            "seed": self.seed,
            "timestep_share": self.timestep_share,
            "timestep_cost": self.timestep_cost,
            "counts": self.counts,
            **{name: _ids(getattr(self, name)) for name in names},
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path: str | Path, dataset: TrajectoryDataset | str | Path) -> Annotations:
        """The annotations :meth:`save` wrote for ``dataset``, with the annotators' step
        labels read again from its hidden ground truth (the labels are not saved).

        Raises:
            AnnotationError: ``path`` is not such a file, or was made on another dataset
                (its ``content_hash`` differs) or holds ids outside the dataset.
        """
        if not isinstance(dataset, TrajectoryDataset):
            dataset = TrajectoryDataset(dataset)
        try:
            saved = json.loads(Path(path).read_text())
            if "labelled" not in saved:  # written before mixed supervision: derived
                saved["labelled"] = saved["demos"] if saved["supervision"] == "timestep" else []
                saved["timestep_share"] = float(saved["supervision"] == "timestep")
            ids = {name: torch.tensor(saved[name], dtype=torch.int64) for name in _SETS}
            settings = {key: saved[key] for key in ("supervision", "budget", "probability", "seed")}
            settings["timestep_share"] = float(saved["timestep_share"])
            settings["timestep_cost"] = float(saved.get("timestep_cost", TIMESTEP_COST))
            counts, content_hash = dict(saved["counts"]), saved["content_hash"]
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise AnnotationError(
                f"{path}: not an annotations file of this srl ({type(error).__name__}: {error}); "
                "annotate again (srl-reward or the pipeline's annotate stage)."
            ) from None
        if content_hash != dataset.manifest.content_hash:
            raise AnnotationError(
                f"{path} annotates a dataset with content hash {str(content_hash)[:12]}, but "
                f"{dataset.root} has {dataset.manifest.content_hash[:12]}; annotate it again."
            )
        n = dataset.num_episodes
        for name, values in ids.items():
            if values.ndim != 1 or (
                len(values) and not 0 <= int(values.min()) <= int(values.max()) < n
            ):
                raise AnnotationError(f"{path}: {name} holds episode ids outside 0..{n - 1}.")
        success, _ = _ground_truth(dataset.root)
        rows = dataset.episode_rows
        return cls(
            dataset=dataset, **settings, **ids, counts=counts,
            validation_labels=success[rows(ids["validation"])],
            demo_labels=(
                None if settings["supervision"] == "episode" else success[rows(ids["labelled"])]
            ),
        )  # fmt: skip


def _ground_truth(root: Path) -> tuple[torch.Tensor, torch.Tensor]:
    """``(gt_success per row as float (N,), gt_solved per episode as bool (E,))``."""
    gt = TrajectoryDataset(root, with_ground_truth=True, check_values=False)
    success = gt.storage.get(slice(None)).get("gt_success")
    solved = gt.episodes.get("gt_solved").reshape(-1).bool().clone()
    return torch.as_tensor(success).reshape(-1).float().clone(), solved


def _halves(ids: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    perm = ids[torch.randperm(len(ids), generator=generator)]
    cut = (len(ids) + 1) // 2
    return perm[:cut].sort().values, perm[cut:].sort().values


def _split(
    dataset: TrajectoryDataset, solved: torch.Tensor, demos: torch.Tensor,
    unlabelled: torch.Tensor, seed: int,
) -> tuple[dict, dict]:  # fmt: skip
    """TGR-i's halves A and B of D_E and D_U (drawn with seed ``seed + 1``), and the counts
    of D_E, D_U and the halves."""
    gh = torch.Generator().manual_seed(seed + 1)
    demos_a, demos_b = _halves(demos, gh)  # D_E's first, then D_U's: one generator
    unlabelled_a, unlabelled_b = _halves(unlabelled, gh)
    halves = {"demos_a": demos_a, "demos_b": demos_b, "unlabelled_a": unlabelled_a,
              "unlabelled_b": unlabelled_b}  # fmt: skip
    counts = {
        "demos": len(demos),
        "demo_steps": len(dataset.episode_rows(demos)),
        "unlabelled": len(unlabelled),
        "unlabelled_successful": int(solved[unlabelled].sum()),
        **{name: len(ids) for name, ids in halves.items()},
    }
    return halves, counts


def annotate(
    dataset: TrajectoryDataset | str | Path,
    *,
    supervision: Supervision = "episode",
    seed: int = 0,
    budget: int = 1,
    probability: float | None = None,
    reward_fraction: float = 0.5,
    validation_fraction: float = 0.025,
    timestep_share: float = 0.5,
    timestep_cost: float = TIMESTEP_COST,
) -> Annotations:
    """Simulates the annotators on ``dataset`` (D'), deterministically by ``seed``.

    1. D: a random ``reward_fraction`` of D''s episodes (the rest is for the policy only).
    2. V: a random ``validation_fraction`` of D's episodes (at least one), annotated per
       step. It is drawn before D_E and independently of the supervision and the budget,
       so every method and budget is scored on the same V.
    3. D_E: every successful episode of D minus V, each drawn with probability
       ``budget * p``, p = 1/16 (episode level) or 1/128 (timestep level, with per-step
       labels). One uniform number per episode decides it, so budgets nest: the 1x
       demonstrations are among the 2x ones, and the timestep-level D_0 is among the
       episode-level D_E of the same seed.
    4. D_U = D minus (D_E and V); halves A and B of D_E and D_U for TGR-i.

    ``mixed`` (ours) gives both kinds of label at the episode level's cost: with share
    f of the cost on timestep labels, each costing k = ``timestep_cost`` episode labels, a
    successful episode is annotated per step (D_0) when its draw is below f * budget * p / k
    and by its episode label only when it lies between that and f * budget * p / k +
    (1 - f) * budget * p. Either way it is in D_E (``demos``); D_0 is ``labelled``. The
    expected cost, ``budget * p`` per successful episode, does not depend on f; f = 0 is
    the episode level's D_E and f = 1, with k = 8, the timestep level's D_0 of the same
    seed (p = 1/16 and 1/128).

    Args:
        dataset: a :class:`TrajectoryDataset` or its directory.
        supervision: ``"episode"`` or ``"timestep"``.
        seed: decides every draw.
        budget: 1, 2, 4 or 8 (the supplementary study's multipliers).
        probability: overrides p (then ``budget`` still multiplies it).
        reward_fraction: the share of D' in D (the paper: half).
        validation_fraction: the share of D in V (the paper: about 2.5%).
        timestep_share, timestep_cost: ``mixed`` only: f and k above.

    Returns:
        :class:`Annotations`; its summary is logged.

    Raises:
        AnnotationError: when no successful episode is drawn into D_E (too small a
            dataset or budget), or V holds no successful or no failed step.
        ValueError: on an unknown supervision, a budget other than 1, 2, 4 or 8, a
            fraction or probability outside (0, 1], a share outside [0, 1] or a cost that
            is not positive.
    """
    if supervision not in SUPERVISIONS:
        raise ValueError(
            f"supervision={supervision!r} is not allowed; choose one of: {', '.join(SUPERVISIONS)}."
        )
    if budget not in BUDGETS:
        raise ValueError(f"budget={budget!r} is not allowed; choose one of: 1, 2, 4, 8.")
    for name, value in (("reward_fraction", reward_fraction), ("probability", probability)):
        if value is not None and not 0.0 < value <= 1.0:
            raise ValueError(f"{name} must lie in (0, 1], got {value}.")
    if not 0.0 < validation_fraction < 1.0:
        raise ValueError(f"validation_fraction must lie in (0, 1), got {validation_fraction}.")
    _check_mix(timestep_share, timestep_cost)
    if supervision != "mixed":  # what the labels are, whatever was passed
        timestep_share = float(supervision == "timestep")
    if not isinstance(dataset, TrajectoryDataset):
        dataset = TrajectoryDataset(dataset)
    success, solved = _ground_truth(dataset.root)
    p = float(PROBABILITY[supervision] if probability is None else probability)
    p_eff = min(1.0, budget * p)
    g = torch.Generator().manual_seed(seed)
    n = dataset.num_episodes
    perm = torch.randperm(n, generator=g)
    n_reward = max(1, round(reward_fraction * n))
    reward, policy_only = perm[:n_reward].sort().values, perm[n_reward:].sort().values
    n_val = max(1, round(validation_fraction * n_reward))
    val_perm = reward[torch.randperm(n_reward, generator=g)]
    validation, rest = val_perm[:n_val].sort().values, val_perm[n_val:].sort().values
    # One draw per episode of D', made whatever the supervision and budget: budgets nest.
    draws = torch.rand(n, generator=g)
    if supervision == "mixed":
        p_labelled = timestep_share * p_eff / timestep_cost
        p_demo = p_labelled + (1.0 - timestep_share) * p_eff
        if p_demo > 1.0:
            raise ValueError(
                f"mixed supervision draws with probability {p_demo:.4g} > 1 (p={p:.4g}, budget "
                f"{budget}x, timestep_share={timestep_share}, timestep_cost={timestep_cost}); "
                "lower the budget or the probability."
            )
    else:
        p_labelled = p_eff if supervision == "timestep" else 0.0
        p_demo = p_eff
    demos = rest[solved[rest] & (draws[rest] < p_demo)]
    labelled = demos[draws[demos] < p_labelled]
    unlabelled = rest[~torch.isin(rest, demos)]
    expected = p_demo * int(solved[rest].sum())
    if len(demos) == 0:
        raise AnnotationError(
            f"no successful episode drawn into D_E: D holds {n_reward} of the dataset's {n} "
            f"episodes, {int(solved[rest].sum())} successful outside V, each drawn with "
            f"probability {p_eff:.4g} ({supervision} level, p={p:.4g}, budget {budget}x), "
            f"{expected:.2f} expected. Use a larger dataset (scale=cpu or paper), a larger budget "
            f"(supervision.budget=2|4|8), episode-level supervision, or a higher "
            f"supervision.probability."
        )
    rows = dataset.episode_rows
    validation_labels = success[rows(validation)]
    n_pos = int(validation_labels.sum())
    if n_pos in (0, len(validation_labels)):
        raise AnnotationError(
            f"V's {n_val} episodes ({len(validation_labels)} steps) hold {n_pos} successful "
            "steps: the metrics need both successful and failed steps. Raise "
            "supervision.validation_fraction, use a larger dataset or another seed."
        )
    halves, set_counts = _split(dataset, solved, demos, unlabelled, seed)
    cost = (len(demos) - len(labelled)) + timestep_cost * len(labelled)
    counts = {
        "episodes": n,
        "reward": n_reward,
        "reward_successful": int(solved[reward].sum()),
        "policy_only": len(policy_only),
        **set_counts,
        "demos_expected": expected,
        "labelled": len(labelled),
        "labelled_steps": len(rows(labelled)),
        "annotation_cost": float(cost),
        "validation": n_val,
        "validation_successful": int(solved[validation].sum()),
        "validation_steps": len(validation_labels),
        "validation_positive_steps": n_pos,
    }
    annotations = Annotations(
        dataset=dataset,
        supervision=supervision,
        budget=budget,
        probability=p_eff,
        seed=seed,
        reward=reward,
        policy_only=policy_only,
        demos=demos,
        validation=validation,
        unlabelled=unlabelled,
        **halves,
        validation_labels=validation_labels,
        demo_labels=None if supervision == "episode" else success[rows(labelled)],
        counts=counts,
        labelled=labelled,
        timestep_share=float(timestep_share),
        timestep_cost=float(timestep_cost),
    )
    log.info("annotations (%s, seed %d): %s", dataset.root.name, seed, annotations.summary())
    return annotations


# ---------------------------------------------------------------- active annotation (ours)
def _solved(root: Path) -> torch.Tensor:
    """``gt_solved`` per episode, bool ``(E,)``."""
    gt = TrajectoryDataset(root, with_ground_truth=True, check_values=False)
    return gt.episodes.get("gt_solved").reshape(-1).bool().clone()


def _check_shown(base: Annotations, ids: torch.Tensor) -> torch.Tensor:
    ids = torch.as_tensor(ids, dtype=torch.int64).reshape(-1)
    outside = ids[~torch.isin(ids, base.reward) | torch.isin(ids, base.validation)]
    if len(outside):
        raise ValueError(
            f"episodes {_ids(outside[:5])} are not in D minus V: the annotator is only shown "
            "episodes of D minus V (V is annotated per step, the rest is the policy's)."
        )
    return ids


def reveal_success(base: Annotations, ids: torch.Tensor) -> torch.Tensor:
    """The annotator's answer for each episode of ``ids`` shown to them: whether it succeeded.

    Args:
        base: the annotations whose D and V the episodes are drawn from.
        ids: episode ids of D minus V, ``(n,)``.

    Returns:
        ``(n,)`` bool, in ``ids``' order.

    Raises:
        ValueError: an id outside D minus V.
    """
    ids = _check_shown(base, ids)
    return _solved(base.dataset.root)[ids]


def annotate_shown(base: Annotations, shown: torch.Tensor, *, rounds: int = 1) -> Annotations:
    """The episode-level annotations of an annotator shown the episodes ``shown``: D_E is
    their successes, D_U the rest of D minus V (shown failures included, labelled 0 like
    every unlabelled row); D, V and the policy's half are ``base``'s.

    TGR-i's halves are drawn as :func:`annotate` draws them (seed ``base.seed + 1``).
    ``probability`` is the share of D minus V shown, ``counts["demos_expected"]`` the
    successes a random choice of as many episodes finds on average, and the counts add
    ``annotated`` (episodes shown: the cost), ``annotated_successful`` and ``rounds``.

    Raises:
        ValueError: an episode shown twice, or outside D minus V.
    """
    shown = _check_shown(base, shown)
    if len(torch.unique(shown)) != len(shown):
        raise ValueError("an episode was shown twice: each is annotated once.")
    solved = _solved(base.dataset.root)
    rest = base.reward[~torch.isin(base.reward, base.validation)]
    demos = shown[solved[shown]].sort().values
    unlabelled = rest[~torch.isin(rest, demos)]
    halves, set_counts = _split(base.dataset, solved, demos, unlabelled, base.seed)
    share = len(shown) / max(1, len(rest))
    counts = (
        dict(base.counts)
        | set_counts
        | {
            "demos_expected": share * int(solved[rest].sum()),
            "labelled": 0,
            "labelled_steps": 0,
            "annotation_cost": float(len(shown)),
            "annotated": len(shown),
            "annotated_successful": len(demos),
            "rounds": int(rounds),
        }
    )
    return dataclasses.replace(
        base, supervision="episode", budget=1, probability=share, demos=demos,
        unlabelled=unlabelled, **halves, demo_labels=None, counts=counts,
        labelled=torch.zeros(0, dtype=torch.int64), timestep_share=0.0,
    )  # fmt: skip
