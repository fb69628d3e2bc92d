"""srl.nets.precision: bf16 autocast bodies with float32 weights, outputs and gradients."""

from __future__ import annotations

import pytest
import torch

from srl.nets import make_actor, make_critic, make_encoder
from srl.nets.mlp import make_mlp
from srl.nets.precision import PrecisionMLP, check_precision


def test_bf16_mlp_runs_its_matmuls_in_bf16_and_returns_float32():
    torch.manual_seed(0)
    net = make_mlp(16, 8, hidden_dims=(32, 32), layer_norm=True, precision="bf16")
    seen = []
    net[0].register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    x = torch.randn(64, 16)
    out = net(x)
    assert seen == [torch.bfloat16] and out.dtype == torch.float32
    out.sum().backward()
    assert all(p.dtype == torch.float32 and p.grad.dtype == torch.float32 for p in net.parameters())


def test_bf16_and_fp32_nets_share_weights_and_agree_to_bf16_rounding():
    torch.manual_seed(0)
    fp32 = make_mlp(16, 8, hidden_dims=(64, 64), layer_norm=True)
    bf16 = make_mlp(16, 8, hidden_dims=(64, 64), layer_norm=True, precision="bf16")
    assert list(fp32.state_dict()) == list(bf16.state_dict())  # a checkpoint loads in either
    bf16.load_state_dict(fp32.state_dict())
    x = torch.randn(256, 16)
    a, b = fp32(x), bf16(x)
    assert not torch.equal(a, b)  # bf16 did round
    assert torch.allclose(a, b, atol=0.05, rtol=0.05)


def test_agent_nets_take_the_precision():
    actor = make_actor(6, -torch.ones(3), torch.ones(3), hidden_dims=(8,), precision="bf16")
    critic = make_critic(6, 3, head="categorical", hidden_dims=(8,), precision="bf16")
    encoder = make_encoder("pixels", precision="bf16")
    for module in (actor, critic, encoder):
        mlps = [m for m in module.modules() if isinstance(m, PrecisionMLP)]
        assert mlps and all(m.precision == "bf16" for m in mlps)
    front = torch.zeros(2, 64, 64, 3, dtype=torch.uint8)
    assert encoder.module(front, front, torch.zeros(2, 36)).dtype == torch.float32


@pytest.mark.parametrize("bad", ["fp16", "bfloat16", ""])
def test_unknown_precision_is_refused(bad):
    with pytest.raises(ValueError, match="precision must be one of"):
        check_precision(bad)
    with pytest.raises(ValueError, match="precision must be one of"):
        make_mlp(2, 2, precision=bad)


def test_the_policy_acts_in_fp32_and_training_stays_bf16():
    from tensordict import TensorDict

    from srl.objectives import ActorPolicy, BCLoss

    actor = make_actor(
        3, -torch.ones(2), torch.ones(2), in_keys=["observation"], hidden_dims=(8,),
        precision="bf16",
    )  # fmt: skip
    seen = []
    linear = next(m for m in actor.modules() if isinstance(m, torch.nn.Linear))
    linear.register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    policy = ActorPolicy(BCLoss(actor))
    policy(TensorDict(observation=torch.zeros(3), batch_size=[]))
    assert seen == [torch.float32]
    mlps = [m for m in actor.modules() if isinstance(m, PrecisionMLP)]
    assert all(m.precision == "bf16" for m in mlps)  # restored for training


@pytest.mark.parametrize("amx, avx512_bf16, expected", [
    (True, False, "bf16"), (False, True, "bf16"), (False, False, "fp32"),
])  # fmt: skip
def test_auto_takes_bf16_only_where_the_cpu_has_it(monkeypatch, amx, avx512_bf16, expected):
    from srl.nets.precision import native_bf16, resolve_precision

    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: avx512_bf16)
    assert native_bf16("cpu") is (expected == "bf16")
    assert resolve_precision("auto", "cpu") == expected
    assert resolve_precision("bf16", "cpu") == "bf16"  # asked for: kept (srl-train warns)
    assert resolve_precision("fp32", "cpu") == "fp32"
    with pytest.raises(ValueError, match="precision must be one of"):
        resolve_precision("fp16", "cpu")
