"""A toy dataset whose annotations are fixed: every label of every method follows by hand."""

from __future__ import annotations

import pytest
import torch

from srl.data.annotate import annotate
from tests.rewards.toy import write_toy_dataset

# Two cores shared by several processes: one thread per test process is much faster.
torch.set_num_threads(1)

#: 8 successful episodes of lengths 8 and 12 (their last 4 rows are positive), then 8
#: failures of length 10: 160 rows in all (episode starts: see starts()).
EPISODES = [(8, 5), (12, 9)] * 4 + [(10, None)] * 8


def starts():
    out, s = [], 0
    for length, _ in EPISODES:
        out.append(s)
        s += length
    return out


@pytest.fixture(scope="session")
def toy_dir(tmp_path_factory):
    return write_toy_dataset(tmp_path_factory.mktemp("toy") / "toy", EPISODES)


def toy_annotations(toy_dir, supervision="episode"):
    """D = everything, V = one successful episode, D_E = the other 7, D_U = the 8 failures."""
    return annotate(
        toy_dir, supervision=supervision, probability=1.0, reward_fraction=1.0,
        validation_fraction=1 / 16, seed=SEED,
    )  # fmt: skip


#: The first seed whose V (one episode) is a successful one: episode 5, 12 rows.
SEED = 3


@pytest.fixture(scope="session")
def toy(toy_dir):
    return toy_annotations(toy_dir)


@pytest.fixture(scope="session")
def toy_timestep(toy_dir):
    return toy_annotations(toy_dir, "timestep")
