"""Cached frozen-encoder embeddings: equal to the encoder's output, on the dataset and on the
env alike; reused; a stale, damaged or foreign cache and a pickled encoder file refused;
and an ``obs.policy=embedding`` srl-train run."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from torchrl.envs import TransformedEnv

from srl.config import validate
from srl.data import ShardWriter, TrajectoryDataset, episode_record
from srl.data.embeddings import (
    EMBEDDINGS_MANIFEST,
    EmbeddedDataset,
    EmbeddingCacheError,
    cache_dir,
    module_hash,
    open_embeddings,
    write_embeddings,
)
from srl.data.schema import observation_keys
from srl.envs import PIXEL_EMBEDDING_KEY, PIXEL_KEYS, ExpertPolicy, FrozenEmbedding, make_env
from srl.jobs import embeddings as jobs_embeddings
from srl.jobs.embeddings import embedding_cache, frozen_encoder
from srl.jobs.evaluate import evaluate_run
from srl.jobs.train import run_train
from srl.rewards import RewardRelabel
from srl.rewards.models import MeanReward, NetReward
from tests.data.faults import Payload, flip_bit

CONF = Path(__file__).resolve().parents[2] / "srl" / "conf"
LENGTHS = (6, 9, 5)
HEAD = {"channels": 4, "feature_dim": 6, "hidden_dims": [8]}


@pytest.fixture(scope="module")
def pixel_dir(tmp_path_factory):
    """Three short lift episodes with both cameras, relabelled with a stand-in reward."""
    dest = tmp_path_factory.mktemp("ds") / "data" / "lift-pixels"
    env = make_env("lift", obs="pixels", seed=0, expert=True)
    writer = ShardWriter(dest, shard_steps=40)
    for index, length in enumerate(LENGTHS):
        env.tracker.max_steps = length
        record = episode_record(env.rollout(400, ExpertPolicy(env.action_spec, noise=0.2)),
                                observation_keys("pixels"))  # fmt: skip
        steps = record["steps"]
        steps.set(("next", "reward"), (steps.get("step_count").float() / length)[:, None])
        writer.add(index, record)
    writer.finalise(task="lift", obs="pixels", generator={"test": True})
    env.close()
    return dest


def save_reward_model(path: Path, model) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    RewardRelabel(model).save(path / "reward_model.pt")
    return path / "reward_model.pt"


@pytest.fixture(scope="module")
def reward_file(tmp_path_factory):
    torch.manual_seed(0)
    return save_reward_model(tmp_path_factory.mktemp("reward"), NetReward("pixels", **HEAD))


@pytest.fixture
def data_copy(tmp_path, pixel_dir):
    """A copy of the dataset, so that each test's cache starts absent."""
    dest = tmp_path / "data" / "lift-pixels"
    shutil.copytree(pixel_dir, dest)
    return dest


def encode_all(encoder, td):
    return encoder(*(td.get(key) for key in PIXEL_KEYS))


def test_cached_embeddings_are_the_encoders_output_for_s_and_s_next(data_copy, reward_file):
    cache, encoder_hash = embedding_cache(data_copy, reward_file)
    assert cache == data_copy.parent / "embeddings" / f"lift-pixels-{encoder_hash[:12]}"
    encoder = frozen_encoder(reward_file)
    assert encoder_hash == module_hash(encoder)
    plain = TrajectoryDataset(data_copy)
    embedded = EmbeddedDataset(data_copy, cache, encoder_hash=encoder_hash)
    rows = torch.arange(len(plain))
    want, got = plain.storage.get(rows), embedded.storage.get(rows)
    torch.testing.assert_close(got.get(PIXEL_EMBEDDING_KEY), encode_all(encoder, want))
    # s' crosses into the next row, and after an episode's last step into its final row
    torch.testing.assert_close(
        got.get(("next", PIXEL_EMBEDDING_KEY)), encode_all(encoder, want.get("next"))
    )
    assert got.get(PIXEL_EMBEDDING_KEY).shape == (sum(LENGTHS), encoder.out_dim) == (20, 6)
    # the batches carry no cameras: sampling costs what a features dataset's does
    batch = embedded.sample(4)
    assert not set(PIXEL_KEYS) & set(batch.keys()) and PIXEL_EMBEDDING_KEY in batch["next"]
    assert torch.equal(got.get("proprio"), want.get("proprio"))


def test_the_env_transform_writes_the_cached_embedding_of_the_same_image(data_copy, reward_file):
    cache, encoder_hash = embedding_cache(data_copy, reward_file)
    encoder = frozen_encoder(reward_file)
    row = TrajectoryDataset(data_copy).storage.get(slice(None))[7]  # one unbatched observation
    env_side = FrozenEmbedding(encoder)(row.select(*PIXEL_KEYS).clone())
    cached = EmbeddedDataset(data_copy, cache, encoder_hash=encoder_hash).storage.get([7])
    torch.testing.assert_close(
        env_side.get(PIXEL_EMBEDDING_KEY), cached.get(PIXEL_EMBEDDING_KEY)[0]
    )
    base = make_env("lift", obs="pixels", seed=0, max_steps=3)
    env = TransformedEnv(base, FrozenEmbedding(encoder))
    assert env.observation_spec[PIXEL_EMBEDDING_KEY].shape == (encoder.out_dim,)
    rollout = env.rollout(3)
    env.close()
    torch.testing.assert_close(
        rollout.get(("next", PIXEL_EMBEDDING_KEY)), encode_all(encoder, rollout.get("next"))
    )


def test_two_reward_nets_give_their_features_side_by_side(tmp_path, data_copy):
    """TGR-i's final model, the mean of two nets: both trunks' features, concatenated."""
    torch.manual_seed(1)
    members = [NetReward("pixels", **HEAD), NetReward("pixels", **HEAD)]
    path = save_reward_model(tmp_path / "tgr_i", MeanReward(members))
    encoder = frozen_encoder(path.parent)  # the run's folder names its reward_model.pt
    assert encoder.out_dim == 12
    frames = TrajectoryDataset(data_copy).storage.get(torch.arange(3))
    images = [frames.get(key) for key in PIXEL_KEYS]
    members = [frozen_encoder(save_reward_model(tmp_path / f"m{i}", m)) for i, m in
               enumerate(members)]  # fmt: skip
    torch.testing.assert_close(encoder(*images), torch.cat([m(*images) for m in members], -1))


def test_the_second_call_reuses_the_cache(data_copy, reward_file, monkeypatch, caplog):
    cache, _ = embedding_cache(data_copy, reward_file)
    stamp = (cache / EMBEDDINGS_MANIFEST).stat().st_mtime_ns

    def recompute(*args, **kwargs):
        raise AssertionError("the cache was computed again")

    monkeypatch.setattr(jobs_embeddings, "write_embeddings", recompute)
    with caplog.at_level(logging.INFO, logger="srl.jobs.embeddings"):
        assert embedding_cache(data_copy, reward_file)[0] == cache
    assert "reusing" in caplog.text
    assert (cache / EMBEDDINGS_MANIFEST).stat().st_mtime_ns == stamp


def edit_manifest(cache: Path, **changes) -> None:
    path = cache / EMBEDDINGS_MANIFEST
    path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))


def test_a_cache_of_another_dataset_or_encoder_is_refused_naming_the_file(data_copy, reward_file):
    cache, encoder_hash = embedding_cache(data_copy, reward_file)
    dataset = TrajectoryDataset(data_copy)
    manifest = str(cache / EMBEDDINGS_MANIFEST)
    with pytest.raises(EmbeddingCacheError, match="made with another encoder") as error:
        open_embeddings(cache, dataset, encoder_hash="f" * 64)
    assert manifest in str(error.value) and "compute it again" in str(error.value)
    edit_manifest(cache, dataset_hash="0" * 64)  # as if the dataset were regenerated since
    with pytest.raises(EmbeddingCacheError, match="made from another dataset") as error:
        embedding_cache(data_copy, reward_file)
    assert manifest in str(error.value) and f"delete {cache}" in str(error.value)
    assert "srl-train computes a missing cache" in str(error.value)


@pytest.mark.parametrize("damage", ["flip", "truncate", "manifest", "rows"])
def test_a_damaged_cache_is_refused_naming_the_file(data_copy, reward_file, damage):
    cache, encoder_hash = embedding_cache(data_copy, reward_file)
    steps = cache / "steps" / f"{PIXEL_EMBEDDING_KEY}.memmap"
    if damage == "flip":
        flip_bit(steps, offset=10)
        named, match = steps, "sha256 differs"
    elif damage == "truncate":
        steps.write_bytes(steps.read_bytes()[:-4])
        named, match = steps, "truncated"
    elif damage == "manifest":
        (cache / EMBEDDINGS_MANIFEST).write_text("{not json")
        named, match = cache / EMBEDDINGS_MANIFEST, "unreadable"
    else:
        edit_manifest(cache, rows={"steps": 3, "final": 3})
        named, match = cache / EMBEDDINGS_MANIFEST, "rows"
    with pytest.raises(EmbeddingCacheError, match=match) as error:
        EmbeddedDataset(data_copy, cache, encoder_hash=encoder_hash)
    assert str(named) in str(error.value) and "compute it again" in str(error.value)


def test_a_folder_that_is_no_cache_is_never_overwritten(data_copy, reward_file):
    encoder = frozen_encoder(reward_file)
    dest = cache_dir(data_copy, module_hash(encoder))
    dest.mkdir(parents=True)
    (dest / "notes.txt").write_text("mine")
    with pytest.raises(EmbeddingCacheError, match="is not an embedding cache"):
        write_embeddings(TrajectoryDataset(data_copy), encoder, dest)
    assert (dest / "notes.txt").read_text() == "mine"
    features_only = TrajectoryDataset(data_copy)
    features_only.manifest.keys["steps"].pop(PIXEL_KEYS[0])
    with pytest.raises(EmbeddingCacheError, match="obs=pixels or obs=both"):
        write_embeddings(features_only, encoder, dest.parent / "other")


def test_an_encoder_file_with_a_pickle_payload_is_refused(tmp_path):
    marker = tmp_path / "ran"
    path = tmp_path / "reward_model.pt"
    torch.save({"format": "srl.reward_relabel/1", "model": Payload(marker)}, path)
    with pytest.raises(ValueError, match=r"weights_only=True") as error:
        frozen_encoder(path)
    assert str(path) in str(error.value) and not marker.exists()


def test_a_reward_model_without_a_pixel_encoder_is_refused(tmp_path):
    path = save_reward_model(tmp_path, NetReward("features", features_dim=4))
    with pytest.raises(ValueError, match="has no pixel encoder"):
        frozen_encoder(path)
    with pytest.raises(FileNotFoundError, match="no such file"):
        frozen_encoder(tmp_path / "missing")


def make_cfg(dataset: Path, *overrides: str):
    base = [
        "task=lift", "obs=embedding", "scale=tiny", f"train.dataset={dataset}",
        "train.steps=4", "train.batch=8", "train.checkpoint_every=4", "train.eval_every=4",
        "train.eval_episodes=1", "train.progress=false", "train.logger=none",
        "task.max_steps=4", "agent.model.hidden_dims=[8,8]",
    ]  # fmt: skip
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=[*base, *overrides])


def test_obs_embedding_needs_an_encoder_and_pixels():
    with pytest.raises(ValueError, match="obs.policy='embedding' needs obs.encoder"):
        validate(make_cfg(Path("x")))
    with pytest.raises(ValueError, match=r"needs the env to emit it \(pixels\)"):
        validate(make_cfg(Path("x"), "obs.encoder=r.pt", "obs.env=features", "obs.reward=features"))


def test_srl_train_reads_the_embedding_and_srl_eval_acts_from_it(tmp_path, data_copy, reward_file):
    """One srl-train command from a pixel dataset and a reward run: the cache is computed,
    the agent's encoder reads (pixel_embedding, proprio), and srl-eval acts in the env."""
    run = tmp_path / "run"
    run.mkdir()
    summary = run_train(make_cfg(data_copy, f"obs.encoder={reward_file}"), run)
    assert summary["steps"] == 4 and len(summary["evaluations"]) == 1
    (cache,) = (data_copy.parent / "embeddings").iterdir()
    manifest = json.loads((cache / EMBEDDINGS_MANIFEST).read_text())
    assert summary["encoder"] == str(reward_file)  # which encoder the policy read
    assert summary["encoder_hash"] == manifest["encoder_hash"]
    assert summary["dataset_hash"] == manifest["dataset_hash"]
    state = torch.load(run / "final.pt", weights_only=True)
    loc = next(v for k, v in state.items() if k.endswith("loc"))
    assert loc.shape == (6 + 36,)  # the embedding, then proprio: no conv weights trained
    assert not any("trunk" in k for k in state)
    result = evaluate_run(run, episodes=1)
    assert result["episodes"] == 1 and Path(result["output"]).is_file()


def test_the_cache_holds_no_pixels_and_a_features_row_costs_what_it_did(data_copy, reward_file):
    cache, encoder_hash = embedding_cache(data_copy, reward_file)
    files = sorted(p.relative_to(cache).as_posix() for p in cache.rglob("*") if p.is_file())
    assert files == [EMBEDDINGS_MANIFEST, f"final/{PIXEL_EMBEDDING_KEY}.memmap",
                     f"steps/{PIXEL_EMBEDDING_KEY}.memmap"]  # fmt: skip
    manifest = json.loads((cache / EMBEDDINGS_MANIFEST).read_text())
    dataset = TrajectoryDataset(data_copy)
    assert manifest["dataset_hash"] == dataset.manifest.content_hash
    assert manifest["encoder_hash"] == encoder_hash and manifest["embedding_dim"] == 6
    assert manifest["rows"] == {"steps": sum(LENGTHS), "final": len(LENGTHS)}
    # the dataset's own folder is untouched
    assert sorted(p.name for p in data_copy.iterdir()) == ["episodes", "final", "manifest.json",
                                                          "steps"]  # fmt: skip


def test_a_tensordict_without_cameras_is_named(reward_file):
    with pytest.raises(KeyError, match="pixels_front"):
        FrozenEmbedding(frozen_encoder(reward_file))(TensorDict(proprio=torch.zeros(2, 36)))
