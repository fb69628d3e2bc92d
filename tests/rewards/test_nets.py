"""Reward heads: features MLP and pixel conv nets, shapes, normalisation, augmentation, fitting."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from srl.data.annotate import annotate
from srl.rewards import NetReward, RewardConfig, RewardHead, make_reward_method
from tests.rewards.conftest import EPISODES, SEED
from tests.rewards.toy import write_toy_dataset


def pixel_batch(n=3):
    img = lambda: torch.randint(0, 256, (n, 64, 64, 3), dtype=torch.uint8)
    return {"pixels_front": img(), "pixels_hand": img(), "proprio": torch.randn(n, 36)}


def test_features_head_standardises_its_inputs():
    head = RewardHead("features", features_dim=2, hidden_dims=[8])
    x, p = torch.tensor([[3.0, -1.0]]), torch.zeros(1, 36)
    before, at_zero = head(x, p), head(torch.zeros(1, 2), p)
    head.set_normalization({"features": (torch.tensor([3.0, -1.0]), torch.ones(2))})
    assert not torch.allclose(before, head(x, p))
    assert torch.allclose(head(x, p), at_zero)  # x - mean = 0
    assert head(torch.zeros(5, 7, 2), torch.zeros(5, 7, 36)).shape == (5, 7, 1)


def test_pixel_model_reads_both_cameras_and_proprio():
    model = NetReward("pixels", hidden_dims=[16])
    td = TensorDict({"next": pixel_batch()}, batch_size=[3])
    r = model(td)
    assert r.shape == (3, 1) and ((r > 0) & (r < 1)).all()
    assert model.in_keys == [("next", "pixels_front"), ("next", "pixels_hand"), ("next", "proprio")]
    torch.manual_seed(0)
    model.train()
    a, b = model(td), model(td)
    assert not torch.allclose(a, b)  # random shifts while training
    model.eval()
    assert torch.equal(model(td), model(td))


def test_a_pixel_reward_fits_a_toy_pixel_dataset(tmp_path):
    root = write_toy_dataset(tmp_path / "pix", EPISODES, pixels=True)
    a = annotate(root, supervision="timestep", probability=1.0, reward_fraction=1.0,
                 validation_fraction=1 / 16, seed=SEED)  # fmt: skip
    cfg = RewardConfig(
        method="sup_and_flat", eval_every=10, hidden_dims=[16], pixel_channels=8, lr=3e-3
    )
    method = make_reward_method(cfg, obs="pixels", steps=30, batch_size=16, progress=False)
    model = method.fit(a)
    assert isinstance(model, NetReward) and model.obs == "pixels"
    result = method.reports[0].result
    assert [h["step"] for h in result.history] == [10, 20, 30]
    # Success states are 150 levels brighter; a constant reward scores 4/12 on V.
    assert result.best_value >= 0.75


def test_pixel_precision_auto_builds_the_conv_trunk_in_what_the_cpu_runs_natively(
    tmp_path, monkeypatch
):
    import pytest

    from srl.nets import PixelEncoder

    root = write_toy_dataset(tmp_path / "pix", EPISODES, pixels=True)
    a = annotate(root, supervision="timestep", probability=1.0, reward_fraction=1.0,
                 validation_fraction=1 / 16, seed=SEED)  # fmt: skip
    for native, expected in ((False, "fp32"), (True, "bf16")):
        monkeypatch.setattr("srl.nets.precision.native_bf16", lambda device, n=native: n)
        cfg = RewardConfig(method="sup_and_flat", hidden_dims=[8], pixel_channels=8,
                           pixel_precision="auto")  # fmt: skip
        model = make_reward_method(cfg, obs="pixels", steps=1, batch_size=4, progress=False)
        net = model.trainer.new_model(a)
        found = {m.precision for m in net.modules() if isinstance(m, PixelEncoder)}
        assert found == {expected}, (native, found)
    with pytest.raises(ValueError, match="pixel_precision"):
        RewardConfig(pixel_precision="fp16")


def test_a_stopped_pixel_reward_resumes_to_the_weights_of_one_that_never_stopped(tmp_path):
    """The random shifts draw from torch's global generator: its state is checkpointed
    with the model, so the shifts after a resume are the ones the run would have drawn."""
    root = write_toy_dataset(tmp_path / "pix", EPISODES, pixels=True)
    a = annotate(root, supervision="timestep", probability=1.0, reward_fraction=1.0,
                 validation_fraction=1 / 16, seed=SEED)  # fmt: skip
    cfg = RewardConfig(
        method="sup_and_flat", eval_every=5, patience=0, hidden_dims=[16], pixel_channels=8
    )

    def fit(out, steps):
        method = make_reward_method(
            cfg, obs="pixels", steps=steps, batch_size=8, progress=False, out_dir=out
        )
        method.fit(a)
        return method.reports[0].result

    straight = fit(tmp_path / "straight", 20)
    fit(tmp_path / "stopped", 10)  # stops at step 10, as a killed run's last checkpoint
    torch.manual_seed(1234)  # a new process: its generator is in another state
    resumed = fit(tmp_path / "stopped", 20)
    assert [h["step"] for h in resumed.history] == [5, 10, 15, 20]
    assert resumed.history == straight.history

    def last(out):
        return torch.load(out / "checkpoints" / "sup_and_flat.pt", weights_only=True)["model"]

    final, again = last(tmp_path / "straight"), last(tmp_path / "stopped")
    assert all(torch.equal(final[k], again[k]) for k in final)
