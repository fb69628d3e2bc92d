"""CRRLoss on hand-computed toy batches; gradients, targets, state, errors; CWP; C51."""

from __future__ import annotations

import doctest
import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import HardUpdate, SoftUpdate
from torchrl.objectives.utils import ValueEstimators

import srl.objectives.crr
import srl.objectives.distributional
from srl.nets import make_actor, make_critic, make_encoder
from srl.objectives import (
    BASELINE_FNS,
    WEIGHT_FNS,
    CriticWeightedPolicy,
    CRRConfig,
    CRRLoss,
    categorical_projection,
)
from srl.objectives.distributional import categorical_point_mass

# Toy actor: loc = w·s; m samples are loc + OFFSETS[:m], a single sample is loc;
# log π(a|s) = -Σ (a - loc)². Toy critic: Q(s, a) = c·(s + 2a).
OFFSETS = torch.tensor([-1.0, 0.0, 1.0, 2.0])


class ScriptedDist(torch.distributions.Distribution):
    arg_constraints: dict = {}

    def __init__(self, loc: torch.Tensor) -> None:
        self.loc = loc
        super().__init__(loc.shape[:-1], loc.shape[-1:], validate_args=False)

    def sample(self, sample_shape=torch.Size()):
        loc = self.loc.detach()
        if not sample_shape:
            return loc.clone()
        (m,) = sample_shape
        return loc + OFFSETS[:m].view(m, *([1] * loc.ndim))

    def log_prob(self, value):
        return -((value - self.loc) ** 2).sum(-1)


class Scale(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.w = nn.Parameter(torch.tensor(1.0))

    def forward(self, obs):
        return self.w * obs


class Linear2(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.c = nn.Parameter(torch.tensor(1.0))

    def forward(self, obs, action):
        return self.c * (obs + 2 * action)


def toy_actor():
    module = TensorDictModule(Scale(), ["observation"], ["loc"])
    return ProbabilisticActor(module, in_keys=["loc"], distribution_class=ScriptedDist)


def toy_critic():
    return TensorDictModule(Linear2(), ["observation", "action"], ["state_action_value"])


# s = [1, 2], a = [0.5, 3], s' = [3, 4], r = [1, 0], the second transition terminal.
S, A, S_NEXT, R, TERM = [1.0, 2.0], [0.5, 3.0], [3.0, 4.0], [1.0, 0.0], [False, True]
GAMMA = 0.5


def toy_batch(reward: bool = True) -> TensorDict:
    col = lambda xs, dtype=torch.float32: torch.tensor(xs, dtype=dtype).unsqueeze(-1)
    nxt = {"observation": col(S_NEXT), "done": col(TERM, torch.bool)}
    nxt["terminated"] = nxt["done"].clone()
    if reward:
        nxt["reward"] = col(R)
    return TensorDict({"observation": col(S), "action": col(A), "next": nxt}, batch_size=[2])


def toy_loss(**config) -> CRRLoss:
    loss = CRRLoss(toy_actor(), toy_critic(), config=CRRConfig(**config))
    loss.make_value_estimator(gamma=GAMMA)
    SoftUpdate(loss, tau=0.1)  # registers an updater: no target-net warning
    return loss


def hand_advantage(advantage: str, scale: float = 1.0) -> list[float]:
    """A = Q(s,a) - b_j Q(s, a_j) with Q = scale·(s + 2a), a_j = s + offset_j."""
    out = []
    for s, a in zip(S, A):
        q_samples = [scale * (s + 2 * (s + o)) for o in OFFSETS.tolist()]
        baseline = sum(q_samples) / 4 if advantage == "mean" else max(q_samples)
        out.append(scale * (s + 2 * a) - baseline)
    return out


def hand_weight(weight: str, adv: float, beta: float = 1.0) -> float:
    if weight == "exp":
        return min(math.exp(adv / beta), 20.0)
    return float(adv > 0) if weight == "binary" else 1.0


LOG_PROB = [-((a - s) ** 2) for s, a in zip(S, A)]  # loc = s


@pytest.mark.parametrize("weight", ["exp", "binary", "bc"])
@pytest.mark.parametrize("advantage", ["mean", "max"])
def test_actor_loss_matches_hand_computation(weight, advantage):
    out = toy_loss(weight=weight, advantage=advantage)(toy_batch())
    adv = hand_advantage(advantage)
    f = [hand_weight(weight, x) for x in adv]
    expected = -sum(fi * lp for fi, lp in zip(f, LOG_PROB)) / 2
    assert out["loss_actor"].item() == pytest.approx(expected, rel=1e-6)
    assert out["advantage_mean"].item() == pytest.approx(sum(adv) / 2)
    assert out["weight_mean"].item() == pytest.approx(sum(f) / 2, rel=1e-6)


@pytest.mark.parametrize("advantage", ["mean", "max"])
def test_return_advantage_replaces_q_of_the_logged_action_by_the_return(advantage):
    batch = toy_batch()
    batch["return_to_go"] = torch.tensor([[10.0], [0.0]])
    out = toy_loss(weight="binary", advantage=advantage, advantage_q="return")(batch)
    q = [s + 2 * a for s, a in zip(S, A)]  # Q(s, a) = [2, 8]
    baseline = [qa - adv for qa, adv in zip(q, hand_advantage(advantage))]
    adv = [10.0 - baseline[0], 0.0 - baseline[1]]
    f = [float(x > 0) for x in adv]
    assert out["advantage_mean"].item() == pytest.approx(sum(adv) / 2)
    assert out["loss_actor"].item() == pytest.approx(
        -sum(fi * lp for fi, lp in zip(f, LOG_PROB)) / 2
    )
    with pytest.raises(KeyError, match="return_to_go"):
        toy_loss(advantage_q="return")(toy_batch())


def test_hand_advantages_are_the_ones_worked_out():
    assert hand_advantage("mean") == [-2.0, 1.0]
    assert hand_advantage("max") == [-5.0, -2.0]


def test_exp_weight_is_clipped_at_max_weight():
    out = toy_loss(weight="exp", beta=0.1, max_weight=20.0)(toy_batch())
    # A = [-2, 1]: f = [exp(-20), min(exp(10), 20)]
    expected_f = [math.exp(-20.0), 20.0]
    assert out["weight_mean"].item() == pytest.approx(sum(expected_f) / 2)


@pytest.mark.parametrize("name", sorted(WEIGHT_FNS))
def test_weight_fns_are_nonnegative_and_finite(name):
    adv = torch.tensor([-1e6, -1.0, 0.0, 1.0, 1e6])
    f = WEIGHT_FNS[name](adv, beta=1.0, max_weight=20.0)
    assert torch.isfinite(f).all() and (f >= 0).all() and (f <= 20).all()


def test_baselines_reduce_the_sample_dimension():
    q = torch.tensor([[1.0, 5.0], [3.0, 2.0]])  # (m=2, B=2)
    assert BASELINE_FNS["mean"](q).tolist() == [2.0, 3.5]
    assert BASELINE_FNS["max"](q).tolist() == [3.0, 5.0]


def test_num_action_samples_is_used():
    out = toy_loss(advantage="mean", num_action_samples=2)(toy_batch())
    # offsets -1, 0: baselines (s + 2(s-1) + s + 2s)/2 = 3s - 1 -> [2, 5]; Q(s,a) = [2, 8]
    assert out["advantage_mean"].item() == pytest.approx(((2 - 2) + (8 - 5)) / 2)


def test_mse_critic_loss_matches_hand_computation():
    out = toy_loss()(toy_batch())
    # a' = s', Q_targ(s', a') = 3s' = [9, 12]; y = [1 + 0.5·9, 0 + 0] (second terminal)
    y = [1 + GAMMA * 9, 0.0]
    q = [s + 2 * a for s, a in zip(S, A)]  # [2, 8]
    assert out["loss_qvalue"].item() == pytest.approx(((q[0] - y[0]) ** 2 + (q[1] - y[1]) ** 2) / 2)
    assert out["target_value_mean"].item() == pytest.approx(sum(y) / 2)
    assert out["qvalue_mean"].item() == pytest.approx(sum(q) / 2)


@pytest.mark.parametrize("w", [1.0, 0.25])
def test_return_weight_mixes_the_return_to_go_into_the_target(w):
    batch = toy_batch()
    batch["return_to_go"] = torch.tensor([[7.0], [2.0]])
    out = toy_loss(return_weight=w)(batch)
    td = [1 + GAMMA * 9, 0.0]
    y = [(1 - w) * t + w * g for t, g in zip(td, [7.0, 2.0])]
    q = [s + 2 * a for s, a in zip(S, A)]
    assert out["target_value_mean"].item() == pytest.approx(sum(y) / 2)
    assert out["loss_qvalue"].item() == pytest.approx(((q[0] - y[0]) ** 2 + (q[1] - y[1]) ** 2) / 2)


def test_needs_return_to_go_follows_the_options():
    assert not toy_loss().needs_return_to_go
    assert toy_loss(return_weight=0.5).needs_return_to_go
    assert toy_loss(advantage_q="return").needs_return_to_go


def test_return_weight_without_the_key_names_it():
    with pytest.raises(KeyError, match="return_to_go"):
        toy_loss(return_weight=0.5)(toy_batch())


def test_categorical_return_weight_adds_a_projected_point_mass():
    p = [0.2, 0.5, 0.3]
    loss = CRRLoss(toy_actor(), constant_categorical_critic(p), config=CRRConfig(return_weight=0.5))
    loss.make_value_estimator(gamma=0.5)
    SoftUpdate(loss, tau=0.1)
    batch = toy_batch()
    batch["next", "reward"] = torch.full((2, 1), 0.5)
    batch["return_to_go"] = torch.tensor([[1.5], [0.0]])
    out = loss(batch)
    td = [[0.1, 0.75, 0.15], [0.5, 0.5, 0.0]]  # as in the hand computation above
    point = [[0.0, 0.5, 0.5], [1.0, 0.0, 0.0]]  # G = 1.5 between atoms 1 and 2; G = 0 on atom 0
    targets = [[(a + b) / 2 for a, b in zip(t, q)] for t, q in zip(td, point)]
    ce = [-sum(t * math.log(pi) for t, pi in zip(target, p)) for target in targets]
    assert out["loss_qvalue"].item() == pytest.approx(sum(ce) / 2, rel=1e-5)


def test_categorical_point_mass_is_the_projection_with_discount_zero():
    support = torch.linspace(0.0, 25.0, 51)
    probs = torch.softmax(torch.randn(64, 51, generator=torch.Generator().manual_seed(0)), -1)
    value = torch.linspace(-3.0, 30.0, 64).unsqueeze(-1)  # below, on, between, above atoms
    expected = categorical_projection(probs, value, torch.zeros_like(value), support)
    assert torch.allclose(categorical_point_mass(value, support), expected, atol=1e-6)


@pytest.mark.parametrize("categorical", [False, True])
def test_monte_carlo_critic_reads_no_target_network(categorical):
    """With return_weight = 1 the TD target has weight 0: the target actor, critic and
    encoder never run (NaN target weights leave every output finite), and the loss is the
    one of the mixture formula at w = 1."""
    p = [0.2, 0.5, 0.3]
    critic = constant_categorical_critic(p) if categorical else toy_critic()
    loss = CRRLoss(toy_actor(), critic, config=CRRConfig(return_weight=1.0))
    loss.make_value_estimator(gamma=GAMMA)
    SoftUpdate(loss, tau=0.1)
    with torch.no_grad():
        for params in (loss.target_actor_network_params, loss.target_qvalue_network_params):
            params.apply_(lambda x: x.fill_(float("nan")))
    batch = toy_batch()
    batch["return_to_go"] = torch.tensor([[1.5], [0.0]])
    out = loss(batch)
    assert all(torch.isfinite(out[k]).all() for k in out.keys())
    if categorical:
        point = [[0.0, 0.5, 0.5], [1.0, 0.0, 0.0]]
        ce = [-sum(t * math.log(pi) for t, pi in zip(target, p)) for target in point]
        assert out["loss_qvalue"].item() == pytest.approx(sum(ce) / 2, rel=1e-5)
    else:
        q = [s + 2 * a for s, a in zip(S, A)]
        expected = ((q[0] - 1.5) ** 2 + (q[1] - 0.0) ** 2) / 2
        assert out["loss_qvalue"].item() == pytest.approx(expected)


def test_truncation_bootstraps_but_termination_does_not():
    batch = toy_batch()
    batch["next", "terminated"] = torch.zeros(2, 1, dtype=torch.bool)  # truncated, not terminal
    out = toy_loss()(batch)
    assert out["target_value_mean"].item() == pytest.approx((1 + GAMMA * 9 + 0 + GAMMA * 12) / 2)


def test_steps_to_next_obs_discounts_n_steps():
    batch = toy_batch()
    batch["steps_to_next_obs"] = torch.tensor([[2], [1]])
    out = toy_loss()(batch)
    assert out["target_value_mean"].item() == pytest.approx((1 + GAMMA**2 * 9 + 0) / 2)


def set_ensemble(loss: CRRLoss, values: list[float]) -> None:
    for params in (loss.qvalue_network_params, loss.target_qvalue_network_params):
        params["module", "c"].data.copy_(torch.tensor(values))


@pytest.mark.parametrize("target_ensemble", ["min", "mean"])
def test_ensemble_target_and_summed_member_losses(target_ensemble):
    loss = toy_loss(num_qvalue_nets=2, target_ensemble=target_ensemble)
    set_ensemble(loss, [1.0, 2.0])
    out = loss(toy_batch())
    next_q = [[c * 3 * s for c in (1.0, 2.0)] for s in S_NEXT]  # per transition, per member
    reduce = min if target_ensemble == "min" else (lambda xs: sum(xs) / 2)
    y = [R[0] + GAMMA * reduce(next_q[0]), R[1]]
    per_transition = [
        sum((c * (s + 2 * a) - yi) ** 2 for c in (1.0, 2.0)) for s, a, yi in zip(S, A, y)
    ]
    assert out["loss_qvalue"].item() == pytest.approx(sum(per_transition) / 2)
    # the advantage uses the online ensemble mean, 1.5·(s + 2a)
    assert out["advantage_mean"].item() == pytest.approx(sum(hand_advantage("mean", 1.5)) / 2)


def test_ensemble_members_start_from_independent_initialisations():
    critic = make_critic(3, 2, in_keys=["observation"], hidden_dims=(8,))
    loss = CRRLoss(
        make_actor(3, -torch.ones(2), torch.ones(2), in_keys=["observation"]),
        critic,
        config=CRRConfig(num_qvalue_nets=3),
    )
    weights = loss.qvalue_network_params["module", "net", "0", "weight"]
    assert weights.shape[0] == 3
    assert not torch.allclose(weights[0], weights[1]) and not torch.allclose(weights[1], weights[2])


# --- distributional critic ---


def test_projection_hand_example():
    support = torch.tensor([0.0, 1.0, 2.0])
    probs = torch.tensor([[0.2, 0.5, 0.3], [0.2, 0.5, 0.3], [0.2, 0.5, 0.3]])
    reward = torch.tensor([[0.5], [0.5], [5.0]])
    discount = torch.tensor([[0.5], [0.0], [1.0]])
    target = categorical_projection(probs, reward, discount, support)
    # shifted atoms 0.5, 1.0, 1.5 -> [0.1, 0.1+0.5+0.15, 0.15]; terminal: all at 0.5;
    # beyond v_max: all mass on the last atom
    expected = torch.tensor([[0.1, 0.75, 0.15], [0.5, 0.5, 0.0], [0.0, 0.0, 1.0]])
    torch.testing.assert_close(target, expected)


def test_projection_keeps_mass_and_the_mean_inside_the_support():
    torch.manual_seed(0)
    support = torch.linspace(-1.0, 3.0, 9)
    probs = torch.rand(16, 9).softmax(-1)
    reward, discount = torch.rand(16, 1) * 0.2, torch.rand(16, 1) * 0.5  # atoms stay in [-1, 3]
    target = categorical_projection(probs, reward, discount, support)
    torch.testing.assert_close(target.sum(-1), torch.ones(16))
    # no clipping happens here, so the projection preserves the mean exactly
    torch.testing.assert_close(
        (target * support).sum(-1), reward[:, 0] + discount[:, 0] * (probs * support).sum(-1)
    )


def constant_categorical_critic(probs: list[float]) -> TensorDictModule:
    critic = make_critic(
        1,
        1,
        head="categorical",
        in_keys=["observation"],
        num_atoms=3,
        v_min=0.0,
        v_max=2.0,
        hidden_dims=(),
    )
    linear = critic.module.net[0]
    nn.init.zeros_(linear.weight)
    linear.bias.data.copy_(torch.tensor(probs).log())
    return critic


def test_categorical_critic_loss_matches_hand_computation():
    p = [0.2, 0.5, 0.3]
    loss = CRRLoss(toy_actor(), constant_categorical_critic(p))
    loss.make_value_estimator(gamma=0.5)
    SoftUpdate(loss, tau=0.1)
    assert loss.distributional
    batch = toy_batch()
    batch["next", "reward"] = torch.full((2, 1), 0.5)
    out = loss(batch)
    targets = [[0.1, 0.75, 0.15], [0.5, 0.5, 0.0]]  # r + 0.5·z, and r alone (terminal)
    ce = [-sum(t * math.log(pi) for t, pi in zip(target, p)) for target in targets]
    assert out["loss_qvalue"].item() == pytest.approx(sum(ce) / 2, rel=1e-5)
    assert out["qvalue_mean"].item() == pytest.approx(0.5 + 2 * 0.3, rel=1e-5)
    assert out["target_value_mean"].item() == pytest.approx((1.05 + 0.5) / 2, rel=1e-5)


@pytest.mark.parametrize("target_ensemble", ["min", "mean"])
def test_categorical_ensemble_target(target_ensemble):
    critic = constant_categorical_critic([0.2, 0.5, 0.3])
    loss = CRRLoss(
        toy_actor(), critic, config=CRRConfig(num_qvalue_nets=2, target_ensemble=target_ensemble)
    )
    loss.make_value_estimator(gamma=0.5)
    SoftUpdate(loss, tau=0.1)
    bias = loss.target_qvalue_network_params["module", "net", "0", "bias"]
    weight = loss.target_qvalue_network_params["module", "net", "0", "weight"]
    weight.data.zero_()
    members = torch.tensor([[0.2, 0.5, 0.3], [0.6, 0.3, 0.1]])  # means 1.1 and 0.5
    bias.data.copy_(members.log())
    batch = toy_batch()
    batch["next", "terminated"] = torch.zeros(2, 1, dtype=torch.bool)
    batch["next", "reward"] = torch.zeros(2, 1)
    out = loss(batch)
    next_mean = 0.5 if target_ensemble == "min" else (1.1 + 0.5) / 2
    # with r = 0 and γ = 0.5 no atom is clipped, so the target mean is γ·E[Z']
    assert out["target_value_mean"].item() == pytest.approx(0.5 * next_mean, rel=1e-5)


# --- gradients, targets, state ---


def feature_batch(batch_size: int = 6, action_dim: int = 9) -> TensorDict:
    obs = lambda: {"features": torch.randn(batch_size, 5), "proprio": torch.randn(batch_size, 36)}
    return TensorDict(
        {
            **obs(),
            "action": torch.rand(batch_size, action_dim) * 2 - 1,
            "next": {
                **obs(),
                "reward": torch.rand(batch_size, 1),
                "done": torch.zeros(batch_size, 1, dtype=torch.bool),
                "terminated": torch.zeros(batch_size, 1, dtype=torch.bool),
            },
        },
        batch_size=[batch_size],
    )


def feature_loss(head: str = "scalar", **config) -> CRRLoss:
    encoder = make_encoder("features", features_dim=5, embed_dim=16, hidden_dims=(16,))
    actor = make_actor(16, -torch.ones(9), torch.ones(9), hidden_dims=(16,))
    kwargs = {"num_atoms": 5, "v_min": 0.0, "v_max": 4.0} if head == "categorical" else {}
    critic = make_critic(16, 9, head=head, hidden_dims=(16,), **kwargs)
    loss = CRRLoss(actor, critic, encoder_network=encoder, config=CRRConfig(**config))
    loss.make_value_estimator(gamma=0.9)
    return loss


def grads(params) -> list[bool]:
    return [p.grad is not None and bool(p.grad.abs().sum() > 0) for p in params.values(True, True)]


def any_grad(params) -> bool:
    return any(p.grad is not None for p in params.values(True, True))


@pytest.mark.parametrize("head", ["scalar", "categorical"])
@pytest.mark.parametrize("encoder_update", ["critic", "actor", "both"])
def test_gradients_reach_only_the_intended_parameters(head, encoder_update):
    torch.manual_seed(0)
    loss = feature_loss(head, encoder_update=encoder_update, num_qvalue_nets=2)
    SoftUpdate(loss, tau=0.1)
    targets = [
        loss.target_actor_network_params,
        loss.target_qvalue_network_params,
        loss.target_encoder_network_params,
    ]

    loss(feature_batch())["loss_actor"].backward()
    assert any(grads(loss.actor_network_params))
    assert not any_grad(loss.qvalue_network_params)
    assert any_grad(loss.encoder_network_params) == (encoder_update in ("actor", "both"))
    loss.zero_grad(set_to_none=True)

    loss(feature_batch())["loss_qvalue"].backward()
    assert not any_grad(loss.actor_network_params)
    assert any(grads(loss.qvalue_network_params))
    assert any_grad(loss.encoder_network_params) == (encoder_update in ("critic", "both"))
    for target in targets:
        assert all(not p.requires_grad and p.grad is None for p in target.values(True, True))


def test_loss_trains_the_modules_it_was_given():
    torch.manual_seed(0)
    encoder = make_encoder("features", features_dim=5, embed_dim=16, hidden_dims=(16,))
    actor = make_actor(16, -torch.ones(9), torch.ones(9), hidden_dims=(16,))
    loss = CRRLoss(actor, make_critic(16, 9, hidden_dims=(16,)), encoder_network=encoder)
    SoftUpdate(loss, tau=0.1)
    before = [p.detach().clone() for p in (*actor.parameters(), *encoder.parameters())]
    optim = torch.optim.SGD(loss.parameters(), lr=0.1)
    out = loss(feature_batch())
    (out["loss_actor"] + out["loss_qvalue"]).backward()
    optim.step()
    after = list(actor.parameters()) + list(encoder.parameters())
    assert any(not torch.equal(b, a) for b, a in zip(before, after))


def perturb_online(loss: CRRLoss) -> None:
    with torch.no_grad():
        for name in ("actor_network_params", "qvalue_network_params", "encoder_network_params"):
            for p in getattr(loss, name).values(True, True):
                if isinstance(p, nn.Parameter):
                    p.add_(1.0)


def flat(params) -> list[torch.Tensor]:
    """The entries that are parameters online (not buffers such as the input normalisation,
    which the targets copy once); target entries are all buffers, so keys decide."""
    return [params.get(k).detach().clone() for k in PARAM_KEYS[id(params)]]


NAMES = ("actor_network", "qvalue_network", "encoder_network")
PARAM_KEYS: dict[int, list] = {}


def index_parameters(loss: CRRLoss) -> None:
    """Records, for online and target params alike, the keys of the online parameters."""
    for n in NAMES:
        online = getattr(loss, f"{n}_params")
        keys = [k for k, v in online.items(True, True) if isinstance(v, nn.Parameter)]
        PARAM_KEYS[id(online)] = PARAM_KEYS[id(getattr(loss, f"target_{n}_params"))] = keys


def test_soft_update_moves_every_target_by_tau():
    loss = feature_loss(num_qvalue_nets=2)
    index_parameters(loss)
    updater = SoftUpdate(loss, tau=0.25)
    old = {n: flat(getattr(loss, f"target_{n}_params")) for n in NAMES}
    perturb_online(loss)
    updater.step()
    for n in NAMES:
        source = flat(getattr(loss, f"{n}_params"))
        new = flat(getattr(loss, f"target_{n}_params"))
        for o, s, t in zip(old[n], source, new):
            torch.testing.assert_close(t, 0.75 * o + 0.25 * s)


def test_hard_update_copies_after_the_interval():
    loss = feature_loss()
    index_parameters(loss)
    updater = HardUpdate(loss, value_network_update_interval=2)
    perturb_online(loss)
    for step in range(3):
        updater.step()
        for n in NAMES:
            same = all(
                torch.equal(s, t)
                for s, t in zip(
                    flat(getattr(loss, f"{n}_params")), flat(getattr(loss, f"target_{n}_params"))
                )
            )
            # TorchRL's HardUpdate copies when its counter reaches the interval: step 3
            assert same == (step == 2), (n, step)


def test_state_dict_round_trip():
    torch.manual_seed(0)
    loss = feature_loss("categorical", num_qvalue_nets=2)
    updater = SoftUpdate(loss, tau=0.5)
    optim = torch.optim.SGD(loss.parameters(), lr=0.1)
    out = loss(feature_batch())
    (out["loss_actor"] + out["loss_qvalue"]).backward()
    optim.step()
    updater.step()

    torch.manual_seed(1)
    restored = feature_loss("categorical", num_qvalue_nets=2)
    SoftUpdate(restored, tau=0.5)
    restored.load_state_dict(loss.state_dict())
    for (k, a), (k2, b) in zip(loss.state_dict().items(), restored.state_dict().items()):
        assert k == k2 and torch.equal(a, b), k
    batch = feature_batch()
    torch.manual_seed(2)
    expected = loss(batch)
    torch.manual_seed(2)
    got = restored(batch)
    for key in expected.keys():
        torch.testing.assert_close(got[key], expected[key])


def test_train_and_eval_reach_the_functional_modules():
    loss = feature_loss()
    loss.eval()
    assert not any(getattr(loss, n).training for n in NAMES)
    loss.train()
    assert all(getattr(loss, n).training for n in NAMES)


def test_pixel_encoder_runs_once_per_observation():
    torch.manual_seed(0)
    encoder = make_encoder("pixels", channels=8, num_layers=2, feature_dim=8, proprio_embed_dim=8)
    calls = []
    encoder.module.register_forward_hook(lambda m, i, o: calls.append(o.shape))
    actor = make_actor(16, -torch.ones(9), torch.ones(9), hidden_dims=(8,))
    loss = CRRLoss(actor, make_critic(16, 9, hidden_dims=(8,)), encoder_network=encoder)
    SoftUpdate(loss, tau=0.1)
    pix = lambda: torch.randint(0, 256, (3, 64, 64, 3), dtype=torch.uint8)
    obs = lambda: {"pixels_front": pix(), "pixels_hand": pix(), "proprio": torch.randn(3, 36)}
    batch = TensorDict(
        {
            **obs(),
            "action": torch.zeros(3, 9),
            "next": {
                **obs(),
                "reward": torch.zeros(3, 1),
                "done": torch.zeros(3, 1, dtype=torch.bool),
                "terminated": torch.zeros(3, 1, dtype=torch.bool),
            },
        },
        batch_size=[3],
    )
    out = loss(batch)
    assert calls == [torch.Size([3, 16])] * 2  # s and s', not once per action sample
    assert torch.isfinite(out["loss_actor"]) and torch.isfinite(out["loss_qvalue"])


# --- keys and errors ---


def test_missing_reward_says_to_relabel():
    loss = toy_loss()
    for call in (loss, loss.qvalue_loss):
        with pytest.raises(
            KeyError,
            match="dataset not relabelled: run the RewardRelabel transform or use reward=gt",
        ):
            call(toy_batch(reward=False))


def test_set_keys_moves_the_reward_key():
    loss = toy_loss()
    loss.set_keys(reward="learned_reward")
    assert ("next", "learned_reward") in loss.in_keys
    with pytest.raises(KeyError, match="learned_reward"):
        loss(toy_batch())
    batch = toy_batch()
    batch["next", "learned_reward"] = batch["next", "reward"]
    assert loss(batch)["loss_qvalue"].item() == pytest.approx(
        toy_loss()(toy_batch())["loss_qvalue"].item()
    )


def test_action_dim_mismatch_is_reported():
    loss = feature_loss()
    SoftUpdate(loss, tau=0.1)
    with pytest.raises(ValueError, match="has 7 dimensions but the actor's actions have 9"):
        loss(feature_batch(action_dim=7))


def test_in_keys_list_observations_and_next_observations():
    keys = set(feature_loss().in_keys)
    assert {"features", "proprio", ("next", "features"), ("next", "reward"), "action"} <= keys


@pytest.mark.parametrize(
    ("key", "value", "allowed"),
    [
        ("weight", "softmax", "exp, binary, bc"),
        ("advantage", "median", "mean, max"),
        ("target_ensemble", "max", "min, mean"),
        ("encoder_update", "none", "critic, actor, both"),
        ("advantage_q", "td", "critic, return"),
    ],
)
def test_config_rejects_unknown_options(key, value, allowed):
    with pytest.raises(
        ValueError, match=rf"CRRConfig\.{key}='{value}' is not allowed; choose one of: {allowed}"
    ):
        CRRConfig(**{key: value})


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("beta", 0.0),
        ("max_weight", -1.0),
        ("num_action_samples", 0),
        ("num_qvalue_nets", 0),
        ("return_weight", 1.5),
        ("return_weight", -0.1),
    ],
)
def test_config_rejects_bad_numbers(key, value):
    with pytest.raises(ValueError, match=rf"CRRConfig\.{key} must be"):
        CRRConfig(**{key: value})


def test_only_td0_is_supported():
    with pytest.raises(NotImplementedError, match="TD1"):
        toy_loss().make_value_estimator(ValueEstimators.TD1)


# --- critic-weighted policy ---


def test_cwp_argmax_picks_the_best_sample():
    policy = CriticWeightedPolicy(toy_loss(), num_samples=4, selection="argmax")
    td = policy(TensorDict(observation=torch.tensor([[1.0], [2.0]]), batch_size=[2]))
    assert td["action"].tolist() == [[3.0], [4.0]]  # loc + 2, the largest offset


def test_cwp_softmax_samples_in_proportion_to_exp_q():
    torch.manual_seed(0)
    policy = CriticWeightedPolicy(toy_loss(), num_samples=4, temperature=1.0)
    td = policy(TensorDict(observation=torch.zeros(4000, 1), batch_size=[4000]))
    # Q = 2a for a in {-1, 0, 1, 2}: P(a = 2) = e^4 / (e^-2 + 1 + e^2 + e^4)
    expected = math.exp(4) / (math.exp(-2) + 1 + math.exp(2) + math.exp(4))
    assert (td["action"] == 2.0).float().mean().item() == pytest.approx(expected, abs=0.02)


def test_cwp_acts_in_eval_mode_and_restores_modes():
    loss = feature_loss()
    seen = []
    loss.encoder_network.register_forward_pre_hook(lambda m, i: seen.append(m.training))
    policy = CriticWeightedPolicy(loss)
    policy.eval()
    obs = feature_batch().exclude("next", "action")
    assert policy(obs)["action"].shape == (6, 9)
    assert seen == [False] and loss.encoder_network.training
    assert policy(obs[0])["action"].shape == (9,)


def test_cwp_rejects_bad_options():
    with pytest.raises(ValueError, match="selection='mode' is not allowed"):
        CriticWeightedPolicy(toy_loss(), selection="mode")


@pytest.mark.parametrize("module", [srl.objectives.crr, srl.objectives.distributional])
def test_docstring_examples_run(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("advantage", ["mean", "max"])
def test_actor_loss_alone_equals_the_one_in_forward(advantage):
    # forward reuses the critic loss's Q(s, a); actor_loss computes it in one pass with the
    # samples: both must give the hand-computed value
    loss = toy_loss(weight="exp", advantage=advantage)
    alone, metadata = loss.actor_loss(toy_batch())
    together = loss(toy_batch())
    assert alone.item() == pytest.approx(together["loss_actor"].item(), rel=1e-6)
    assert metadata["advantage_mean"].item() == pytest.approx(sum(hand_advantage(advantage)) / 2)


def test_compiled_loss_matches_eager():
    """``train.compile=true`` runs the same maths: equal losses and gradients on one batch."""
    torch.manual_seed(0)
    loss = feature_loss("categorical")
    SoftUpdate(loss, tau=0.1)
    batch = feature_batch()
    compiled = torch.compile(loss)
    results = []
    with torch._inductor.config.patch(fallback_random=True):  # eager's RNG stream
        for forward in (loss, compiled):
            torch.manual_seed(1)
            loss.zero_grad(set_to_none=True)
            out = forward(batch.clone())
            (out["loss_actor"] + out["loss_qvalue"]).backward()
            grad = torch.cat([p.grad.flatten() for p in loss.parameters() if p.grad is not None])
            results.append((out["loss_actor"].detach(), out["loss_qvalue"].detach(), grad))
    for eager, comp in zip(*results):
        torch.testing.assert_close(comp, eager, rtol=1e-4, atol=1e-5)


# --- cross-fitted critics (critic_folds) ---


def folded_batch(episodes: list[int]) -> TensorDict:
    batch = feature_batch(len(episodes))
    batch["episode"] = torch.tensor(episodes)
    batch["return_to_go"] = torch.rand(len(episodes), 1) * 4
    return batch


def critic_grads(loss: CRRLoss, batch: TensorDict) -> list[torch.Tensor]:
    loss.zero_grad(set_to_none=True)
    out, _ = loss.qvalue_loss(batch)
    out.backward()
    leaves = loss.qvalue_network_params.flatten_keys()
    found = [leaves.get(k).grad for k in sorted(leaves.keys())]  # each (K, ...); buffers: None
    return [grad.clone() for grad in found if grad is not None]


@pytest.mark.parametrize("head", ["scalar", "categorical"])
def test_each_cross_fitted_critic_learns_only_from_the_other_folds(head):
    torch.manual_seed(0)
    loss = feature_loss(head, return_weight=1.0, num_qvalue_nets=2, critic_folds=2,
                        advantage_q="return", weight="binary")  # fmt: skip
    assert unravel_in(loss, "episode")
    batch = folded_batch([0, 1, 2, 3, 4, 5])  # folds 0, 1, 0, 1, 0, 1
    before = critic_grads(loss, batch)
    changed = batch.clone()
    changed["return_to_go"][0::2] += 2.0  # fold 0's returns
    after = critic_grads(loss, changed)
    assert len(before) >= 4
    for a, b in zip(before, after):
        assert torch.equal(a[0], b[0])  # critic 0 never reads fold 0's episodes
        assert not torch.equal(a[1], b[1])  # critic 1 does


def unravel_in(loss: CRRLoss, key: str) -> bool:
    return key in [k if isinstance(k, str) else k[0] for k in loss.in_keys]


def test_the_advantage_reads_the_critic_that_never_saw_the_episode():
    loss = feature_loss(return_weight=1.0, num_qvalue_nets=2, critic_folds=2)
    batch = folded_batch([0, 1, 3])
    values = torch.tensor([[10.0, 11.0, 12.0], [20.0, 21.0, 22.0]])  # (K, B)
    assert loss._held_out(values, batch).tolist() == [10.0, 21.0, 22.0]
    samples = torch.stack([values, values + 100])  # (m=2, K, B) -> (K, m, B)
    assert loss._held_out(samples.transpose(0, 1), batch).tolist() == [
        [10.0, 21.0, 22.0], [110.0, 121.0, 122.0],
    ]  # fmt: skip
    plain = feature_loss(num_qvalue_nets=2)
    assert plain._held_out(values, batch).tolist() == [15.0, 16.0, 17.0]  # the ensemble mean


def test_cross_fitting_needs_one_critic_per_fold_and_the_episode():
    with pytest.raises(ValueError, match="critic_folds=2 needs one critic per fold"):
        CRRConfig(critic_folds=2)
    with pytest.raises(ValueError, match="critic_folds must be an integer >= 1"):
        CRRConfig(critic_folds=0)
    loss = feature_loss(return_weight=1.0, num_qvalue_nets=2, critic_folds=2)
    batch = folded_batch([0, 1]).exclude("episode")
    with pytest.raises(KeyError, match="needs each transition's episode index"):
        loss(batch)
