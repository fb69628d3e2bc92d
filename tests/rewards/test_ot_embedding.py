"""OT labelling on a frozen pixel encoder's embeddings (``reward.ot_input=embedding``): what
it compares, srl-reward's and the pipeline reward stage's runs and keys, and bad input."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
import torch.nn.functional as F
from hydra import compose, initialize_config_dir
from torch import nn

from srl.config import validate
from srl.data import ShardWriter, TrajectoryDataset
from srl.data.annotate import annotate
from srl.data.embeddings import EmbeddedDataset, cache_dir, module_hash, write_embeddings
from srl.envs import PIXEL_KEYS
from srl.jobs.embeddings import embedding_cache, frozen_encoder
from srl.jobs.reward import REWARD_RECORD, RewardRunError, run_reward
from srl.pipeline.stages import Job, MethodRun, RewardStage, TrainStage
from srl.rewards import METHODS, RewardConfig, RewardRelabel, make_reward_method
from srl.rewards.models import NetReward
from srl.rewards.ot import ot_rows
from tests.data.test_embeddings import HEAD, save_reward_model
from tests.rewards.toy import toy_episode

CONF = Path(__file__).resolve().parents[2] / "conf"
#: 8 successes and 8 failures as the toy's, then COPY: a failure whose cameras are
#: demonstration COPIED's, step for step, and whose features are its own.
EPISODES = [(8, 5), (12, 9)] * 4 + [(10, None)] * 8
COPY, COPIED = len(EPISODES), 0
#: V = episode 3 (a success), D_E = the other 7 successes, D_U = the failures and COPY.
SEED, VALIDATION = 0, 1 / 17
RUN = "reward=ot,supervision=episode,budget=1"


def noise_episode(index: int, length: int, success_from: int | None) -> dict:
    """A toy episode whose cameras are noise of its own and whose proprio is constant (0
    once standardised: OT then compares the embedding, or the features, alone)."""
    record = toy_episode(length, success_from, seed=index, pixels=True)
    generator = torch.Generator().manual_seed(1000 + index)
    for part in ("steps", "final"):
        record[part].get("proprio").zero_()
        for key in PIXEL_KEYS:
            shape = record[part].get(key).shape
            record[part].set(key, torch.randint(0, 256, shape, dtype=torch.uint8,
                                                generator=generator))  # fmt: skip
    return record


def write_dataset(dest: Path, *, with_features: bool = True) -> Path:
    records = [noise_episode(i, length, s) for i, (length, s) in enumerate(EPISODES)]
    copy = noise_episode(COPY, EPISODES[COPIED][0], None)
    for part in ("steps", "final"):
        for key in PIXEL_KEYS:
            copy[part].set(key, records[COPIED][part].get(key).clone())
    writer = ShardWriter(dest, shard_steps=10_000)
    for index, record in enumerate([*records, copy]):
        if not with_features:
            record = {k: v.exclude("features") for k, v in record.items()}
        writer.add(index, record)
    writer.finalise(task="lift", obs="both" if with_features else "pixels",
                    generator={"toy": True})  # fmt: skip
    return dest


@pytest.fixture(scope="module")
def pix_dir(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("ot") / "data" / "pix")


@pytest.fixture
def pix_copy(tmp_path, pix_dir):
    """A copy of the dataset, so that each run's embedding cache starts absent."""
    return Path(shutil.copytree(pix_dir, tmp_path / "data" / "pix"))


@pytest.fixture(scope="module")
def encoders(tmp_path_factory):
    """Two srl-reward runs' reward_model.pt on pixels, of different weights."""
    root = tmp_path_factory.mktemp("encoders")
    files = []
    for seed in (0, 1):
        torch.manual_seed(seed)
        files.append(save_reward_model(root / str(seed), NetReward("pixels", **HEAD)))
    return files


class Pooled(nn.Module):
    """A stand-in frozen encoder: each camera average-pooled to 4x4, ``(batch, 96)``."""

    def forward(self, *images):
        pooled = [F.adaptive_avg_pool2d(i.permute(0, 3, 1, 2).float(), 4) for i in images]
        return torch.cat([p.flatten(1) for p in pooled], dim=-1)  # (b, 2 * 3 * 16)


def toy_annotations(dataset):
    return annotate(dataset, supervision="episode", probability=1.0, reward_fraction=1.0,
                    validation_fraction=VALIDATION, seed=SEED)  # fmt: skip


@pytest.fixture(scope="module")
def embedded(pix_dir):
    """The annotations on the dataset, and the same on it opened with Pooled's embeddings."""
    plain = toy_annotations(pix_dir)
    dest = write_embeddings(plain.dataset, Pooled(), pix_dir.parent / "pooled")
    dataset = EmbeddedDataset(pix_dir, dest, encoder_hash=module_hash(Pooled()))
    return plain, dataclasses.replace(plain, dataset=dataset)


def episode_means(model, dataset) -> list[float]:
    starts = dataset.episodes.get("start").reshape(-1).tolist()
    lengths = dataset.episodes.get("length").reshape(-1).tolist()
    return [float(model.values[s : s + n].mean()) for s, n in zip(starts, lengths)]


def fit(annotations, ot_input: str):
    config = RewardConfig(method="ot", ot_input=ot_input)
    return make_reward_method(config, progress=False, seed=1).fit(annotations)


def test_the_copy_of_a_demonstrations_cameras_gets_the_top_reward_on_embeddings_only(embedded):
    plain, on_embeddings = embedded
    assert COPY in plain.unlabelled.tolist() and COPIED in plain.demos.tolist()
    # (pixel_embedding, proprio), as the embedding policy reads them
    assert ot_rows(on_embeddings.dataset, "embedding").shape == (len(plain.dataset), 96 + 36)
    means = episode_means(fit(on_embeddings, "embedding"), plain.dataset)
    assert means[COPY] > 0.95 and max(means[:COPY]) < 0.5
    # on features the copy is a failure like the others: nothing tells it apart
    on_features = episode_means(fit(on_embeddings, "features"), plain.dataset)
    assert on_features[COPY] < 0.5 and on_features[COPY] < max(on_features[:COPY])


def test_ot_on_embeddings_refuses_a_dataset_opened_without_them(embedded):
    plain, _ = embedded
    with pytest.raises(ValueError, match="opened without a frozen encoder's embeddings.*"
                       "obs.encoder.*EmbeddedDataset"):  # fmt: skip
        fit(plain, "embedding")


def test_ot_on_features_refuses_a_dataset_without_features(tmp_path):
    dataset = TrajectoryDataset(write_dataset(tmp_path / "pix", with_features=False))
    with pytest.raises(ValueError, match=r"has no features \(it was generated with obs=pixels\)"
                       ".*reward.ot_input=embedding with obs.encoder"):  # fmt: skip
        ot_rows(dataset, "features")


def test_no_demonstration_and_a_lone_one_are_still_refused_on_embeddings(embedded):
    _, on_embeddings = embedded
    with pytest.raises(ValueError, match="D_E is empty"):
        fit(dataclasses.replace(on_embeddings, demos=torch.zeros(0, dtype=torch.long)), "embedding")
    with pytest.raises(ValueError, match="episode 0 is the only demonstration"):
        fit(dataclasses.replace(on_embeddings, demos=torch.tensor([0])), "embedding")


def make_cfg(dataset: Path, *extra: str, obs: str = "pixels"):
    args = [
        "task=lift", f"obs={obs}", "scale=tiny", "reward=ot", "supervision=episode",
        f"seed={SEED}", f"data.root={dataset.parent}", f"data.name={dataset.name}",
        "supervision.probability=1.0", "supervision.reward_fraction=1.0",
        f"supervision.validation_fraction={VALIDATION}", "reward.progress=false", *extra,
    ]  # fmt: skip
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=args)


def test_srl_reward_on_embeddings_caches_them_and_writes_a_model_that_relabels(
    pix_copy, encoders, tmp_path
):
    encoder, other = encoders
    cfg = make_cfg(pix_copy, "reward.ot_input=embedding", f"obs.encoder={encoder}")
    metrics = run_reward(cfg, tmp_path / "run")
    out = tmp_path / "run" / RUN
    encoder_hash = module_hash(frozen_encoder(encoder))
    assert metrics["encoder"] == str(encoder) and metrics["encoder_hash"] == encoder_hash
    assert (cache_dir(pix_copy, encoder_hash) / "embeddings.json").is_file()
    record = json.loads((out / REWARD_RECORD).read_text())
    assert record["encoder_hash"] == encoder_hash and record["reward"]["ot_input"] == "embedding"
    # the table is OT's on this encoder's embeddings, not on the features
    model = RewardRelabel.load(out / "reward_model.pt").model
    plain = toy_annotations(pix_copy)
    cache, _ = embedding_cache(plain.dataset, encoder)
    on_embeddings = dataclasses.replace(
        plain, dataset=EmbeddedDataset(pix_copy, cache, encoder_hash=encoder_hash)
    )
    assert torch.allclose(model.values, fit(on_embeddings, "embedding").values)
    assert not torch.allclose(model.values, fit(plain, "features").values)
    means = episode_means(model, plain.dataset)
    assert means.index(max(means)) == COPY
    # the relabelled copy (of the dataset with its cameras) holds the table
    relabelled = TrajectoryDataset(out / "relabelled", verify_hash=True)
    rewards = relabelled.storage.get(slice(None)).get(("next", "reward")).reshape(-1)
    assert torch.allclose(rewards, model.values)
    # another encoder is another run: refused in this folder, before any compute
    again = make_cfg(pix_copy, "reward.ot_input=embedding", f"obs.encoder={other}")
    with pytest.raises(RewardRunError, match="encoder_hash"):
        run_reward(again, tmp_path / "run")
    assert not cache_dir(pix_copy, module_hash(frozen_encoder(other))).exists()


def test_the_pipelines_reward_stage_fits_ot_on_the_embeddings(pix_copy, encoders, tmp_path):
    encoder = encoders[0]
    cfg = make_cfg(pix_copy, "reward.ot_input=embedding", f"obs.encoder={encoder}")
    run = MethodRun("ot", cfg, tmp_path / "ot", Job(cfg, tmp_path, pix_copy))
    (tmp_path / "ot" / "annotate").mkdir(parents=True)
    toy_annotations(pix_copy).save(tmp_path / "ot" / "annotate" / "annotations.json")
    RewardStage().run(run)
    model = RewardRelabel.load(RewardStage.reward_dir(run) / "reward_model.pt").model
    means = episode_means(model, TrajectoryDataset(pix_copy))
    assert means.index(max(means)) == COPY
    assert cache_dir(pix_copy, module_hash(frozen_encoder(encoder))).is_dir()


def test_the_reward_stage_keys_on_the_encoder_and_other_keys_stay(encoders):
    def key(*extra):
        return RewardStage().config(SimpleNamespace(cfg=make_cfg(Path("data/x"), *extra)))

    features = key()
    assert "ot_input" not in features["reward"] and "encoder_hash" not in features
    first, second = (key("reward.ot_input=embedding", f"obs.encoder={e}") for e in encoders)
    assert first["reward"]["ot_input"] == "embedding"
    assert first["encoder_hash"] == module_hash(frozen_encoder(encoders[0]))
    assert first["encoder_hash"] != second["encoder_hash"]
    # every method's record (and stage key) is what it was before ot_input existed
    for method in METHODS:
        config = RewardConfig(method=method, t0=3)
        record = config.record()
        assert record == {k: v for k, v in dataclasses.asdict(config).items() if k != "ot_input"}


def test_ot_input_embedding_without_an_encoder_or_cameras_is_refused(toy_dir, encoders, tmp_path):
    with pytest.raises(ValueError, match="reward.ot_input=embedding needs obs.encoder"):
        validate(make_cfg(Path("data/x"), "reward.ot_input=embedding"))
    with pytest.raises(ValueError, match="reward.ot_input='pixels' is not allowed"):
        RewardConfig(method="ot", ot_input="pixels")
    cfg = make_cfg(toy_dir, "reward.ot_input=embedding", f"obs.encoder={encoders[0]}",
                   obs="features")  # fmt: skip
    with pytest.raises(ValueError, match=r"stores no pixels_front, pixels_hand \(it was generated "
                       r"with obs=features\).*reward.ot_input=features"):  # fmt: skip
        run_reward(cfg, tmp_path)
    assert not (tmp_path / RUN).exists()  # refused before annotating


def test_the_train_stage_keys_an_embedding_policy_on_its_encoder(encoders):
    """Another encoder trains another policy; the other inputs' keys stay as they were."""

    def key(obs, *extra):
        cfg = make_cfg(Path("data/x"), *extra, obs=obs)
        return TrainStage().config(SimpleNamespace(cfg=cfg, method="gt"))

    assert "encoder_hash" not in key("both")
    first, second = (key("embedding", f"obs.encoder={e}") for e in encoders)
    assert first["encoder_hash"] == module_hash(frozen_encoder(encoders[0]))
    assert first["encoder_hash"] != second["encoder_hash"]
    assert {k: v for k, v in first.items() if k != "encoder_hash"} == {
        k: v for k, v in second.items() if k != "encoder_hash"
    }
