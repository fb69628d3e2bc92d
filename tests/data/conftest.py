"""A tiny real dataset (lift, cameras and features) shared by the data tests."""

from __future__ import annotations

import pytest

from srl.data import ShardWriter, episode_record
from srl.data.schema import observation_keys
from srl.envs import ExpertPolicy, make_env

LENGTHS = (30, 40, 25, 40, 35)


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    dest = tmp_path_factory.mktemp("ds") / "lift"
    env = make_env("lift", obs="both", seed=0, expert=True)
    policy = ExpertPolicy(env.action_spec, noise=0.2)
    writer = ShardWriter(dest, shard_steps=60)
    # Written out of order, as parallel workers finish them.
    for index in (3, 0, 4, 1, 2):
        env.tracker.max_steps = LENGTHS[index]
        td = env.rollout(400, policy)
        writer.add(index, episode_record(td, observation_keys("both")))
    writer.finalise(task="lift", obs="both", generator={"test": True})
    env.close()
    return dest
