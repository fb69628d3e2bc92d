"""TrajectoryDataset: sampling correctness, episodes, splits, and every validation error."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch
from torchrl.data.replay_buffers import SliceSampler

from srl.data import DatasetError, ShardWriter, TrajectoryDataset
from srl.data.schema import MANIFEST, SCHEMA_VERSION
from tests.data.conftest import LENGTHS


@pytest.fixture
def copy(dataset_dir, tmp_path):
    target = tmp_path / "copy"
    shutil.copytree(dataset_dir, target)
    return target


def test_manifest_counts_and_episode_order(dataset_dir):
    ds = TrajectoryDataset(dataset_dir, verify_hash=True)
    assert ds.manifest.episodes == 5 and ds.manifest.steps == sum(LENGTHS) == len(ds)
    assert ds.manifest.schema_version == SCHEMA_VERSION
    assert ds.episodes.get("generator_index").tolist() == [0, 1, 2, 3, 4]
    assert ds.episodes.get("length").tolist() == list(LENGTHS)


def test_next_observation_is_the_following_step_and_never_crosses_episodes(dataset_dir):
    ds = TrajectoryDataset(dataset_dir, batch_size=64)
    steps = ds._storage._storage
    for _ in range(5):
        batch = ds.sample()
        rows = batch.get("index")
        for key in ("pixels_front", "pixels_hand", "proprio", "features"):
            inner = ~batch.get(("next", "done")).reshape(-1)
            assert torch.equal(batch.get(("next", key))[inner], steps.get(key)[rows[inner] + 1])
    for episode in range(5):
        ep = ds.episode(episode)
        assert (ep.get("episode") == episode).all()
        assert torch.equal(ep.get("step_count"), torch.arange(LENGTHS[episode]))
        assert torch.equal(ep.get(("next", "proprio"))[:-1], ep.get("proprio")[1:])
        assert ep.get(("next", "done"))[-1] and not ep.get(("next", "done"))[:-1].any()
        # The last step's next observation is the stored final one, not the next episode's.
        assert torch.equal(
            ep.get(("next", "pixels_hand"))[-1], ds._storage.final.get("pixels_hand")[episode]
        )


def test_an_episode_cut_short_without_done_still_ends_at_its_last_step(tmp_path):
    """Episodes end where the episode ids say, not where a done flag is: an episode logged
    without one at its end (a rollout cut by its step budget) gives its own final
    observation, never the next episode's first."""
    from srl.data import episode_record
    from srl.data.schema import observation_keys
    from srl.envs import ExpertPolicy, make_env

    env = make_env("lift", obs="features", seed=0, expert=True)
    policy = ExpertPolicy(env.action_spec, noise=0.2)
    writer = ShardWriter(tmp_path / "ds", shard_steps=60)
    for index in range(2):
        record = episode_record(env.rollout(6, policy), observation_keys("features"))
        assert not record["steps"].get(("next", "done")).any()
        writer.add(index, record)
    writer.finalise(task="lift", obs="features", generator={"test": True})
    env.close()
    ds = TrajectoryDataset(tmp_path / "ds")
    last = ds.storage.get(torch.tensor([5]))  # episode 0's last step
    assert torch.equal(last.get(("next", "features"))[0], ds.storage.final.get("features")[0])
    assert not torch.equal(last.get(("next", "features"))[0], ds.storage.get(torch.tensor([6])).get("features")[0])


def test_pixels_are_stored_once(dataset_dir):
    names = {p.name for p in (dataset_dir / "steps" / "next").iterdir()}
    assert not {"pixels_front.memmap", "pixels_hand.memmap", "proprio.memmap"} & names


def test_ground_truth_is_hidden_unless_asked_for(dataset_dir):
    assert "gt_success" not in TrajectoryDataset(dataset_dir, batch_size=4).sample().keys()
    assert "gt_solved" not in TrajectoryDataset(dataset_dir).episodes.keys()
    batch = TrajectoryDataset(dataset_dir, batch_size=4, with_ground_truth=True).sample()
    assert batch.get("gt_success").dtype == torch.bool
    # The stored reward is a placeholder until relabelled.
    assert (batch.get(("next", "reward")) == 0).all()


def test_split_and_subset_sampler_keep_to_their_episodes(dataset_dir):
    ds = TrajectoryDataset(dataset_dir)
    a, b = ds.split(0.4, seed=1)
    assert len(a) == 2 and len(b) == 3 and not set(a.tolist()) & set(b.tolist())
    sub = TrajectoryDataset(dataset_dir, batch_size=256, sampler=ds.subset_sampler(a, seed=0))
    assert set(sub.sample().get("episode").tolist()) <= set(a.tolist())


def test_slices_come_from_one_episode_each(dataset_dir):
    ds = TrajectoryDataset(
        dataset_dir, batch_size=40, sampler=SliceSampler(slice_len=10, traj_key="episode")
    )
    batch = ds.sample().reshape(4, 10)
    assert (batch.get("episode") == batch.get("episode")[:, :1]).all()
    assert (batch.get("step_count").diff(dim=1) == 1).all()


def test_returns_to_go_sum_discounted_rewards_within_each_episode(dataset_dir):
    ds = TrajectoryDataset(dataset_dir)
    steps = ds._steps.clone()  # in RAM: give rows known rewards
    reward = torch.arange(len(ds), dtype=torch.float32).remainder(3).unsqueeze(-1)
    steps.set(("next", "reward"), reward)
    ds._steps = steps
    gamma = 0.9
    out = ds.returns_to_go(gamma)
    assert out.shape == (len(ds),)
    r = reward.reshape(-1).tolist()
    for start, length in zip(ds.episodes["start"].tolist(), ds.episodes["length"].tolist()):
        end = start + length
        for t in (start, start + 1, end - 1):
            expected = sum(gamma ** (k - t) * r[k] for k in range(t, end))
            assert out[t].item() == pytest.approx(expected, rel=1e-5)
    with pytest.raises(DatasetError, match="no 'missing'"):
        ds.returns_to_go(gamma, reward_key="missing")


def test_interrupted_generation_is_not_a_dataset(tmp_path):
    writer = ShardWriter(tmp_path / "half")
    writer.flush()
    with pytest.raises(DatasetError, match="never finalised.*run the same srl-generate"):
        TrajectoryDataset(tmp_path / "half")
    with pytest.raises(DatasetError, match="no such dataset"):
        TrajectoryDataset(tmp_path / "nothing")


def test_incomplete_shard_is_dropped_on_resume(tmp_path, dataset_dir):
    writer = ShardWriter(tmp_path / "ds")
    (writer.partial / "shard_00000" / "steps").mkdir(parents=True)  # killed mid-write
    assert (
        ShardWriter(tmp_path / "ds").shards() == []
        and not (writer.partial / "shard_00000").exists()
    )


def test_schema_version_mismatch(copy):
    manifest = json.loads((copy / MANIFEST).read_text())
    manifest["schema_version"] = SCHEMA_VERSION + 1
    (copy / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(
        DatasetError,
        match=f"schema version {SCHEMA_VERSION + 1}, but this srl reads version {SCHEMA_VERSION}",
    ):
        TrajectoryDataset(copy)


def test_missing_key(copy):
    (copy / "steps" / "proprio.memmap").unlink()
    with pytest.raises(DatasetError, match=r"proprio.memmap: missing file for key 'proprio'"):
        TrajectoryDataset(copy)


def test_truncated_file(copy):
    path = copy / "steps" / "pixels_front.memmap"
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size // 2)
    with pytest.raises(DatasetError, match=r"pixels_front.memmap: truncated"):
        TrajectoryDataset(copy)


def _edit_manifest(copy, part, key, **spec):
    manifest = json.loads((copy / MANIFEST).read_text())
    manifest["keys"][part][key].update(spec)
    (copy / MANIFEST).write_text(json.dumps(manifest))


def test_wrong_dtype(copy):
    _edit_manifest(copy, "steps", "action", dtype="float64")
    with pytest.raises(DatasetError, match=r"key 'action' of steps/ is float64, but .* float32"):
        TrajectoryDataset(copy)
    _edit_manifest(copy, "steps", "action", dtype="complex32")
    with pytest.raises(DatasetError, match="key 'action' of steps/ has the unknown dtype"):
        TrajectoryDataset(copy)


def test_wrong_shape(copy):
    _edit_manifest(copy, "steps", "features", shape=[21])
    with pytest.raises(
        DatasetError, match=r"features.memmap: \d+ bytes more than .* rows of float32 \[21\]"
    ):
        TrajectoryDataset(copy)


def _poke(copy, name, dtype, shape, row, value):
    data = np.memmap(copy / "steps" / name, dtype=dtype, mode="r+", shape=shape)
    data[row] = value
    data.flush()
    del data


def test_nan_in_observations(copy):
    rows = TrajectoryDataset(copy).manifest.steps
    _poke(copy, "proprio.memmap", np.float32, (rows, 36), (7, 3), float("nan"))
    with pytest.raises(
        DatasetError, match=r"proprio.memmap: non-finite value in 'proprio' at row 7"
    ):
        TrajectoryDataset(copy, verify=False)


def test_content_change_is_caught_by_the_checksums_and_the_hash(copy):
    rows = TrajectoryDataset(copy).manifest.steps
    _poke(copy, "pixels_hand.memmap", np.uint8, (rows, 64, 64, 3), 3, 1)
    TrajectoryDataset(copy, verify=False)  # the cheap checks alone do not read every byte
    with pytest.raises(DatasetError, match="pixels_hand.memmap: its sha256 differs"):
        TrajectoryDataset(copy)
    with pytest.raises(DatasetError, match="content hash differs"):
        TrajectoryDataset(copy, verify=False, verify_hash=True)
