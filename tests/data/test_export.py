"""srl.data.export: the d3rlpy MDPDataset of a dataset's rows."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from srl.data import TrajectoryDataset, to_d3rlpy
from tests.data.conftest import LENGTHS


@pytest.fixture(scope="module")
def rows(dataset_dir):
    return TrajectoryDataset(dataset_dir).storage[:]


def test_episodes_and_rewards_carry_over(rows):
    pytest.importorskip("d3rlpy")
    x = torch.cat([rows["features"], rows["proprio"]], -1)
    mdp = to_d3rlpy(rows, x)
    # every episode ends in a terminal or a timeout, so d3rlpy cuts them where we do
    assert sorted(len(e.actions) for e in mdp.episodes) == sorted(LENGTHS)
    assert mdp.transition_count == sum(LENGTHS) - len(LENGTHS)
    first = mdp.episodes[0]
    np.testing.assert_allclose(first.observations, x[: len(first.observations)].numpy())
    np.testing.assert_allclose(
        first.rewards.reshape(-1), rows["next", "reward"][: len(first.rewards)].reshape(-1).numpy()
    )


def test_bad_input(rows):
    with pytest.raises(ValueError, match="observations for"):
        to_d3rlpy(rows, torch.zeros(3, 4))
    with pytest.raises(KeyError, match="relabel"):
        to_d3rlpy(rows.exclude(("next", "reward")), torch.zeros(rows.shape[0], 4))
