"""UpdateStep: the same update as TorchRL's parts one by one; NaN refusal; clip; targets."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import HardUpdate, SoftUpdate

from srl.nets import make_actor, make_critic
from srl.objectives import CRRConfig, CRRLoss
from srl.optim import adam
from srl.trainers import NonFiniteLossError, UpdateStep


def make_loss(seed: int = 0) -> CRRLoss:
    torch.manual_seed(seed)
    actor = make_actor(5, -torch.ones(3), torch.ones(3), in_keys=["observation"], hidden_dims=(16,))
    critic = make_critic(5, 3, in_keys=["observation"], hidden_dims=(16,))
    loss = CRRLoss(actor, critic, config=CRRConfig(weight="binary"))
    loss.make_value_estimator(gamma=0.9)
    return loss


def batch(seed: int, n: int = 32) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    obs = lambda: torch.randn(n, 5, generator=g)
    flags = torch.rand(n, 1, generator=g) < 0.1
    return TensorDict(
        {"observation": obs(), "action": torch.rand(n, 3, generator=g) * 2 - 1,
         "next": {"observation": obs(), "reward": torch.rand(n, 1, generator=g),
                  "done": flags, "terminated": flags.clone()}},
        [n],
    )  # fmt: skip


def reference_step(loss, optimizer, updater, data, clip_norm=None):
    """TorchRL's parts one by one: what UpdateStep must do."""
    out = loss(data)
    (out["loss_actor"] + out["loss_qvalue"]).backward()
    if clip_norm is not None:
        torch.nn.utils.clip_grad_norm_(loss.parameters(), clip_norm)
    optimizer.step()
    optimizer.zero_grad()
    updater.step()


@pytest.mark.parametrize("clip_norm", [None, 0.05])
def test_update_step_is_the_reference_update(clip_norm):
    ref, new = make_loss(), make_loss()
    ref_opt, new_opt = adam(ref.parameters(), lr=1e-2), adam(new.parameters(), lr=1e-2)
    ref_up = SoftUpdate(ref, tau=0.1)
    update = UpdateStep(new, new_opt, updater=SoftUpdate(new, tau=0.1), clip_norm=clip_norm)
    for step in range(4):
        torch.manual_seed(100 + step)  # the same action samples on both sides
        reference_step(ref, ref_opt, ref_up, batch(step), clip_norm)
        torch.manual_seed(100 + step)
        out = update(batch(step))
    assert update.step == 4 and float(out["grad_norm"]) > 0
    for (name, a), b in zip(ref.state_dict().items(), new.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6), name  # weights and targets alike
    assert any("target" in name for name in ref.state_dict())


def test_hard_update_copies_on_its_interval():
    loss = make_loss()
    update = UpdateStep(loss, adam(loss.parameters(), lr=1e-2),
                        updater=HardUpdate(loss, value_network_update_interval=3))  # fmt: skip
    online = lambda: loss.qvalue_network_params.flatten_keys().clone()
    target = lambda: loss.target_qvalue_network_params.flatten_keys().clone()
    before = target()
    for step in range(3):  # TorchRL's HardUpdate copies on every (interval + 1)-th call
        update(batch(step))
        assert (target() == before).all()
    update(batch(3))
    assert (target() == online()).all()


def test_non_finite_loss_is_refused_before_the_weights_move():
    loss = make_loss()
    optimizer = adam(loss.parameters(), lr=1e-2)
    update = UpdateStep(loss, optimizer, updater=SoftUpdate(loss, tau=0.5))
    update(batch(0))
    before = {k: v.clone() for k, v in loss.state_dict().items()}
    bad = batch(1)
    bad["next", "reward"][0] = float("nan")
    with pytest.raises(NonFiniteLossError, match=r"step 12: loss_qvalue = nan"):
        update(bad, step=12)
    for key, value in loss.state_dict().items():
        assert torch.equal(value, before[key]), key
    assert all(p.grad is None for p in loss.parameters())
    assert optimizer.state[next(iter(loss.parameters()))]["step"] == 1


@pytest.mark.slow
def test_compiled_update_matches_eager_within_rounding():
    """The compiled update (losses and backward as one graph) trains the same weights as the
    eager one; inductor's fallback_random keeps eager's random stream."""
    import torch._inductor.config as inductor_config

    eager_loss, compiled_loss = make_loss(), make_loss()
    eager = UpdateStep(eager_loss, adam(eager_loss.parameters(), lr=1e-2),
                       updater=SoftUpdate(eager_loss, tau=0.1))  # fmt: skip
    compiled = UpdateStep(compiled_loss, adam(compiled_loss.parameters(), lr=1e-2),
                          updater=SoftUpdate(compiled_loss, tau=0.1), compile=True)  # fmt: skip
    with inductor_config.patch(fallback_random=True):
        for step in range(3):
            torch.manual_seed(step)
            eager(batch(step))
            torch.manual_seed(step)
            compiled(batch(step))
    for (name, a), b in zip(eager_loss.state_dict().items(), compiled_loss.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-5), name


def test_compiled_update_does_not_recompile_when_new_types_are_seen():
    """An evaluation between updates meets new types, which tensordict memoises in
    ``_TENSORCLASS_MEMO``; the compiled loss must not recompile for it (it did, once per run)."""
    import tensordict.utils

    loss = make_loss()
    update = UpdateStep(loss, adam(loss.parameters(), lr=1e-2),
                        updater=SoftUpdate(loss, tau=0.1), compile=True)  # fmt: skip
    update(batch(0))
    memo = tensordict.utils._TENSORCLASS_MEMO
    size = len(memo)
    tensordict.utils.is_tensorclass(type("NewType", (), {}))  # what an evaluation does
    assert len(memo) == size + 1
    with torch._dynamo.config.patch(error_on_recompile=True):
        update(batch(1))


@pytest.mark.parametrize("return_weight", [0.5, 1.0])
def test_targets_move_only_for_a_loss_that_reads_them(return_weight):
    """A Monte-Carlo critic (return_weight 1) reads no target network: its update skips them."""
    torch.manual_seed(0)
    actor = make_actor(5, -torch.ones(3), torch.ones(3), in_keys=["observation"], hidden_dims=(16,))
    critic = make_critic(5, 3, in_keys=["observation"], hidden_dims=(16,))
    loss = CRRLoss(actor, critic, config=CRRConfig(weight="binary", return_weight=return_weight))
    loss.make_value_estimator(gamma=0.9)
    assert loss.uses_target_networks == (return_weight < 1)
    update = UpdateStep(loss, adam(loss.parameters(), lr=1e-2), updater=SoftUpdate(loss, tau=0.5))
    target = lambda: loss.target_qvalue_network_params.flatten_keys().clone()
    before = target()
    data = batch(0)
    data["return_to_go"] = torch.rand(32, 1)
    update(data)
    moved = not (target() == before).all()
    assert moved == (return_weight < 1)
