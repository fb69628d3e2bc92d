"""srl-encoder: trains on a dataset's frames, resumes to the same weights, reuses a finished
run, refuses another run's folder, a dataset without cameras and a pickled file; its
encoder.pt is an ``obs.encoder`` whose cache matches the encoder. Both methods: the
label-free keypoints and the state-regression encoder (which also refuses a dataset
without features and one too small to hold episodes out)."""

from __future__ import annotations

import json

import pytest
import torch

from srl.cli.encoder import main as srl_encoder
from srl.data import TrajectoryDataset
from srl.data.embeddings import open_embeddings
from srl.envs import PIXEL_KEYS
from srl.jobs import encoder as job
from srl.jobs.embeddings import embedding_cache, frozen_encoder
from srl.jobs.encoder import (
    ENCODER_FILE,
    ENCODER_RECORD,
    EncoderRunError,
    KeypointTrainConfig,
    StateTrainConfig,
    load_encoder,
    train_encoder,
)
from srl.nets import PixelEncoder
from tests.data.faults import Payload

TINY = {"batch": 4, "keypoints": 3, "channels": 4, "num_layers": 2, "target_size": 8,
        "decoder_channels": 4, "log_every": 1}  # fmt: skip


def _weights(out):
    return load_encoder(out / ENCODER_FILE).state_dict()


def test_it_trains_writes_its_record_and_reuses_a_finished_run(tmp_path, pixel_dir, monkeypatch):
    cfg = KeypointTrainConfig(steps=3, **TINY)
    record = train_encoder(pixel_dir, tmp_path / "enc", cfg)
    assert record["finished"] and record["embedding_dim"] == len(PIXEL_KEYS) * 3 * 2
    assert [step for step, _ in record["loss_history"]] == [1, 2, 3]
    saved = json.loads((tmp_path / "enc" / ENCODER_RECORD).read_text())
    assert saved["run"]["config"]["steps"] == 3 and saved["run"]["dataset_hash"]
    assert not (tmp_path / "enc" / job.CHECKPOINT_FILE).exists()

    def no_training(*args):
        raise AssertionError("a finished run was trained again")

    monkeypatch.setattr(job, "reconstruction_loss", no_training)
    assert train_encoder(pixel_dir, tmp_path / "enc", cfg) == saved


def test_a_stopped_run_resumes_to_the_weights_of_one_that_never_stopped(tmp_path, pixel_dir,
                                                                         monkeypatch):  # fmt: skip
    cfg = KeypointTrainConfig(steps=4, checkpoint_every=2, **TINY)
    train_encoder(pixel_dir, tmp_path / "straight", cfg)
    calls, loss = [], job.reconstruction_loss

    def stops_at_step_3(*args):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return loss(*args)

    monkeypatch.setattr(job, "reconstruction_loss", stops_at_step_3)
    with pytest.raises(KeyboardInterrupt):
        train_encoder(pixel_dir, tmp_path / "stopped", cfg)
    assert (tmp_path / "stopped" / job.CHECKPOINT_FILE).is_file()
    monkeypatch.setattr(job, "reconstruction_loss", loss)
    record = train_encoder(pixel_dir, tmp_path / "stopped", cfg)
    assert record["resumed_at"] == 2
    straight, resumed = _weights(tmp_path / "straight"), _weights(tmp_path / "stopped")
    assert all(torch.equal(straight[k], resumed[k]) for k in straight)


def test_a_folder_of_another_run_is_refused_and_left_as_it_is(tmp_path, pixel_dir):
    train_encoder(pixel_dir, tmp_path / "enc", KeypointTrainConfig(steps=1, **TINY))
    before = (tmp_path / "enc" / ENCODER_FILE).read_bytes()
    with pytest.raises(EncoderRunError, match="another run"):
        train_encoder(pixel_dir, tmp_path / "enc", KeypointTrainConfig(steps=2, **TINY))
    assert (tmp_path / "enc" / ENCODER_FILE).read_bytes() == before
    (tmp_path / "enc" / ENCODER_RECORD).unlink()  # whose weights these are is unknown now
    with pytest.raises(EncoderRunError, match="without the encoder.json"):
        train_encoder(pixel_dir, tmp_path / "enc", KeypointTrainConfig(steps=1, **TINY))
    assert (tmp_path / "enc" / ENCODER_FILE).read_bytes() == before


def test_a_dataset_without_cameras_and_bad_settings_are_named(tmp_path):
    with pytest.raises(ValueError, match="encoder.steps must be >= 1"):
        KeypointTrainConfig(steps=0)
    with pytest.raises(ValueError, match="encoder.sigma must be > 0"):
        KeypointTrainConfig(sigma=0.0)

    class NoCameras(TrajectoryDataset):  # what a features dataset's manifest holds
        def __init__(self):
            self.root = tmp_path / "lift-features"
            self.manifest = type("M", (), {"keys": {"steps": {}}, "obs": "features"})()

    with pytest.raises(EncoderRunError, match="stores no pixels_front, pixels_hand"):
        train_encoder(NoCameras(), tmp_path / "enc", KeypointTrainConfig(**TINY))


def test_a_pickled_or_foreign_encoder_file_is_refused(tmp_path):
    pickled = tmp_path / "pickled" / ENCODER_FILE
    pickled.parent.mkdir()
    torch.save({"format": job.FORMAT, "settings": Payload(tmp_path / "ran")}, pickled)
    with pytest.raises(ValueError, match="refused, it holds more than tensors"):
        frozen_encoder(pickled.parent)
    assert not (tmp_path / "ran").exists()
    foreign = tmp_path / "foreign" / ENCODER_FILE
    foreign.parent.mkdir()
    torch.save({"weights": torch.zeros(2)}, foreign)
    with pytest.raises(ValueError, match="not an srl-encoder encoder"):
        frozen_encoder(foreign)


def test_its_encoder_is_an_obs_encoder_whose_cache_is_its_output(tmp_path, data_copy):
    out = tmp_path / "enc"
    train_encoder(data_copy, out, KeypointTrainConfig(steps=2, **TINY))
    cache, encoder_hash = embedding_cache(data_copy, out)
    dataset = TrajectoryDataset(data_copy, check_values=False)
    steps, _ = open_embeddings(cache, dataset, encoder_hash=encoder_hash)
    frames = dataset.storage.get(slice(None))
    expected = frozen_encoder(out)(*(frames.get(key) for key in PIXEL_KEYS))
    torch.testing.assert_close(steps.get("pixel_embedding")[:], expected)
    assert expected.shape[-1] == len(PIXEL_KEYS) * 3 * 2
    assert expected.abs().max() <= 1.0  # image positions in [-1, 1]


def test_the_command_trains_and_names_a_bad_dataset(tmp_path, pixel_dir, capsys):
    args = ["--steps", "1", "--batch", "2", "--keypoints", "2", "--channels", "4",
            "--num-layers", "1", "--target-size", "4", "--decoder-channels", "2"]  # fmt: skip
    assert srl_encoder([str(pixel_dir), "--out", str(tmp_path / "enc"), *args]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["finished"] and printed["embedding_dim"] == 8
    assert srl_encoder([str(tmp_path / "missing"), "--out", str(tmp_path / "x"), *args]) == 2
    assert "srl-encoder:" in capsys.readouterr().err


# The state-regression encoder (--method state): toy frames that are brighter where
# features[0] (the toy's success) is 1, so the regression has something to read.
STATE_TINY = {"batch": 16, "channels": 4, "num_layers": 1, "feature_dim": 8, "lr": 1e-2,
              "log_every": 10}  # fmt: skip


@pytest.fixture(scope="module")
def both_dir(tmp_path_factory):
    from tests.rewards.toy import write_toy_dataset

    episodes = [(8, 4 if i % 2 else None) for i in range(2 * job.HELD_OUT_EVERY)]
    return write_toy_dataset(tmp_path_factory.mktemp("both") / "toy", episodes, pixels=True)


def test_the_state_encoder_learns_the_stored_features_it_is_shown(tmp_path, both_dir):
    record = train_encoder(both_dir, tmp_path / "enc", StateTrainConfig(steps=60, **STATE_TINY))
    assert record["run"]["method"] == "state" and record["embedding_dim"] == 8
    assert record["held_out"]["episodes"] == 2  # every 20th of 40
    per_feature = record["held_out_r2_per_feature"]
    assert set(per_feature) == {0, 1, 2, 3}
    assert per_feature[0] > 0.8  # the success the frames show, read on episodes never trained on
    assert per_feature[1] < 0.5  # noise the frames do not show stays unread
    encoder = load_encoder(tmp_path / "enc" / ENCODER_FILE)
    assert isinstance(encoder, PixelEncoder) and isinstance(encoder.shift, torch.nn.Identity)
    cache, encoder_hash = embedding_cache(both_dir, tmp_path / "enc")
    dataset = TrajectoryDataset(both_dir, check_values=False)
    steps, _ = open_embeddings(cache, dataset, encoder_hash=encoder_hash)
    frames = dataset.storage.get(slice(None))
    expected = frozen_encoder(tmp_path / "enc")(*(frames.get(key) for key in PIXEL_KEYS))
    torch.testing.assert_close(steps.get("pixel_embedding")[:], expected)


def test_a_stopped_state_run_resumes_to_the_same_weights(tmp_path, both_dir, monkeypatch):
    cfg = StateTrainConfig(steps=4, checkpoint_every=2, **STATE_TINY)
    train_encoder(both_dir, tmp_path / "straight", cfg)
    calls, loss = [], job._State.loss

    def stops_at_step_3(self, *args):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return loss(self, *args)

    monkeypatch.setattr(job._State, "loss", stops_at_step_3)
    with pytest.raises(KeyboardInterrupt):
        train_encoder(both_dir, tmp_path / "stopped", cfg)
    torch.rand(100)  # whatever the process drew since, the shifts go on as before
    monkeypatch.setattr(job._State, "loss", loss)
    assert train_encoder(both_dir, tmp_path / "stopped", cfg)["resumed_at"] == 2
    straight, resumed = _weights(tmp_path / "straight"), _weights(tmp_path / "stopped")
    assert all(torch.equal(straight[k], resumed[k]) for k in straight)


def test_the_state_encoder_refuses_data_without_features_or_episodes_to_hold_out(
    tmp_path, pixel_dir
):
    with pytest.raises(EncoderRunError, match="stores no features"):
        train_encoder(pixel_dir, tmp_path / "enc", StateTrainConfig(**STATE_TINY))
    from tests.rewards.toy import write_toy_dataset

    few = write_toy_dataset(tmp_path / "few", [(5, 3), (5, None)], pixels=True)
    with pytest.raises(EncoderRunError, match="too few to hold out"):
        train_encoder(few, tmp_path / "enc", StateTrainConfig(**STATE_TINY))
    assert not (tmp_path / "enc").exists()  # refused before anything was written
    with pytest.raises(ValueError, match="encoder.feature_dim must be >= 1"):
        StateTrainConfig(feature_dim=0)
    with pytest.raises(SystemExit):  # a keypoint setting is no state setting
        srl_encoder([str(few), "--method", "state", "--sigma", "0.2"])
