"""FrozenEmbedding: writes the encoder's output on resets, steps and batches; never trains it."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.envs import TransformedEnv

from srl.envs import PIXEL_EMBEDDING_KEY, FrozenEmbedding, make_env


class Trunk(nn.Module):
    """A stand-in encoder with parameters and a train-mode behaviour (dropout)."""

    out_dim = 4

    def __init__(self) -> None:
        super().__init__()
        self.linear = nn.Linear(6, 4)
        self.dropout = nn.Dropout(0.9)

    def forward(self, front, hand):
        means = torch.cat([front.float().mean((-3, -2)), hand.float().mean((-3, -2))], -1)
        return self.dropout(self.linear(means / 255.0))


def test_the_encoder_is_frozen_and_stays_in_eval_mode():
    transform = FrozenEmbedding(Trunk())
    transform.train()
    assert not transform.encoder.training
    assert not any(p.requires_grad for p in transform.encoder.parameters())
    images = torch.randint(0, 255, (5, 8, 8, 3), dtype=torch.uint8)
    td = TensorDict(pixels_front=images, pixels_hand=images.flip(0), batch_size=[5])
    first = transform(td.clone()).get(PIXEL_EMBEDDING_KEY)
    assert torch.equal(first, transform(td.clone()).get(PIXEL_EMBEDDING_KEY))  # no dropout
    assert not first.requires_grad


def test_batches_get_the_embedding_of_s_and_of_s_next():
    images = torch.randint(0, 255, (3, 8, 8, 3), dtype=torch.uint8)
    td = TensorDict(
        pixels_front=images, pixels_hand=images,
        next=TensorDict(pixels_front=images.flip(0), pixels_hand=images.flip(0), batch_size=[3]),
        batch_size=[3],
    )  # fmt: skip
    out = FrozenEmbedding(Trunk())(td)
    torch.testing.assert_close(
        out.get(("next", PIXEL_EMBEDDING_KEY)), out.get(PIXEL_EMBEDDING_KEY).flip(0)
    )


def test_on_an_env_every_reset_and_step_carries_the_embedding():
    env = TransformedEnv(
        make_env("lift", obs="pixels", seed=0, max_steps=2), FrozenEmbedding(Trunk())
    )
    assert env.observation_spec[PIXEL_EMBEDDING_KEY].shape == (4,)
    rollout = env.rollout(2)
    env.close()
    assert (
        rollout.get(PIXEL_EMBEDDING_KEY).shape
        == rollout.get(("next", PIXEL_EMBEDDING_KEY)).shape
        == (2, 4)
    )


def test_an_env_without_cameras_or_an_encoder_without_out_dim_is_refused():
    env = make_env("lift", obs="features", seed=0)
    with pytest.raises(ValueError, match='make the env with obs="pixels" or "both"'):
        _ = TransformedEnv(env, FrozenEmbedding(Trunk())).observation_spec
    env.close()
    with pytest.raises(ValueError, match="integer out_dim >= 1"):
        FrozenEmbedding(nn.Identity())
