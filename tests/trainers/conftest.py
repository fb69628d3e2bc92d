"""Tiny real lift datasets (features) for the trainer tests: relabelled and not."""

from __future__ import annotations

import pytest
import torch

from srl.data import ShardWriter, episode_record
from srl.data.schema import observation_keys
from srl.envs import ExpertPolicy, make_env

LENGTHS = (30, 40, 25, 35)


def write_dataset(dest, *, relabel: bool, success_tail: int = 0):
    env = make_env("lift", obs="features", seed=0, expert=True)
    policy = ExpertPolicy(env.action_spec, noise=0.2)
    writer = ShardWriter(dest, shard_steps=80)
    for index, length in enumerate(LENGTHS):
        env.tracker.max_steps = length
        record = episode_record(env.rollout(400, policy), observation_keys("features"))
        if relabel:
            # a stand-in for a reward model's relabelling: progress through the episode
            steps = record["steps"]
            steps.set(("next", "reward"), (steps.get("step_count").float() / length)[:, None])
        if success_tail:
            # a stand-in for solved episodes (the noisy expert solves none in 40 steps)
            success = record["steps"].get("gt_success")
            success[-success_tail:] = True
        writer.add(index, record)
    writer.finalise(task="lift", obs="features", generator={"test": True})
    env.close()
    return dest


@pytest.fixture(scope="session")
def relabelled_dir(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("ds") / "lift-relabelled", relabel=True)


@pytest.fixture(scope="session")
def unlabelled_dir(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("ds") / "lift-unlabelled", relabel=False)


@pytest.fixture(scope="session")
def solved_unlabelled_dir(tmp_path_factory):
    """Not relabelled; each episode's last 5 steps are marked solved (gt_success)."""
    dest = tmp_path_factory.mktemp("ds") / "lift-solved-unlabelled"
    return write_dataset(dest, relabel=False, success_tail=5)


@pytest.fixture
def torch_seed():
    torch.manual_seed(0)
