"""FQELoss on small MDPs whose value is known in closed form; targets, state, errors."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.objectives import HardUpdate, SoftUpdate

from srl.nets import make_critic
from srl.objectives import FQELoss

GAMMA = 0.9
H = 8  # the chain's episodes: steps 0..H-1, terminated after the last


class ConstantAction(torch.nn.Module):
    """π(s) = ``action`` whatever ``s``: the fixed policy FQE evaluates."""

    def __init__(self, action: float) -> None:
        super().__init__()
        self.action = action

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.full((*observation.shape[:-1], 1), self.action)


def policy(action: float) -> TensorDictModule:
    return TensorDictModule(ConstantAction(action), ["observation"], ["action"])


def chain(episodes: int, *, action_reward: bool, seed: int = 0) -> TensorDict:
    """``episodes`` logged runs of an ``H``-step chain: state one-hot of the step, logged
    actions uniform in [-1, 1], reward 1 (or ``(a + 1) / 2`` of the logged action),
    ``terminated`` on the last step."""
    generator = torch.Generator().manual_seed(seed)
    t = torch.arange(H).repeat(episodes)  # (episodes * H,)
    eye = torch.eye(H + 1)
    action = torch.rand(len(t), 1, generator=generator) * 2 - 1
    reward = (action + 1) / 2 if action_reward else torch.ones(len(t), 1)
    last = (t == H - 1).unsqueeze(-1)
    return TensorDict(
        {
            "observation": eye[t],
            "action": action,
            "next": {"observation": eye[t + 1], "reward": reward, "done": last,
                     "terminated": last},
        },
        batch_size=[len(t)],
    )  # fmt: skip


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny nets: a second thread costs more than it gives
    yield
    torch.set_num_threads(threads)


def fit(loss: FQELoss, data: TensorDict, *, steps: int, updater, seed: int = 0) -> None:
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    optim = torch.optim.Adam(loss.parameters(), lr=3e-3)
    for _ in range(steps):
        batch = data[torch.randint(len(data), (128,), generator=generator)]
        optim.zero_grad()
        loss(batch)["loss_qvalue"].backward()
        optim.step()
        updater.step()


def make_loss(action: float, in_dim: int = H + 1, seed: int = 0) -> FQELoss:
    torch.manual_seed(seed)
    critic = make_critic(in_dim, 1, in_keys=["observation"], hidden_dims=(64,))
    loss = FQELoss(policy(action), critic, reward_scale=1 - GAMMA)
    loss.make_value_estimator(gamma=GAMMA)
    return loss


def start_state() -> TensorDict:
    return TensorDict(observation=torch.eye(H + 1)[:1], batch_size=[1])


def test_constant_reward_chain_converges_to_the_discounted_horizon():
    # V(s_0) = sum_{k<H} γ^k = (1 - γ^H) / (1 - γ): normalised, 1 - γ^H
    loss = make_loss(0.0)
    fit(loss, chain(8, action_reward=False), steps=600,
        updater=HardUpdate(loss, value_network_update_interval=40))  # fmt: skip
    assert loss.value(start_state()).item() == pytest.approx(1 - GAMMA**H, abs=0.03)


@pytest.mark.parametrize("action", [-0.8, 0.8])
def test_the_value_is_the_evaluated_policys_not_the_logged_behaviours(action):
    # r = (a + 1) / 2: π's value is (1 - γ^H)(action + 1)/2 per unit; the behaviour's
    # (uniform actions) would be half of 1 - γ^H for both policies
    loss = make_loss(action)
    fit(loss, chain(16, action_reward=True), steps=600, updater=SoftUpdate(loss, tau=0.05))
    expected = (1 - GAMMA**H) * (action + 1) / 2
    assert loss.value(start_state()).item() == pytest.approx(expected, abs=0.04)


def test_a_truncated_step_bootstraps_a_terminated_one_does_not():
    # one state looping on itself with r = 1: truncated (done, not terminated) the value is
    # 1 / (1 - γ), normalised 1; terminated it is the one reward, normalised 1 - γ
    obs = torch.ones(64, 1)
    values = {}
    for terminated in (False, True):
        data = TensorDict(
            {"observation": obs, "action": torch.zeros(64, 1),
             "next": {"observation": obs, "reward": torch.ones(64, 1),
                      "done": torch.ones(64, 1, dtype=torch.bool),
                      "terminated": torch.full((64, 1), terminated)}},
            batch_size=[64],
        )  # fmt: skip
        loss = make_loss(0.0, in_dim=1)
        fit(loss, data, steps=300, updater=HardUpdate(loss, value_network_update_interval=5))
        values[terminated] = loss.value(data[:1]).item()
    assert values[False] == pytest.approx(1.0, abs=0.05)
    assert values[True] == pytest.approx(1 - GAMMA, abs=0.02)


def test_the_same_seed_fits_the_same_critic():
    data = chain(4, action_reward=True)
    values = []
    for _ in range(2):
        loss = make_loss(0.5, seed=3)
        fit(loss, data, steps=50, updater=SoftUpdate(loss, tau=0.05), seed=3)
        values.append(loss.value(start_state()))
    assert torch.equal(values[0], values[1])


def test_the_target_reads_the_policy_at_the_next_state_and_the_target_critic():
    class Linear(torch.nn.Module):  # Q(s, a) = w (s + a)
        def __init__(self) -> None:
            super().__init__()
            self.w = torch.nn.Parameter(torch.tensor(2.0))

        def forward(self, s, a):
            return self.w * (s + a)

    critic = TensorDictModule(Linear(), ["observation", "action"], ["state_action_value"])
    loss = FQELoss(policy(0.5), critic, reward_scale=0.1)
    loss.make_value_estimator(gamma=GAMMA)
    with torch.no_grad():
        loss.qvalue_network_params["module", "w"].fill_(3.0)  # online moves, target stays 2
    batch = TensorDict(
        {"observation": torch.tensor([[1.0]]), "action": torch.tensor([[0.0]]),
         "next": {"observation": torch.tensor([[4.0]]), "reward": torch.tensor([[1.0]]),
                  "done": torch.tensor([[False]]), "terminated": torch.tensor([[False]])}},
        batch_size=[1],
    )  # fmt: skip
    out = loss(batch)
    # y = 0.1 * 1 + 0.9 * 2 * (4 + 0.5) = 8.2; Q(s, a) = 3 * (1 + 0) = 3
    assert out["target_value_mean"].item() == pytest.approx(8.2)
    assert out["loss_qvalue"].item() == pytest.approx((3 - 8.2) ** 2, rel=1e-5)
    assert loss.value(batch).item() == pytest.approx(3 * (1 + 0.5))


def test_the_policy_is_neither_trained_nor_saved():
    class Learnable(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.bias = torch.nn.Parameter(torch.zeros(1))

        def forward(self, observation):
            return self.bias.expand(*observation.shape[:-1], 1)

    actor = TensorDictModule(Learnable(), ["observation"], ["action"])
    loss = make_loss(0.0)
    loss.__dict__["policy"] = actor
    assert not any(p is actor.module.bias for p in loss.parameters())
    assert all(not k.startswith("policy") for k in loss.state_dict())
    loss(chain(1, action_reward=False))["loss_qvalue"].backward()
    assert actor.module.bias.grad is None


def test_bad_inputs_are_refused_with_what_to_do():
    with pytest.raises(ValueError, match="reward_scale must be > 0"):
        FQELoss(policy(0.0), make_critic(1, 1, in_keys=["observation"]), reward_scale=0)
    with pytest.raises(ValueError, match="reduction='max' is not allowed"):
        FQELoss(policy(0.0), make_critic(1, 1, in_keys=["observation"]), reduction="max")
    loss = make_loss(0.0)
    batch = chain(1, action_reward=False)
    del batch["next", "reward"]
    with pytest.raises(KeyError, match="dataset not relabelled"):
        loss(batch)


def test_in_keys_name_every_key_a_batch_needs():
    loss = make_loss(0.0)
    assert set(loss.in_keys) == {
        "action", "observation", ("next", "observation"), ("next", "reward"),
        ("next", "done"), ("next", "terminated"),
    }  # fmt: skip
