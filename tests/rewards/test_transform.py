"""RewardRelabel on an env, on sampled batches, over a whole storage; thresholds, files, errors."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from srl.data import TrajectoryDataset
from srl.rewards import (
    DemoLookupReward,
    GroundTruthReward,
    MeanReward,
    NetReward,
    RewardInputError,
    RewardRelabel,
    load_reward_model,
)
from srl.rewards.relabel import relabel_dataset
from tests.rewards.toy import FEATURES_DIM


def net(features_dim=FEATURES_DIM, seed=0):
    torch.manual_seed(seed)
    model = NetReward("features", features_dim=features_dim, hidden_dims=[16])
    # A non-trivial normalisation, so that saving and loading must carry the buffers.
    model.head.set_normalization(
        {"features": (torch.ones(features_dim), torch.full((features_dim,), 2.0))}
    )
    return model.eval()


def direct(model, next_obs):
    with torch.no_grad():
        return torch.sigmoid(model.head(next_obs["features"], next_obs["proprio"]))


def transitions(n=12, features_dim=FEATURES_DIM):
    g = torch.Generator().manual_seed(1)
    obs = lambda: {
        "features": torch.randn(n, features_dim, generator=g),
        "proprio": torch.randn(n, 36, generator=g),
    }
    return TensorDict(
        {**obs(), "next": {**obs(), "reward": torch.full((n, 1), 7.0)}}, batch_size=[n]
    )


def test_on_an_env_the_rollout_reward_is_the_model_of_the_next_observation():
    from srl.envs import make_env

    model = net(features_dim=22)
    env = TransformedEnv(make_env("lift", obs="features", seed=0), RewardRelabel(model))
    td = env.rollout(4)
    assert torch.allclose(td["next", "reward"], direct(model, td["next"]))
    assert torch.equal(td["next", "reward_original"], td["next", "success"].float())  # env's own
    assert "reward_original" in env.observation_spec.keys()
    check_env_specs(env)  # the reset state carries reward_original too
    env.close()


def test_on_sampled_batches_through_append_transform():
    model, data = net(), transitions()
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=5)
    rb.extend(data)
    rb.append_transform(RewardRelabel(model))
    batch = rb.sample()
    assert torch.allclose(batch["next", "reward"], direct(model, batch["next"]))
    assert (batch["next", "reward_original"] == 7.0).all()
    assert (rb.storage.get(slice(None))["next", "reward"] == 7.0).all()  # storage untouched


def test_on_a_dataset_sampler(toy_dir):
    model = net()
    ds = TrajectoryDataset(
        toy_dir, batch_size=16, transform=RewardRelabel(model, original_key=None)
    )
    batch = ds.sample()
    assert torch.allclose(batch["next", "reward"], direct(model, batch["next"]))
    assert "reward_original" not in batch["next"].keys()


def test_whole_storage_in_chunks_matches_row_by_row(toy_dir):
    model = net()
    ds = TrajectoryDataset(toy_dir)
    t = RewardRelabel(model)
    all_rows = t.relabel(ds, batch_size=7)  # 160 rows, 23 chunks
    assert all_rows.shape == (160, 1) and not all_rows.requires_grad
    assert torch.allclose(all_rows, t.relabel(ds, batch_size=4096))
    assert torch.allclose(all_rows, direct(model, ds.storage.get(torch.arange(160))["next"]))
    assert torch.allclose(t.relabel(ds, rows=torch.tensor([5, 3])), all_rows[[5, 3]])
    with pytest.raises(TypeError, match="srl datasets are read-only"):
        t.relabel(ds, write=True)


def test_write_into_a_writable_storage_keeps_the_original():
    model, data = net(), transitions()
    storage = LazyTensorStorage(100)
    rb = TensorDictReplayBuffer(storage=storage)
    rb.extend(data)
    rewards = RewardRelabel(model).relabel(rb, batch_size=5, write=True)
    stored = storage.get(slice(None))
    assert torch.allclose(stored["next", "reward"], rewards)
    assert (stored["next", "reward_original"] == 7.0).all()
    assert torch.allclose(rewards, direct(model, data["next"]))


def test_threshold_gives_zero_one_rewards():
    model, data = net(), transitions()
    soft = RewardRelabel(model).rewards(data)
    hard = RewardRelabel(model, threshold=0.5).rewards(data)
    assert set(hard.unique().tolist()) <= {0.0, 1.0}
    assert torch.equal(hard, (soft >= 0.5).float())
    with pytest.raises(ValueError, match="threshold must lie in"):
        RewardRelabel(model, threshold=1.5)


def test_a_thresholded_relabelling_says_so_in_the_manifest(toy_dir, tmp_path):
    """The relabelled copy's manifest names the threshold beside the caller's note, so a
    dataset of {0, 1} rewards is never taken for R."""
    soft = relabel_dataset(RewardRelabel(net()), toy_dir, tmp_path / "soft", note="tgr")
    hard = relabel_dataset(
        RewardRelabel(net(), threshold=0.5), toy_dir, tmp_path / "hard", note="tgr"
    )
    assert soft.manifest.generator["relabelled"] == "tgr"
    assert hard.manifest.generator["relabelled"] == "tgr [R>=0.5]"
    rewards = lambda ds: ds.storage.get(slice(None)).get(("next", "reward"))
    assert torch.equal(rewards(hard), (rewards(soft) >= 0.5).float())


def test_gt_relabelling_writes_gt_success(toy_dir):
    ds = TrajectoryDataset(toy_dir, with_ground_truth=True)
    rewards = RewardRelabel(GroundTruthReward()).relabel(ds)
    assert torch.equal(rewards, ds.storage.get(slice(None)).get("gt_success").float())
    with pytest.raises(RewardInputError, match=r"reads 'gt_success': bool"):
        RewardRelabel(GroundTruthReward()).relabel(TrajectoryDataset(toy_dir))


@pytest.mark.parametrize("kind", ["net", "mean", "demo_lookup", "ground_truth"])
def test_save_and_load_with_weights_only(tmp_path, kind):
    model = {
        "net": lambda: net(),
        "mean": lambda: MeanReward([net(seed=0), net(seed=1)]),
        "demo_lookup": lambda: DemoLookupReward([2, 5]),
        "ground_truth": lambda: GroundTruthReward(),
    }[kind]()
    data = transitions()
    data["episode"] = torch.arange(12) % 7
    data["gt_success"] = (torch.arange(12) % 3 == 0).reshape(12, 1)
    t = RewardRelabel(model, threshold=0.4)
    t.save(tmp_path / "t.pt")
    raw = torch.load(tmp_path / "t.pt", weights_only=True)  # nothing but tensors and plain types
    assert raw["threshold"] == 0.4 and raw["model"]["kind"] == kind
    loaded = RewardRelabel.load(tmp_path / "t.pt")
    assert loaded.threshold == 0.4
    assert torch.equal(loaded.rewards(data.clone()), t.rewards(data.clone()))
    model.save(tmp_path / "m.pt")
    again = load_reward_model(tmp_path / "m.pt")
    assert torch.equal(
        RewardRelabel(again).rewards(data.clone()), RewardRelabel(model).rewards(data.clone())
    )
    assert RewardRelabel.load(tmp_path / "m.pt", threshold=None).threshold is None
    inner = load_reward_model(tmp_path / "t.pt")  # the model inside a transform's file
    assert torch.equal(
        RewardRelabel(inner).rewards(data.clone()), RewardRelabel(model).rewards(data.clone())
    )


@pytest.mark.parametrize("native", [True, False])
def test_a_bf16_pixel_net_scores_in_fp32_where_bf16_is_not_native(
    tmp_path, monkeypatch, caplog, native
):
    import srl.nets.precision

    torch.manual_seed(0)
    model = MeanReward([NetReward("pixels", channels=4, hidden_dims=[8], precision="bf16")])
    RewardRelabel(model).save(tmp_path / "t.pt")
    monkeypatch.setattr(srl.nets.precision, "native_bf16", lambda device="cpu": native)
    nets = lambda m: [
        x.precision for x in m.modules() if isinstance(getattr(x, "precision", None), str)
    ]
    for loaded in (
        RewardRelabel.load(tmp_path / "t.pt").model,
        load_reward_model(tmp_path / "t.pt"),
    ):
        # the conv trunk, its projection and the proprio MLP in bf16; the head's MLP fp32
        assert nets(loaded) == ["bf16" if native else "fp32"] * 3 + ["fp32"]
        assert loaded.to_dict()["config"] == model.to_dict()["config"]  # trained in bf16
    warned = "trained in bf16; cpu has no native bfloat16" in caplog.text
    assert warned is not native
    assert nets(model) == ["bf16"] * 3 + ["fp32"]  # the model saved is left as it was


def test_wrong_keys_or_shapes_name_the_expected_keys():
    t = RewardRelabel(net())
    data = transitions()
    expected = (
        r"reads \('next', 'features'\): float32 \(\.\.\., 4\); \('next', 'proprio'\): float32"
    )
    with pytest.raises(RewardInputError, match=expected + r".*missing \('next', 'features'\)"):
        t.rewards(data.exclude(("next", "features")))
    with pytest.raises(RewardInputError, match=expected + r".*of shape \(12, 5\)"):
        t.rewards(transitions(features_dim=5))
    bad = data.clone()
    bad["next", "proprio"] = bad["next", "proprio"].double()
    with pytest.raises(RewardInputError, match="dtype torch.float64"):
        t.rewards(bad)
    pixels = RewardRelabel(NetReward("pixels", hidden_dims=[8]))
    with pytest.raises(
        RewardInputError, match=r"\('next', 'pixels_front'\): uint8 \(\.\.\., 64, 64, 3\)"
    ):
        pixels.rewards(data)


def test_the_model_is_never_trained():
    model = net()
    t = RewardRelabel(model)
    r = t.rewards(transitions())
    assert not r.requires_grad and not any(p.requires_grad for p in t.model.parameters())
    assert not t.model.training


def test_bulk_scoring_chunks_by_the_model(monkeypatch):
    """A pixel head on a CPU scores many rows in PIXEL_CPU_CHUNK-row chunks (its conv maps
    near a last-level cache), a features head and what else reads few bytes a row in
    4096; a mean of models in its members' smallest; a given batch_size wins."""
    from srl.rewards import MeanReward
    from srl.rewards.models import PIXEL_CPU_CHUNK

    pixels, features = NetReward("pixels", hidden_dims=[8]), NetReward("features", features_dim=3)
    assert (pixels.chunk_rows(), features.chunk_rows()) == (PIXEL_CPU_CHUNK, 4096)
    assert MeanReward([features, pixels]).chunk_rows() == PIXEL_CPU_CHUNK
    n = 300
    td = TensorDict(
        {"next": {"features": torch.randn(n, 3), "proprio": torch.randn(n, 36)}}, batch_size=[n]
    )
    transform, seen = RewardRelabel(MeanReward([features])), []
    real = transform.rewards
    monkeypatch.setattr(transform, "rewards", lambda batch: seen.append(len(batch)) or real(batch))
    storage = LazyTensorStorage(n)
    storage.set(torch.arange(n), td)
    whole = transform.relabel(storage)
    assert seen == [n]
    seen.clear()
    monkeypatch.setattr(features, "chunk_rows", lambda: 128)
    assert torch.equal(transform.relabel(storage), whole) and seen == [128, 128, 44]
    seen.clear()
    transform.relabel(storage, batch_size=100)
    assert seen == [100, 100, 100]
