"""D4PGLoss and BCLoss: hand-computed values, where the gradients go, errors."""

from __future__ import annotations

import doctest

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import SoftUpdate

import srl.objectives.bc
import srl.objectives.d4pg
from srl.nets import make_actor, make_critic, make_encoder
from srl.objectives import BCLoss, D4PGConfig, D4PGLoss


class PointDist(torch.distributions.Distribution):
    """A toy policy: its deterministic action is ``loc``; log π(a|s) = -Σ (a - loc)²."""

    arg_constraints: dict = {}

    def __init__(self, loc: torch.Tensor) -> None:
        self.loc = loc
        super().__init__(loc.shape[:-1], loc.shape[-1:], validate_args=False)

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self.loc

    def sample(self, sample_shape=torch.Size()):
        return self.loc.detach().expand(*sample_shape, *self.loc.shape).clone()

    def log_prob(self, value):
        return -((value - self.loc) ** 2).sum(-1)


class Scale(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.w = nn.Parameter(torch.tensor(1.0))

    def forward(self, obs):
        return self.w * obs


class Linear2(nn.Module):
    """Q(s, a) = c·(s + 2a)."""

    def __init__(self) -> None:
        super().__init__()
        self.c = nn.Parameter(torch.tensor(1.0))

    def forward(self, obs, action):
        return self.c * (obs + 2 * action)


def toy_actor():
    module = TensorDictModule(Scale(), ["observation"], ["loc"])
    return ProbabilisticActor(module, in_keys=["loc"], distribution_class=PointDist)


def toy_critic():
    return TensorDictModule(Linear2(), ["observation", "action"], ["state_action_value"])


S, A, S_NEXT, R, TERM = [1.0, 2.0], [0.5, 3.0], [3.0, 4.0], [1.0, 0.0], [False, True]
GAMMA = 0.5


def toy_batch() -> TensorDict:
    col = lambda xs, dtype=torch.float32: torch.tensor(xs, dtype=dtype).unsqueeze(-1)
    nxt = {"observation": col(S_NEXT), "done": col(TERM, torch.bool), "reward": col(R)}
    nxt["terminated"] = nxt["done"].clone()
    return TensorDict({"observation": col(S), "action": col(A), "next": nxt}, batch_size=[2])


def toy_d4pg(**config) -> D4PGLoss:
    loss = D4PGLoss(toy_actor(), toy_critic(), config=D4PGConfig(**config))
    loss.make_value_estimator(gamma=GAMMA)
    SoftUpdate(loss, tau=0.1)
    return loss


def test_d4pg_losses_match_hand_computation():
    out = toy_d4pg()(toy_batch())
    # μ(s) = s, so Q(s, μ(s)) = 3s: L_μ = -mean(3, 6)
    assert out["loss_actor"].item() == pytest.approx(-(3 + 6) / 2)
    assert out["policy_qvalue_mean"].item() == pytest.approx((3 + 6) / 2)
    # a' = μ_targ(s') = s': Q_targ = 3s' = 9 for the first; the second is terminal
    y = [1 + GAMMA * 9, 0.0]
    q = [s + 2 * a for s, a in zip(S, A)]
    assert out["loss_qvalue"].item() == pytest.approx(
        sum((qi - yi) ** 2 for qi, yi in zip(q, y)) / 2
    )


def test_d4pg_actor_gradient_is_the_policy_gradient_through_q():
    loss = toy_d4pg()
    out = loss(toy_batch())
    out["loss_actor"].backward()
    # L_μ = -mean(c·(s + 2ws)) -> dL/dw = -mean(2cs) = -3 at c = 1; the critic gets none
    assert loss.actor_network_params["module", "0", "module", "w"].grad.item() == pytest.approx(-3)
    c_grad = loss.qvalue_network_params["module", "c"].grad
    assert c_grad is None or c_grad.item() == 0


def feature_d4pg(head="categorical", **config):
    encoder = make_encoder("features", features_dim=5, embed_dim=16, hidden_dims=(16,))
    actor = make_actor(16, -torch.ones(9), torch.ones(9), hidden_dims=(16,))
    kwargs = {"num_atoms": 5, "v_min": 0.0, "v_max": 4.0} if head == "categorical" else {}
    critic = make_critic(16, 9, head=head, hidden_dims=(16,), **kwargs)
    loss = D4PGLoss(actor, critic, encoder_network=encoder, config=D4PGConfig(**config))
    loss.make_value_estimator(gamma=0.9)
    return loss


def feature_batch(n=6, action_dim=9):
    obs = lambda: {"features": torch.randn(n, 5), "proprio": torch.randn(n, 36)}
    return TensorDict(
        {
            **obs(),
            "action": torch.rand(n, action_dim) * 2 - 1,
            "next": {
                **obs(),
                "reward": torch.rand(n, 1),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        batch_size=[n],
    )


def has_grad(params) -> bool:
    return any(p.grad is not None and p.grad.abs().sum() > 0 for p in params.values(True, True))


@pytest.mark.parametrize("head", ["scalar", "categorical"])
def test_d4pg_gradients_reach_only_the_intended_parameters(head):
    torch.manual_seed(0)
    loss = feature_d4pg(head)
    out = loss(feature_batch())
    out["loss_actor"].backward(retain_graph=True)
    assert has_grad(loss.actor_network_params)
    assert not has_grad(loss.qvalue_network_params)
    assert not has_grad(loss.encoder_network_params)  # encoder_update="critic"
    loss.zero_grad()
    out["loss_qvalue"].backward()
    assert has_grad(loss.qvalue_network_params) and has_grad(loss.encoder_network_params)
    assert not has_grad(loss.actor_network_params)
    for name in ("actor", "qvalue", "encoder"):
        target = getattr(loss, f"target_{name}_network_params")
        assert all(not p.requires_grad for p in target.values(True, True))


def test_d4pg_rejects_mismatched_actions_and_bad_config():
    with pytest.raises(ValueError, match="has 7 dimensions but the actor's actions have 9"):
        feature_d4pg()(feature_batch(action_dim=7))
    with pytest.raises(ValueError, match="D4PGConfig.target_ensemble='max' is not allowed"):
        D4PGConfig(target_ensemble="max")
    with pytest.raises(ValueError, match="num_qvalue_nets must be an integer >= 1"):
        D4PGConfig(num_qvalue_nets=0)


def test_d4pg_state_dict_round_trip():
    torch.manual_seed(0)
    loss = feature_d4pg(num_qvalue_nets=2)
    torch.manual_seed(1)
    other = feature_d4pg(num_qvalue_nets=2)
    other.load_state_dict(loss.state_dict())
    batch = feature_batch()
    a, b = loss(batch), other(batch)
    for key in a.keys():
        torch.testing.assert_close(a[key], b[key])


# --- BC ---


def test_bc_loss_is_the_negative_log_likelihood():
    loss = BCLoss(toy_actor())
    out = loss(toy_batch())
    # -log π(a|s) = (a - s)²: (0.5 - 1)², (3 - 2)²
    assert out["loss_bc"].item() == pytest.approx((0.25 + 1.0) / 2)


def test_bc_with_encoder_trains_encoder_and_actor():
    torch.manual_seed(0)
    encoder = make_encoder("features", features_dim=5, embed_dim=8, hidden_dims=(8,))
    loss = BCLoss(
        make_actor(8, -torch.ones(9), torch.ones(9), hidden_dims=(8,)), encoder_network=encoder
    )
    loss(feature_batch())["loss_bc"].backward()
    grads = [p.grad for p in loss.parameters()]
    assert grads and all(g is not None for g in grads)
    assert loss.observation_keys == ["features", "proprio"]


def test_bc_rejects_mismatched_actions():
    loss = BCLoss(make_actor(38, -torch.ones(9), torch.ones(9), in_keys=["features", "proprio"]))
    with pytest.raises(ValueError, match="has 4 dimensions but the actor's actions have 9"):
        loss(feature_batch(action_dim=4))


@pytest.mark.parametrize("module", [srl.objectives.d4pg, srl.objectives.bc])
def test_docstring_examples_run(module):
    assert doctest.testmod(module, optionflags=doctest.ELLIPSIS).failed == 0
