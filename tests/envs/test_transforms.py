"""HandFrame: its values, and TorchRL's contract on an env, a batched env and a replay buffer."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Composite, LazyTensorStorage, ReplayBuffer, Unbounded
from torchrl.envs import SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from srl.envs import HandFrame, hand_frame_dim, hand_frame_terms, make_env
from tests.envs.hand_frame_reference import expected_terms, random_observation


def test_hand_frame_terms_rotate_into_the_hand_frame():
    # a hand turned 90° about z: hand x = world y, hand y = -world x
    hand = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    proprio = torch.cat([torch.zeros(27), hand.flatten()])
    prop = torch.zeros(16)
    prop[3] = 1.0  # identity quaternion (w, x, y, z)
    prop[13:16] = torch.tensor([1.0, 2.0, 3.0])  # prop minus grip, world frame
    goal = torch.tensor([0.0, 0.0, 0.0, 0.0, 5.0, 0.0])  # goal minus grip = (0, 5, 0)
    out = hand_frame_terms(torch.cat([prop, goal]), proprio, 1)
    assert out.shape == (9 + 3 + 3,)
    assert torch.allclose(out[:9], hand.T.flatten())  # R_hand^T R_prop with R_prop = I
    assert torch.allclose(out[9:12], torch.tensor([2.0, -1.0, 3.0]))
    assert torch.allclose(out[12:], torch.tensor([5.0, 0.0, 0.0]))


@pytest.mark.parametrize(("num_props", "num_goals"), [(1, 1), (2, 2), (2, 0), (0, 3)])
def test_hand_frame_terms_match_the_numpy_reference(num_props, num_goals):
    rng = np.random.default_rng(num_props * 10 + num_goals)
    pairs = [random_observation(rng, num_props, num_goals) for _ in range(6)]
    features = torch.tensor(np.stack([f for f, _ in pairs])).reshape(2, 3, -1)
    proprio = torch.tensor(np.stack([p for _, p in pairs])).reshape(2, 3, 36)
    out = hand_frame_terms(features, proprio, num_props)
    assert out.shape == (2, 3, hand_frame_dim(features.shape[-1], num_props))
    expected = np.stack([expected_terms(f, p, num_props) for f, p in pairs]).reshape(2, 3, -1)
    np.testing.assert_allclose(out.numpy(), expected, atol=1e-12)


def test_hand_frame_refuses_features_that_do_not_fit():
    with pytest.raises(ValueError, match="do not hold 2 props"):
        hand_frame_terms(torch.zeros(22), torch.zeros(36), 2)
    with pytest.raises(ValueError, match="integer >= 0"):
        HandFrame(-1)


def test_hand_frame_on_a_plain_tensordict_fills_root_and_next():
    rng = np.random.default_rng(0)
    pairs = [random_observation(rng, 1, 1) for _ in range(8)]
    features = torch.tensor(np.stack([f for f, _ in pairs]), dtype=torch.float32)
    proprio = torch.tensor(np.stack([p for _, p in pairs]), dtype=torch.float32)
    td = TensorDict(
        features=features[:4],
        proprio=proprio[:4],
        next=TensorDict(features=features[4:], proprio=proprio[4:], batch_size=[4]),
        batch_size=[4],
    )
    out = HandFrame(1)(td)
    expected = torch.tensor(np.stack([expected_terms(f, p, 1) for f, p in pairs]))
    torch.testing.assert_close(out["hand_frame"], expected[:4].float())
    torch.testing.assert_close(out["next", "hand_frame"], expected[4:].float())
    # a batch without a next observation (only its reward) is fine; without one at the
    # root, the transform says which key is missing
    bare = TensorDict(features=features[:2], proprio=proprio[:2], batch_size=[2])
    bare["next", "reward"] = torch.zeros(2, 1)
    assert "hand_frame" not in HandFrame(1)(bare)["next"].keys()
    with pytest.raises(KeyError, match="proprio"):
        HandFrame(1)(TensorDict(features=features[:2], batch_size=[2]))


def test_hand_frame_env_passes_torchrl_checks_and_matches_its_observations():
    base = make_env("lift", obs="features", seed=0)
    env = TransformedEnv(base, HandFrame(base.num_props))
    check_env_specs(env)
    spec = env.observation_spec["hand_frame"]
    assert spec.shape == (hand_frame_dim(22, 1),) and spec.dtype == torch.float32
    td = env.rollout(4)
    for root in (td, td["next"]):
        torch.testing.assert_close(
            root["hand_frame"], hand_frame_terms(root["features"], root["proprio"], 1)
        )
    # the hand's rotation is a rotation, so the prop's relative rotation is one too
    relative = td["hand_frame"][:, :9].reshape(-1, 3, 3)
    torch.testing.assert_close(
        relative @ relative.transpose(-1, -2), torch.eye(3).expand(4, 3, 3), atol=1e-5, rtol=0
    )
    env.close()


def test_hand_frame_on_a_serial_env_and_a_clone():
    make = functools.partial(make_env, "lift", obs="features", seed=0)
    env = TransformedEnv(SerialEnv(2, make), HandFrame(1))
    check_env_specs(env)
    assert env.observation_spec["hand_frame"].shape == (2, 15)
    td = env.rollout(3)
    assert td["next", "hand_frame"].shape == (2, 3, 15)
    torch.testing.assert_close(
        td["next", "hand_frame"], hand_frame_terms(td["next", "features"], td["next", "proprio"], 1)
    )
    env.close()
    transform = HandFrame(1, in_keys=("f", "p"), out_key="h")
    twin = transform.clone()
    assert twin is not transform and twin.num_props == 1
    assert twin.in_keys == ["f", "p"] and twin.out_keys == ["h"]


def test_hand_frame_on_replay_buffer_samples():
    env = make_env("lift", obs="features", seed=0)
    rollout = env.rollout(10)
    env.close()
    buffer = ReplayBuffer(storage=LazyTensorStorage(10), batch_size=6)
    buffer.extend(rollout)
    buffer.append_transform(HandFrame(1))
    batch = buffer.sample()
    for root in (batch, batch["next"]):
        torch.testing.assert_close(
            root["hand_frame"], hand_frame_terms(root["features"], root["proprio"], 1)
        )
    assert "hand_frame" not in buffer.storage[:]  # the stored rows are left alone


def test_hand_frame_refuses_an_env_without_features():
    pixels_only = Composite(proprio=Unbounded((36,)))  # what obs="pixels" has to offer
    with pytest.raises(ValueError, match=r"no \['features'\].*obs=\"features\""):
        HandFrame(1).transform_observation_spec(pixels_only)
