"""The ground-truth reward (the ``gt`` method): the upper bound, and CRR-GT's reward; and
the ground truth on D_E only (the ``gt_demos`` baseline).

With :mod:`srl.data.annotate` and :mod:`srl.metrics`, the only code that reads the
hidden ``gt_success`` (the success of a row's next state).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import Tensor

from srl.data import TrajectoryDataset
from srl.rewards.models import DemoLookupReward, RewardModel

GT_KEY = "gt_success"

__all__ = [
    "GROUND_TRUTH_MODELS",
    "GT_KEY",
    "DemoGroundTruthReward",
    "GroundTruthReward",
    "ground_truth_dataset",
    "row_labels",
]


class GroundTruthReward(RewardModel):
    """R = ``gt_success`` of the row, i.e. the true success of its next state.

    Reads a dataset opened with ``with_ground_truth=True`` (see
    :func:`ground_truth_dataset`); with :class:`~srl.rewards.RewardRelabel` it writes
    ``("next", "reward") = gt_success``.
    """

    kind = "ground_truth"

    @property
    def input_specs(self):
        return {GT_KEY: ((1,), torch.bool)}

    def reward(self, td: TensorDictBase) -> Tensor:
        return td.get(GT_KEY).float()

    def config(self) -> dict:
        return {}


class DemoGroundTruthReward(DemoLookupReward):
    """R = ``gt_success`` of the row on D_E's episodes, 0 on every other (the ``gt_demos``
    baseline: the true reward where the annotators gave demonstrations, none elsewhere).

    SQIL's lookup of the row's ``episode`` (:class:`~srl.rewards.models.DemoLookupReward`,
    so it applies to the dataset it was annotated on) times the ground truth, which it
    reads like :class:`GroundTruthReward` from a dataset opened with it.

    Args:
        episodes: the ids of D_E.
    """

    kind = "demo_ground_truth"

    @property
    def input_specs(self):
        return {GT_KEY: ((1,), torch.bool), **super().input_specs}

    def reward(self, td: TensorDictBase) -> Tensor:
        return super().reward(td) * td.get(GT_KEY).float()


#: The reward models that read the hidden ground truth (relabelling opens it for them).
GROUND_TRUTH_MODELS = (GroundTruthReward, DemoGroundTruthReward)


def ground_truth_dataset(dataset: TrajectoryDataset, **kwargs) -> TrajectoryDataset:
    """The same dataset reopened with its hidden ground truth (for the gt method only)."""
    return TrajectoryDataset(dataset.root, with_ground_truth=True, check_values=False, **kwargs)


def row_labels(dataset: TrajectoryDataset, rows: Tensor) -> Tensor:
    """``gt_success`` of ``rows`` as float ``(rows,)`` (the learned gt method's labels)."""
    success = ground_truth_dataset(dataset).storage.get(slice(None)).get(GT_KEY)
    return torch.as_tensor(success).reshape(-1)[rows].float()
