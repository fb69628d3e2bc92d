"""RewardRelabel against TorchRL's transform contracts (``test/transforms/_transforms_common.py``).

TorchRL asks every transform to pass ``check_env_specs`` on a single env, inside the
workers of a ``SerialEnv``/``ParallelEnv`` and on top of one, to work without an env,
inside a ``Compose`` (``forward`` and ``_call``), before a module, in a replay buffer,
and here also to clone, declare its keys and specs, and round-trip its ``state_dict``.
"""

from __future__ import annotations

import functools

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded, LazyTensorStorage, ReplayBuffer, TensorDictReplayBuffer
from torchrl.envs import Compose, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from srl.envs import make_env
from srl.rewards import NetReward, RewardRelabel

FEATURES_DIM = 22  # lift's features
make_lift = functools.partial(make_env, "lift", obs="features", seed=0)


def net(seed: int = 0) -> NetReward:
    torch.manual_seed(seed)
    return NetReward("features", features_dim=FEATURES_DIM, hidden_dims=[16]).eval()


def transformed_lift(model: NetReward) -> TransformedEnv:
    """A picklable env factory for ``ParallelEnv``'s workers."""
    return TransformedEnv(make_lift(), RewardRelabel(model))


def direct(model: NetReward, next_obs) -> torch.Tensor:
    """R(s') computed from the head, not through the transform."""
    with torch.no_grad():
        return torch.sigmoid(model.head(next_obs["features"], next_obs["proprio"]))


def transitions(n: int = 6, batch=None) -> TensorDict:
    batch = [n] if batch is None else list(batch)
    g = torch.Generator().manual_seed(1)
    obs = lambda: {
        "features": torch.randn(*batch, FEATURES_DIM, generator=g),
        "proprio": torch.randn(*batch, 36, generator=g),
    }
    return TensorDict(
        {**obs(), "next": {**obs(), "reward": torch.full((*batch, 1), 7.0)}}, batch_size=batch
    )


def close(env) -> None:
    try:
        env.close()
    except RuntimeError:  # a batched env already shut down
        pass


def check_batched_reset(env) -> None:
    """A reset of ``env`` (batch 2) carries ``reward_original`` as zeros of the env's batch."""
    reset = env.reset()
    assert reset["reward_original"].shape == (2, 1)
    assert (reset["reward_original"] == 0).all()


# --- check_env_specs: single env, in the workers, over a batched env ---


def test_single_trans_env_check():
    env = TransformedEnv(make_lift(), RewardRelabel(net()))
    try:
        check_env_specs(env)
    finally:
        close(env)


def test_serial_trans_env_check():
    model = net()
    env = SerialEnv(2, lambda: TransformedEnv(make_lift(), RewardRelabel(model)))
    try:
        check_env_specs(env)
        check_batched_reset(env)
    finally:
        close(env)


def test_parallel_trans_env_check():
    model = net()
    env = ParallelEnv(2, functools.partial(transformed_lift, model), mp_start_method="fork")
    try:
        check_env_specs(env)
        check_batched_reset(env)
    finally:
        close(env)


def test_trans_serial_env_check():
    env = TransformedEnv(SerialEnv(2, make_lift), RewardRelabel(net()))
    try:
        check_env_specs(env)
        check_batched_reset(env)
        rollout = env.rollout(3)
        assert torch.allclose(
            rollout["next", "reward"], direct(env.transform.model, rollout["next"])
        )
    finally:
        close(env)


def test_trans_parallel_env_check():
    env = TransformedEnv(ParallelEnv(2, make_lift, mp_start_method="fork"), RewardRelabel(net()))
    try:
        check_env_specs(env)
        check_batched_reset(env)
    finally:
        close(env)


# --- no env, Compose, model, replay buffer ---


@pytest.mark.parametrize("batch", [[], [4], [3, 2]])
def test_transform_no_env(batch):
    """``forward`` reads a transition (root and ``"next"``); ``_call`` a next-step TensorDict."""
    model = net()
    t = RewardRelabel(model)
    data = transitions(batch=batch)
    expected = direct(model, data["next"])
    out = t(data.clone())
    assert out["next", "reward"].shape == (*batch, 1)
    assert torch.allclose(out["next", "reward"], expected)
    assert (out["next", "reward_original"] == 7.0).all()
    nxt = t._call(data["next"].clone())
    assert torch.allclose(nxt["reward"], expected)
    assert (nxt["reward_original"] == 7.0).all()


def test_transform_compose():
    model = net()
    data = transitions()
    expected = direct(model, data["next"])
    composed = Compose(RewardRelabel(model))
    assert torch.allclose(composed(data.clone())["next", "reward"], expected)
    nxt = composed._call(data["next"].clone())
    assert torch.allclose(nxt["reward"], expected)
    assert (nxt["reward_original"] == 7.0).all()


def test_transform_env():
    """Reset and step each give what the specs say: a zero original reward, then R(s')."""
    model = net()
    env = TransformedEnv(make_lift(), RewardRelabel(model))
    try:
        reset = env.reset()
        assert torch.equal(reset["reward_original"], torch.zeros(1))
        step = env.rand_step(reset)
        assert torch.allclose(step["next", "reward"], direct(model, step["next"]))
        rollout = env.rollout(4)
        # R is a probability: the reward spec says so, and the rollout lies in it
        spec = env.full_reward_spec["reward"]
        assert isinstance(spec, Bounded)
        assert spec.space.low.item() == 0.0 and spec.space.high.item() == 1.0
        assert spec.is_in(rollout["next", "reward"])
        # the original reward keeps the base env's spec
        assert (
            env.full_observation_spec["reward_original"] == env.base_env.full_reward_spec["reward"]
        )
    finally:
        close(env)


def test_transform_model():
    model = net()
    data = transitions()

    class RewardPlus(nn.Module):
        def forward(self, td):
            return td["next", "reward"] + 1

    chain = nn.Sequential(RewardRelabel(model), RewardPlus())
    assert torch.allclose(chain(data) - 1, direct(model, data["next"]))


@pytest.mark.parametrize("rbclass", [ReplayBuffer, TensorDictReplayBuffer])
def test_transform_rb(rbclass):
    model, data = net(), transitions(20)
    rb = rbclass(storage=LazyTensorStorage(20))
    rb.append_transform(RewardRelabel(model))
    rb.extend(data)
    sample = rb.sample(8)
    assert torch.allclose(sample["next", "reward"], direct(model, sample["next"]))
    assert (sample["next", "reward_original"] == 7.0).all()
    assert (rb.storage[:]["next", "reward"] == 7.0).all()  # the storage is left as it was


# --- clone, keys, specs, state_dict ---


def test_clone_is_detached_from_its_env_and_keeps_its_settings():
    t = RewardRelabel(net(), threshold=0.5, original_key="old")
    env = TransformedEnv(make_lift(), t)
    try:
        copy = t.clone()
        assert copy.parent is None and t.parent is not None
        assert (copy.threshold, copy.original_key, copy.reward_key) == (0.5, "old", "reward")
        data = transitions()
        assert torch.equal(copy(data.clone())["next", "reward"], t(data.clone())["next", "reward"])
        other = TransformedEnv(make_lift(), copy)  # the clone serves another env
        check_env_specs(other)
        close(other)
    finally:
        close(env)


@pytest.mark.parametrize("original_key", ["reward_original", None])
def test_keys_name_what_it_reads_and_writes(original_key):
    t = RewardRelabel(net(), original_key=original_key)
    assert t.in_keys == ["features", "proprio"]  # of the next step, as _call sees it
    expected = ["reward"] + ([original_key] if original_key else [])
    assert t.out_keys == expected
    out = t._call(transitions()["next"].clone())
    written = {k for k in out.keys() if k not in ("features", "proprio")}
    assert written == set(expected)


def test_reward_spec_is_bounded_with_a_threshold_too():
    env = TransformedEnv(make_lift(), RewardRelabel(net(), threshold=0.5, original_key=None))
    try:
        spec = env.full_reward_spec["reward"]
        assert isinstance(spec, Bounded) and spec.dtype == torch.float32
        assert "reward_original" not in env.full_observation_spec.keys()
        rollout = env.rollout(3)
        assert spec.is_in(rollout["next", "reward"])
        assert set(rollout["next", "reward"].unique().tolist()) <= {0.0, 1.0}
        check_env_specs(env)
    finally:
        close(env)


def test_state_dict_round_trip():
    t = RewardRelabel(net(seed=0))
    other = RewardRelabel(net(seed=1))
    data = transitions()
    assert not torch.equal(other.rewards(data), t.rewards(data))
    other.load_state_dict(t.state_dict())
    assert torch.equal(other.rewards(data), t.rewards(data))
    assert all(k.startswith("model.") for k in t.state_dict())
