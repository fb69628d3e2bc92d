"""srl-train refuses, naming what is wrong and what to do, the inputs that used to train
silently on the wrong data or end in a traceback (exit code 2 from its main)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import srl.cli.train
import srl.jobs.paths
from tests.cli.hydra_main import run_main

BASE = [
    "task=lift", "obs=features", "scale=tiny", "train.steps=8", "train.batch=8",
    "train.checkpoint_every=4", "train.eval_episodes=1", "train.eval_every=0",
    "train.progress=false", "train.logger=none", "task.max_steps=5",
    "agent.model.hidden_dims=[8,8]",
]  # fmt: skip


def srl_train(monkeypatch, run_dir: Path, dataset: Path, *extra: str) -> int:
    args = [*BASE, f"train.dataset={dataset}", f"hydra.run.dir={run_dir}", *extra]
    return run_main(srl.cli.train.main, args, monkeypatch, prog="srl-train")


def test_a_dataset_of_another_task_is_refused_naming_both(
    tmp_path, relabelled_dir, monkeypatch, caplog
):
    # lift, slide and place_cradle share the 22-D feature size: only the manifest tells
    assert srl_train(monkeypatch, tmp_path / "run", relabelled_dir, "task=slide") == 2
    out = caplog.text
    assert "was made with task=lift but this run has task=slide: pass task=lift" in out
    assert not (tmp_path / "run" / "final.pt").exists()


def test_a_dataset_of_another_obs_is_refused_naming_both(
    tmp_path, relabelled_dir, monkeypatch, caplog
):
    assert srl_train(monkeypatch, tmp_path / "run", relabelled_dir, "obs=both") == 2
    assert "was made with obs=features but this run has obs=both" in caplog.text


@pytest.fixture
def trained(tmp_path_factory, relabelled_dir, monkeypatch):
    """A finished run (checkpoints/last.pt, config.yaml) to resume."""
    run = tmp_path_factory.mktemp("trained") / "run"
    assert srl_train(monkeypatch, run, relabelled_dir) == 0
    return run


@pytest.mark.parametrize(
    "override, named",
    [
        ("train.batch=16", "train.batch: 8 in the run, 16 now"),
        ("agent.optim.lr=0.5", "agent.optim.lr: 0.0001 in the run, 0.5 now"),
        ("agent.model.hidden_dims=[16,16]", "agent.model.hidden_dims: [8, 8] in the run, [16, 16] now"),
    ],
)  # fmt: skip
def test_resume_with_another_config_names_the_keys_that_differ(
    trained, relabelled_dir, monkeypatch, caplog, override, named
):
    before = (trained / "checkpoints" / "last.pt").read_bytes()
    assert srl_train(monkeypatch, trained, relabelled_dir, "resume=true", override) == 2
    out = caplog.text
    assert f"resume=true: {trained} was trained with another config ({named})" in out
    assert "Resume with the run's own values (its config.yaml)" in out
    assert (trained / "checkpoints" / "last.pt").read_bytes() == before


def test_resume_may_change_how_a_run_reports(trained, relabelled_dir, monkeypatch):
    assert srl_train(monkeypatch, trained, relabelled_dir, "resume=true", "train.logger=csv") == 0


def test_a_truncated_checkpoint_is_named_with_what_to_do(
    trained, relabelled_dir, monkeypatch, caplog
):
    last = trained / "checkpoints" / "last.pt"
    last.write_bytes(last.read_bytes()[:1000])
    assert srl_train(monkeypatch, trained, relabelled_dir, "resume=true") == 2
    out = caplog.text
    assert f"{last} cannot be read as a checkpoint" in out and "truncated or damaged" in out


def test_a_checkpoint_of_another_model_is_named_without_a_config_record(
    trained, relabelled_dir, monkeypatch, caplog
):
    (trained / "config.yaml").unlink()  # a run from before config.yaml: the load itself refuses
    code = srl_train(
        monkeypatch, trained, relabelled_dir, "resume=true", "agent.model.hidden_dims=[16,16]"
    )
    assert code == 2
    out = caplog.text
    assert "was saved by a model of another shape than this run's" in out
    assert "resume with the run's own config" in out


@pytest.mark.parametrize(
    "content, named",
    [
        (None, "no such file; give a JSON list of episode ids"),
        ("[0, 1, 9]", "episode ids 9 are outside this dataset's [0, 4)"),
        ("[0, -1]", "episode ids -1 are outside this dataset's [0, 4)"),
        ("{not json", "not readable as JSON"),
        ('["a"]', "not a list of integer episode ids"),
    ],
)
def test_train_episodes_that_name_no_episodes_of_the_dataset(
    tmp_path, relabelled_dir, monkeypatch, caplog, content, named
):
    episodes = tmp_path / "episodes.json"
    if content is not None:
        episodes.write_text(content)
    code = srl_train(monkeypatch, tmp_path / "run", relabelled_dir, f"train.episodes={episodes}")
    assert code == 2
    assert f"train.episodes={episodes}: {named}" in caplog.text


def test_reward_gt_beside_a_read_only_dataset_says_to_set_gt_dir(
    tmp_path, solved_unlabelled_dir, monkeypatch, caplog
):
    data = tmp_path / "ro" / "lift"
    shutil.copytree(solved_unlabelled_dir, data)
    real_access = srl.jobs.paths.os.access  # the tests run as root, who may write anywhere
    monkeypatch.setattr(
        srl.jobs.paths.os, "access", lambda p, mode: Path(p) != data.parent and real_access(p, mode)
    )
    assert srl_train(monkeypatch, tmp_path / "run", data, "reward=gt", "agent=crr_mc") == 2
    out = caplog.text
    assert (
        f"reward=gt writes the ground-truth copy of {data} to {data.parent}/relabelled/lift-gt"
        in out
    )
    assert f"but {data.parent} is not writable; set train.gt_dir" in out
    monkeypatch.undo()
    gt_dir = tmp_path / "gt"
    args = ["reward=gt", "agent=crr_mc", f"train.gt_dir={gt_dir}"]
    assert srl_train(monkeypatch, tmp_path / "run", data, *args) == 0
    assert json.loads((gt_dir / "manifest.json").read_text())["task"] == "lift"
    assert not (data.parent / "relabelled").exists()
