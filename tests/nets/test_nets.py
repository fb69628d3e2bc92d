"""srl.nets: MLP layout, encoders (shapes, input checks, augmentation), actor bounds, critics."""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

import srl.nets.actor
import srl.nets.critic
import srl.nets.encoders
import srl.nets.mlp
from srl.envs import HandFrame, hand_frame_dim
from srl.nets import (
    CategoricalQValueHead,
    ClampedTanhNormal,
    FeatureEncoder,
    PixelEncoder,
    QValueHead,
    RandomShift,
    make_actor,
    make_critic,
    make_encoder,
    make_mlp,
)
from tests.envs.hand_frame_reference import expected_terms, random_observation


def images(*batch: int, size: int = 64) -> torch.Tensor:
    return torch.randint(0, 256, (*batch, size, size, 3), dtype=torch.uint8)


def small_pixel_encoder(**kwargs) -> PixelEncoder:
    return PixelEncoder(channels=8, feature_dim=10, proprio_embed_dim=6, **kwargs)


def test_mlp_layout_and_shape():
    net = make_mlp(4, 3, hidden_dims=(8, 16), layer_norm=True, output_activation=nn.Tanh)
    kinds = [type(m) for m in net]
    assert kinds == [
        nn.Linear,
        nn.LayerNorm,
        nn.ReLU,
        nn.Linear,
        nn.LayerNorm,
        nn.ReLU,
        nn.Linear,
        nn.Tanh,
    ]
    assert net(torch.zeros(2, 5, 4)).shape == (2, 5, 3)
    assert [type(m) for m in make_mlp(4, 3, hidden_dims=())] == [nn.Linear]


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_pixel_encoder_output_shape(batch):
    enc = PixelEncoder()
    assert enc.out_dim == 50 + 64
    out = enc(images(*batch), images(*batch), torch.zeros(*batch, 36))
    assert out.shape == (*batch, 114)


def test_pixel_encoder_scales_uint8_hwc_to_float_chw():
    enc = small_pixel_encoder().eval()
    seen = []
    enc.trunk.register_forward_pre_hook(lambda m, args: seen.append(args[0]))
    front, hand = images(2), images(2)
    enc(front, hand, torch.zeros(2, 36))
    (x,) = seen
    assert x.dtype == torch.float32 and x.shape == (4, 3, 64, 64)  # 2 states x 2 cameras
    expected = torch.stack([front, hand], dim=1).reshape(4, 64, 64, 3).permute(0, 3, 1, 2) / 255.0
    torch.testing.assert_close(x, expected)


def test_cameras_share_the_trunk_but_not_their_slots():
    enc = small_pixel_encoder().eval()
    front, hand, proprio = images(1), images(1), torch.zeros(1, 36)
    assert not torch.allclose(enc(front, hand, proprio), enc(hand, front, proprio))
    assert sum(isinstance(m, nn.Conv2d) for m in enc.modules()) == 4


@pytest.mark.parametrize(
    ("front", "match"),
    [
        (images(2).float(), "uint8 HWC images"),
        (images(2).permute(0, 3, 1, 2).contiguous(), "uint8 HWC images"),
        (images(2, size=32), r"\(\.\.\., 64, 64, 3\)"),
    ],
)
def test_pixel_encoder_rejects_bad_images(front, match):
    with pytest.raises(ValueError, match=match):
        small_pixel_encoder()(front, images(2), torch.zeros(2, 36))


def test_pixel_encoder_rejects_bad_proprio_and_camera_count():
    enc = small_pixel_encoder()
    with pytest.raises(ValueError, match=r"proprio of shape \(\.\.\., 36\)"):
        enc(images(2), images(2), torch.zeros(2, 30))
    with pytest.raises(ValueError, match="expects 2 images"):
        enc(images(2), torch.zeros(2, 36))


def test_random_shift_crops_a_padded_copy():
    torch.manual_seed(0)
    shift = RandomShift(pad=4).train()
    x = torch.rand(16, 3, 12, 12)
    out = shift(x)
    padded = nn.functional.pad(x, (4, 4, 4, 4), mode="replicate")
    offsets = set()
    for i in range(16):
        hits = [
            (dy, dx)
            for dy in range(9)
            for dx in range(9)
            if torch.equal(out[i], padded[i, :, dy : dy + 12, dx : dx + 12])
        ]
        assert hits, i
        offsets.add(hits[0])
    assert len(offsets) > 1  # offsets are drawn per image
    assert torch.equal(shift.eval()(x), x)


def test_random_shift_of_uint8_frames_is_the_shift_of_their_floats():
    # The encoder shifts its uint8 frames before the float conversion: same crops.
    frames = images(8).permute(0, 3, 1, 2)  # the encoder's channels-last uint8 view
    shift = RandomShift(pad=4).train()
    torch.manual_seed(1)
    shifted = shift(frames)
    torch.manual_seed(1)
    assert shifted.dtype == torch.uint8
    assert torch.equal(shifted.float(), shift(frames.float()))


def test_bf16_encoder_matches_fp32_and_trains_in_fp32():
    torch.manual_seed(0)
    fp32 = small_pixel_encoder(augment=False)
    bf16 = small_pixel_encoder(augment=False, precision="bf16")
    bf16.load_state_dict(fp32.state_dict())
    front, hand, proprio = images(16), images(16), torch.randn(16, 36)
    exact, approx = fp32(front, hand, proprio), bf16(front, hand, proprio)
    assert approx.dtype == torch.float32
    # bfloat16 keeps 8 mantissa bits: close to fp32, and not bit-equal (it did run in bf16).
    assert torch.allclose(approx, exact, atol=0.05)
    assert not torch.equal(approx, exact)
    approx.square().sum().backward()
    for name, param in bf16.named_parameters():
        assert param.dtype == torch.float32 and param.grad is not None, name
        assert param.grad.dtype == torch.float32 and param.grad.abs().sum() > 0, name
    with pytest.raises(ValueError, match="precision must be one of"):
        small_pixel_encoder(precision="fp16")


def test_augmentation_only_in_training_mode():
    torch.manual_seed(0)
    enc = small_pixel_encoder()
    front, hand, proprio = images(4), images(4), torch.zeros(4, 36)
    enc.eval()
    first, second = enc(front, hand, proprio), enc(front, hand, proprio)
    assert torch.equal(first, second)
    enc.train()
    assert not torch.allclose(enc(front, hand, proprio), first)
    no_aug = small_pixel_encoder(augment=False)
    no_aug.load_state_dict(enc.state_dict())
    torch.testing.assert_close(no_aug.train()(front, hand, proprio), first)


def test_feature_encoder_identity_and_mlp():
    features, proprio = torch.randn(3, 7), torch.randn(3, 36)
    identity = FeatureEncoder(7, embed_dim=None)
    assert identity.out_dim == 43
    assert torch.equal(identity(features, proprio), torch.cat([features, proprio], -1))
    mlp = FeatureEncoder(7, embed_dim=12)
    assert mlp.out_dim == 12 and mlp(features, proprio).shape == (3, 12)
    with pytest.raises(ValueError, match=r"expects vectors of sizes \(7, 36\)"):
        mlp(torch.randn(3, 6), proprio)
    with pytest.raises(ValueError, match=r"expects vectors of sizes \(7, 36\)"):
        mlp(features, proprio, torch.randn(3, 2))


def test_feature_encoder_concatenates_extra_vectors_in_order():
    features, proprio, extra = torch.randn(3, 7), torch.randn(3, 36), torch.randn(3, 5)
    enc = FeatureEncoder(7, extra_dims=(5,), embed_dim=None)
    assert enc.in_dims == (7, 36, 5) and enc.in_dim == enc.out_dim == 48
    assert torch.equal(enc(features, proprio, extra), torch.cat([features, proprio, extra], -1))
    with pytest.raises(ValueError, match=r"sizes \(7, 36, 5\)"):
        enc(features, proprio)
    with pytest.raises(ValueError, match="must be >= 1"):
        FeatureEncoder(7, extra_dims=(0,))


def test_make_encoder_keys_and_errors():
    pixels = make_encoder("pixels")
    assert pixels.in_keys == ["pixels_front", "pixels_hand", "proprio"]
    assert pixels.out_keys == ["embedding"]
    features = make_encoder("features", features_dim=7, out_key="z")
    td = features(
        TensorDict(features=torch.zeros(2, 7), proprio=torch.zeros(2, 36), batch_size=[2])
    )
    assert td["z"].shape == (2, features.module.out_dim)
    with_hand = make_encoder("features", features_dim=7, hand_frame_dim=3)
    assert with_hand.in_keys == ["features", "proprio", "hand_frame"]
    assert with_hand.module.in_dims == (7, 36, 3)
    with pytest.raises(ValueError, match="needs features_dim"):
        make_encoder("features")
    with pytest.raises(
        ValueError, match="obs='state' is not allowed; choose one of: pixels, features"
    ):
        make_encoder("state")


def test_the_encoder_after_hand_frame_computes_what_the_fused_encoder_did():
    # Before HandFrame, FeatureEncoder built mlp((cat(features, proprio, terms) - loc) / scale)
    # itself; the policy must act the same for the same weights.
    rng = np.random.default_rng(0)
    pairs = [random_observation(rng, 2, 2) for _ in range(5)]
    features = torch.tensor(np.stack([f for f, _ in pairs]), dtype=torch.float32)
    proprio = torch.tensor(np.stack([p for _, p in pairs]), dtype=torch.float32)
    terms = torch.tensor(np.stack([expected_terms(f, p, 2) for f, p in pairs]))
    encoder = make_encoder(
        "features", features_dim=44, hand_frame_dim=hand_frame_dim(44, 2), embed_dim=16
    )
    loc, scale = torch.randn(44 + 36 + 30), torch.rand(44 + 36 + 30) + 0.5
    encoder.module.set_normalization(loc, scale)
    td = HandFrame(2)(TensorDict(features=features, proprio=proprio, batch_size=[5]))
    out = encoder(td)["embedding"]
    fused = torch.cat([features, proprio, terms.float()], -1)
    torch.testing.assert_close(out, encoder.module.mlp((fused - loc) / scale))


LOW = torch.tensor([-2.0, 0.0, -0.5] * 3)
HIGH = torch.tensor([2.0, 1.0, 0.5] * 3)


def test_actor_samples_lie_within_asymmetric_bounds():
    torch.manual_seed(0)
    actor = make_actor(4, LOW, HIGH, hidden_dims=(8,))
    td = TensorDict(embedding=torch.randn(64, 4) * 5, batch_size=[64])
    samples = actor.get_dist(td).sample((32,))
    assert samples.shape == (32, 64, 9)
    assert (samples >= LOW).all() and (samples <= HIGH).all()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        action = actor(td)["action"]
    assert action.shape == (64, 9) and (action >= LOW).all() and (action <= HIGH).all()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        again = actor(td)["action"]
    assert torch.equal(action, again)


def test_actor_log_prob_is_finite_on_the_bounds():
    actor = make_actor(4, LOW, HIGH, hidden_dims=(8,), action_eps=1e-3)
    dist = actor.get_dist(TensorDict(embedding=torch.zeros(2, 4), batch_size=[2]))
    assert isinstance(dist, ClampedTanhNormal) and dist.event_shape == (9,)
    on_bound = torch.stack([LOW, HIGH])
    margin = 1e-3 * (HIGH - LOW) / 2
    inside = torch.stack([LOW + margin, HIGH - margin])
    log_prob = dist.log_prob(on_bound)
    assert log_prob.shape == (2,) and torch.isfinite(log_prob).all()
    torch.testing.assert_close(log_prob, dist.log_prob(inside))


def test_actor_scale_is_bounded():
    head = srl.nets.actor.TanhGaussianHead(
        4, 9, hidden_dims=(8,), log_std_min=-3.0, log_std_max=1.0
    )
    _, scale = head(torch.randn(100, 4) * 100)
    assert (scale >= torch.exp(torch.tensor(-3.0)) - 1e-6).all()
    assert (scale <= torch.exp(torch.tensor(1.0)) + 1e-6).all()


def test_fixed_std_actor_is_an_mse_likelihood_inside_the_bounds():
    actor = make_actor(4, LOW, HIGH, hidden_dims=(8,), std=0.1)
    td = actor(TensorDict(embedding=torch.randn(5, 4), batch_size=[5]))
    dist = actor.get_dist(td)
    loc, sigma = dist.deterministic_sample, 0.1 * (HIGH - LOW) / 2
    assert torch.equal(td["action"], loc)
    assert bool(((loc >= LOW) & (loc <= HIGH)).all())
    a = LOW + (HIGH - LOW) * torch.rand(5, 9)
    expected = (
        -((a - loc) ** 2) / (2 * sigma**2) - torch.log(sigma) - 0.5 * math.log(2 * math.pi)
    ).sum(-1)
    assert torch.allclose(dist.log_prob(a), expected, atol=1e-4)
    samples = dist.sample(torch.Size([200]))
    assert samples.shape == (200, 5, 9)
    assert bool(((samples >= LOW) & (samples <= HIGH)).all())
    with set_exploration_type(ExplorationType.RANDOM):
        assert not torch.equal(actor(td.clone())["action"], loc)
    with pytest.raises(ValueError, match="std must be > 0"):
        make_actor(4, LOW, HIGH, std=0.0)


def test_actor_rejects_bad_bounds():
    with pytest.raises(ValueError, match="high > low"):
        make_actor(4, HIGH, LOW)
    with pytest.raises(ValueError, match="same shape"):
        make_actor(4, torch.zeros(3), torch.ones(4))


def test_critic_heads():
    emb, act = torch.randn(5, 4), torch.randn(5, 9)
    assert QValueHead(4, 9, hidden_dims=(8,))(emb, act).shape == (5, 1)
    head = CategoricalQValueHead(4, 9, num_atoms=7, v_min=-1.0, v_max=2.0, hidden_dims=(8,))
    q, logits = head(emb, act)
    assert logits.shape == (5, 7)
    torch.testing.assert_close(head.support, torch.linspace(-1.0, 2.0, 7))
    torch.testing.assert_close(q.squeeze(-1), (logits.softmax(-1) * head.support).sum(-1))
    with pytest.raises(ValueError, match="v_min < v_max"):
        CategoricalQValueHead(4, 9, v_min=1.0, v_max=1.0)


def test_make_critic_keys_and_errors():
    scalar = make_critic(4, 9, in_keys=["observation"])
    assert scalar.in_keys == ["observation", "action"] and scalar.out_keys == ["state_action_value"]
    categorical = make_critic(4, 9, head="categorical", num_atoms=5)
    assert categorical.out_keys == ["state_action_value", "state_action_value_logits"]
    with pytest.raises(
        ValueError, match="head='quantile' is not allowed; choose one of: scalar, categorical"
    ):
        make_critic(4, 9, head="quantile")


def test_actor_and_critic_share_one_encoder_output():
    enc = make_encoder("features", features_dim=7, embed_dim=16)
    actor = make_actor(16, LOW, HIGH)
    critic = make_critic(16, 9)
    td = enc(TensorDict(features=torch.zeros(3, 7), proprio=torch.zeros(3, 36), batch_size=[3]))
    td = critic(actor(td))
    assert td["state_action_value"].shape == (3, 1)


@pytest.mark.parametrize(
    "module", [srl.nets.mlp, srl.nets.encoders, srl.nets.actor, srl.nets.critic]
)
def test_docstring_examples_run(module):
    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0
