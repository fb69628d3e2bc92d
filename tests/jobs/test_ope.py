"""The OPE job and the pipeline's opt-in ope stage on a tiny real lift job; refusals first."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from srl.config import validate
from srl.data import TrajectoryDataset, annotate
from srl.data.annotate import Annotations
from srl.jobs.ope import HELD_OUT, run_fqe
from srl.pipeline import PipelineError, run_pipeline
from tests.pipeline.conftest import data_root, make, tiny  # noqa: F401 (data_root: a fixture)

DATASET = "lift-features-tiny-seed0"


def ope_overrides(root: Path) -> list[str]:
    """One method (SQIL: no reward training), half of D' held out of reward learning."""
    return tiny(root) + [
        "pipeline.methods=[sqil]", "supervision.reward_fraction=0.5", "pipeline.ope.enabled=true",
        "pipeline.ope.steps=60", "pipeline.ope.batch=64", "pipeline.stages=[generate,annotate,"
        "reward,relabel,train,ope,evaluate]",
    ]  # fmt: skip


@pytest.fixture(scope="module")
def job(data_root, tmp_path_factory) -> Path:  # noqa: F811 (the fixture's name)
    torch.set_num_threads(1)
    job_dir = tmp_path_factory.mktemp("ope-job")
    overrides = ope_overrides(data_root)
    run_pipeline(make(overrides), job_dir, overrides=overrides)
    return job_dir


# --- refused before any compute ---


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"signal": "gt"}, "signal='gt' is not allowed; choose one of: learned, validation"),
        ({"steps": 0}, "steps must be an integer >= 1, got 0"),
        ({"lr": 0.0}, "lr must be > 0"),
        ({"target_update": "polyak"}, "target_update='polyak' is not allowed"),
    ],
)
def test_bad_settings_are_refused_naming_them(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message):
        run_fqe(tmp_path, **kwargs)


def test_a_folder_that_is_no_training_run_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="it is not the directory of a training run"):
        run_fqe(tmp_path / "nowhere")


@pytest.mark.parametrize(
    "override, message",
    [
        ("pipeline.ope.signal=gt", "pipeline.ope.signal='gt' is not allowed; choose one of"),
        ("pipeline.ope.steps=0", "pipeline.ope.steps must be an integer >= 1, got 0"),
        ("pipeline.ope.tau=2", r"pipeline.ope.tau must be in \(0, 1\]"),
    ],
)
def test_the_ope_config_node_is_validated_naming_the_key(override, message):
    with pytest.raises(ValueError, match=message):
        validate(make([override]))


def test_the_ope_stage_is_off_by_default():
    settings = validate(make([]))["pipeline"]
    assert not settings.ope.enabled and "ope" in settings.selected


def test_a_pixel_policy_with_ope_is_refused_before_any_compute(tmp_path):
    overrides = ["obs=pixels", "pipeline.ope.enabled=true", f"data.root={tmp_path}/data"]
    with pytest.raises(PipelineError, match="obs.policy=pixels: FQE reads feature observations"):
        run_pipeline(make(overrides), tmp_path / "job", overrides=overrides)
    assert not (tmp_path / "data").exists()


@pytest.mark.parametrize("agent", ["crr_mc", "bc", "d4pg"])
def test_the_critic_standardises_as_the_policy_does_for_every_agent(agent):
    from srl.jobs.ope import _make_critic
    from srl.trainers import make_agent

    cfg = validate(make([f"agent={agent}", "obs=features", "task=lift"]))["agent"]
    size = 22 + 36 + (15 if cfg.model.hand_frame else 0)  # features, proprio, hand frame
    loc, scale = torch.linspace(-1, 1, size), torch.linspace(1, 3, size)
    policy = make_agent(
        cfg, obs="features", action_low=-torch.ones(9), action_high=torch.ones(9), gamma=0.99,
        features_dim=22, proprio_dim=36, num_props=1, normalization=(loc, scale),
    )  # fmt: skip
    encoder = _make_critic(policy, action_dim=9, hidden_dims=[8])[0].module
    assert torch.equal(encoder.loc, loc) and torch.equal(encoder.scale, scale)


# --- on a trained policy ---


def test_the_pipeline_writes_the_estimate_into_result_json(job):
    result = json.loads((job / "sqil" / "result.json").read_text())
    saved = json.loads((job / "sqil" / "ope" / "ope.json").read_text())
    annotations = json.loads((job / "sqil" / "annotate" / "annotations.json").read_text())
    assert result["ope"]["fqe"] == saved["fqe"] and result["ope"]["signal"] == "learned"
    assert saved["held_out"]["set"] == HELD_OUT == result["ope"]["held_out"]
    # the estimate's start states: exactly the episodes reward learning never saw
    assert saved["held_out"]["episodes"] == annotations["policy_only"]
    assert not set(annotations["policy_only"]) & set(annotations["reward"])
    assert len(saved["held_out"]["estimates"]) == len(annotations["policy_only"])
    assert saved["fqe"] == pytest.approx(sum(saved["held_out"]["estimates"]) / 6)
    assert saved["fit"]["set"] == "reward" and saved["settings"]["steps"] == 60
    assert saved["value"] == pytest.approx(saved["fqe"] / (1 - 0.99))
    # SQIL's learned reward: 1 on D_E's steps, 0 elsewhere; FQE fitted on D's transitions
    assert 0 < saved["fit"]["reward_mean"] < 1


def test_fqe_on_vs_labels_is_seeded_and_idempotent(job, tmp_path):
    train = job / "sqil" / "train"
    first = run_fqe(train, signal="validation", steps=30, batch=32, out=tmp_path / "a.json")
    assert first["fit"]["set"] == "validation" and first["fit"]["episodes"] == 1
    again = run_fqe(train, signal="validation", steps=30, batch=32, out=tmp_path / "b.json")
    assert again["held_out"]["estimates"] == first["held_out"]["estimates"]
    stamp = (tmp_path / "a.json").stat().st_mtime_ns
    reused = run_fqe(train, signal="validation", steps=30, batch=32, out=tmp_path / "a.json")
    assert (tmp_path / "a.json").stat().st_mtime_ns == stamp and reused["fqe"] == first["fqe"]
    other = run_fqe(train, signal="validation", steps=30, batch=32, seed=1, out=tmp_path / "a.json")
    assert other["fqe"] != first["fqe"] and (tmp_path / "a.json").stat().st_mtime_ns != stamp


def test_a_dataset_with_no_reward_written_is_refused(job, data_root):  # noqa: F811
    with pytest.raises(
        ValueError, match=r"no reward written.*pass the dataset the policy trained on"
    ):
        run_fqe(job / "sqil" / "train", dataset=data_root / DATASET, steps=1)


def test_annotations_with_no_held_out_episode_are_refused(job, data_root):  # noqa: F811
    logged = TrajectoryDataset(data_root / DATASET)
    everything = annotate(logged, seed=0, probability=1.0, reward_fraction=1.0,
                          validation_fraction=0.1)  # fmt: skip
    assert isinstance(everything, Annotations) and not len(everything.policy_only)
    with pytest.raises(ValueError, match="no policy_only episode.*reward_fraction < 1"):
        run_fqe(job / "sqil" / "train", annotations=everything, signal="validation", steps=1)


def test_missing_annotations_name_what_to_pass(job, tmp_path):
    with pytest.raises(FileNotFoundError, match="annotations=.*no such file"):
        run_fqe(job / "sqil" / "train", annotations=tmp_path / "annotations.json", steps=1)


def test_the_cli_prints_the_estimate_and_names_errors(job, tmp_path, capsys):
    from srl.cli.ope import main

    assert main([str(tmp_path / "nowhere")]) == 2
    assert "srl-ope: " in capsys.readouterr().err
    args = [str(job / "sqil" / "train"), "--signal", "validation", "--steps", "5"]
    assert main([*args, "--out", str(tmp_path / "ope.json")]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["signal"] == "validation" and printed["held_out_episodes"] == 6
    assert printed["fqe"] == json.loads((tmp_path / "ope.json").read_text())["fqe"]
