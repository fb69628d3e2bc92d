"""The annotation simulator: what the paper's human annotators would give, from the hidden truth.

Splits a dataset D' into the reward-learning half D, the demonstrations D_E (or the
timestep-annotated D_0), the validation set V, the unlabelled rest D_U and TGR-i's halves.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Literal, Optional, get_args

import torch

from srl.data.dataset import TrajectoryDataset

log = logging.getLogger(__name__)

Supervision = Literal["episode", "timestep"]
SUPERVISIONS: tuple[str, ...] = get_args(Supervision)
#: The paper's draw probabilities of a successful episode into D_E (Sec. 4.1).
PROBABILITY = {"episode": Fraction(1, 16), "timestep": Fraction(1, 128)}
BUDGETS = (1, 2, 4, 8)

__all__ = [
    "BUDGETS",
    "PROBABILITY",
    "SUPERVISIONS",
    "AnnotationError",
    "Annotations",
    "Supervision",
    "SupervisionConfig",
    "annotate",
]


#: The episode-id sets of :class:`Annotations`, as saved.
_SETS = ("reward", "policy_only", "demos", "validation", "unlabelled") + (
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
        kind: ``episode`` (D_E: successful episodes, p = 1/16) or ``timestep`` (D_0:
            successful episodes with per-step labels, p = 1/128).
        budget: the multiplier of p: 1, 2, 4 or 8 (the supplementary study).
        probability: p; the supervision group sets the scale's (``scale.episode_probability``
            or ``scale.timestep_probability``); ``None``: the paper's.
        reward_fraction: the share of D' that reward learning sees (D).
        validation_fraction: the share of D annotated per step as V; the supervision group
            sets the scale's (``scale.validation_fraction``).
    """

    kind: Supervision = "episode"
    budget: int = 1
    probability: Optional[float] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    reward_fraction: float = 0.5
    validation_fraction: float = 0.025

    def __post_init__(self) -> None:
        if self.kind not in SUPERVISIONS:
            raise ValueError(
                f"supervision.kind={self.kind!r} is not allowed; choose one of: "
                f"{', '.join(SUPERVISIONS)}."
            )
        if self.budget not in BUDGETS:
            raise ValueError(
                f"supervision.budget={self.budget!r} is not allowed; choose one of: 1, 2, 4, 8."
            )
        for key in ("probability", "reward_fraction", "validation_fraction"):
            value = getattr(self, key)
            if value is not None and not 0.0 < value <= 1.0:
                raise ValueError(f"supervision.{key} must lie in (0, 1], got {value}.")

    def kwargs(self) -> dict:
        """The keyword arguments of :func:`annotate`."""
        return {
            "supervision": self.kind, "budget": self.budget, "probability": self.probability,
            "reward_fraction": self.reward_fraction,
            "validation_fraction": self.validation_fraction,
        }  # fmt: skip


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
        supervision: ``"episode"`` (D_E: whole successful episodes) or ``"timestep"``
            (D_0: successful episodes with per-step labels).
        budget: the multiplier of the draw probability (1, 2, 4 or 8).
        probability: the draw probability of a successful episode of D into D_E.
        seed: the seed every draw was made with.
        reward: D, the episodes the reward may learn from (including V).
        policy_only: D' minus D: never seen by reward learning.
        demos: D_E (or D_0), successful episodes of D minus V.
        validation: V, held out of reward training, with per-step labels.
        unlabelled: D_U = D minus (D_E and V).
        demos_a, demos_b, unlabelled_a, unlabelled_b: TGR-i's random halves.
        validation_labels: per-step labels of V.
        demo_labels: per-step labels of D_0 (timestep supervision only, else ``None``).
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
        kind = "D_E" if self.supervision == "episode" else "D_0 (timestep labels)"
        return (
            f"D'={c['episodes']} episodes; D={c['reward']} ({c['reward_successful']} successful); "
            f"{kind}={c['demos']} episodes, {c['demo_steps']} steps "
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
            ids = {name: torch.tensor(saved[name], dtype=torch.int64) for name in _SETS}
            settings = {key: saved[key] for key in ("supervision", "budget", "probability", "seed")}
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
            demo_labels=success[rows(ids["demos"])] if settings["supervision"] == "timestep" else None,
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


def annotate(
    dataset: TrajectoryDataset | str | Path,
    *,
    supervision: Supervision = "episode",
    seed: int = 0,
    budget: int = 1,
    probability: float | None = None,
    reward_fraction: float = 0.5,
    validation_fraction: float = 0.025,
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

    Args:
        dataset: a :class:`TrajectoryDataset` or its directory.
        supervision: ``"episode"`` or ``"timestep"``.
        seed: decides every draw.
        budget: 1, 2, 4 or 8 (the supplementary study's multipliers).
        probability: overrides p (then ``budget`` still multiplies it).
        reward_fraction: the share of D' in D (the paper: half).
        validation_fraction: the share of D in V (the paper: about 2.5%).

    Returns:
        :class:`Annotations`; its summary is logged.

    Raises:
        AnnotationError: when no successful episode is drawn into D_E (too small a
            dataset or budget), or V holds no successful or no failed step.
        ValueError: on an unknown supervision, a budget other than 1, 2, 4 or 8, or a
            fraction or probability outside (0, 1].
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
    demos = rest[solved[rest] & (draws[rest] < p_eff)]
    unlabelled = rest[~torch.isin(rest, demos)]
    expected = p_eff * int(solved[rest].sum())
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
    gh = torch.Generator().manual_seed(seed + 1)
    demos_a, demos_b = _halves(demos, gh)
    unlabelled_a, unlabelled_b = _halves(unlabelled, gh)
    counts = {
        "episodes": n,
        "reward": n_reward,
        "reward_successful": int(solved[reward].sum()),
        "policy_only": len(policy_only),
        "demos": len(demos),
        "demo_steps": len(rows(demos)),
        "demos_expected": expected,
        "validation": n_val,
        "validation_successful": int(solved[validation].sum()),
        "validation_steps": len(validation_labels),
        "validation_positive_steps": n_pos,
        "unlabelled": len(unlabelled),
        "unlabelled_successful": int(solved[unlabelled].sum()),
        "demos_a": len(demos_a),
        "demos_b": len(demos_b),
        "unlabelled_a": len(unlabelled_a),
        "unlabelled_b": len(unlabelled_b),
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
        demos_a=demos_a,
        demos_b=demos_b,
        unlabelled_a=unlabelled_a,
        unlabelled_b=unlabelled_b,
        validation_labels=validation_labels,
        demo_labels=success[rows(demos)] if supervision == "timestep" else None,
        counts=counts,
    )
    log.info("annotations (%s, seed %d): %s", dataset.root.name, seed, annotations.summary())
    return annotations
