"""step_labels reads the root gt_success (the next state's success), aligned with rows."""

from __future__ import annotations

import torch

from srl.data import TrajectoryDataset
from srl.data.annotate import annotate
from srl.metrics import reward_quality, step_labels
from tests.rewards.toy import write_toy_dataset


def test_labels_are_the_next_states_success(tmp_path):
    root = write_toy_dataset(tmp_path / "toy", [(5, 3), (4, None), (6, 2)])
    ds = TrajectoryDataset(root)
    # Episode 0: states >= 3 succeed, so rows 2, 3, 4 (into states 3, 4, 5) are positive.
    assert step_labels(ds, [0]).tolist() == [0.0, 0.0, 1.0, 1.0, 1.0]
    assert step_labels(ds, [2, 1]).tolist() == [0.0] + [1.0] * 5 + [0.0] * 4  # state 1 fails
    # The toy's features[0] of the next state is its success: a perfect score.
    nxt = ds.storage.get(ds.episode_rows([0, 1, 2]))["next", "features"][:, 0]
    assert reward_quality(nxt, step_labels(ds, [0, 1, 2])).auc_pr == 1.0


def test_matches_the_annotation_simulators_labels(tmp_path):
    root = write_toy_dataset(tmp_path / "toy", [(6, 4)] * 8)
    a = annotate(root, probability=1.0, reward_fraction=1.0, validation_fraction=0.25)
    assert torch.equal(step_labels(a.dataset, a.validation), a.validation_labels)
