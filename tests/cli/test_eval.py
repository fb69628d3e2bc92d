"""``srl-eval``: a tiny srl-train run's weights evaluated again, its outputs and its errors."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

import srl.jobs.evaluate
from srl.cli.eval import main
from srl.config import compose
from srl.jobs.evaluate import evaluate_run
from srl.jobs.train import run_train
from tests.trainers.conftest import write_dataset

EVAL_SEED = 1000  # conf/config.yaml's train.eval_seed


def _overrides(dataset, *extra):
    return [
        "task=lift", "obs=features", "scale=tiny", f"train.dataset={dataset}", "train.steps=6",
        "train.batch=8", "train.eval_every=0", "train.eval_episodes=1", "train.progress=false",
        "task.max_steps=5", *extra,
    ]  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A finished run with the ``.hydra/overrides.yaml`` srl-train writes (Hydra's own and
    ``resume`` among them, which srl-eval must drop)."""
    root = tmp_path_factory.mktemp("eval")
    dataset = write_dataset(root / "lift-relabelled", relabel=True)
    run = root / "run"
    run.mkdir()
    overrides = _overrides(dataset)
    run_train(compose(overrides), run)
    hydra_dir = run / ".hydra"
    hydra_dir.mkdir()
    saved = [*overrides, f"hydra.run.dir={run}", "resume=true"]
    (hydra_dir / "overrides.yaml").write_text(yaml.safe_dump(saved))
    return run


def test_evaluate_run_loads_the_final_weights_and_writes_json(run_dir, monkeypatch):
    seen = {}

    def spy(policy, env, episodes):
        seen["policy"] = policy
        return evaluate(policy, env, episodes)

    evaluate = srl.jobs.evaluate.evaluate
    monkeypatch.setattr(srl.jobs.evaluate, "evaluate", spy)
    result = evaluate_run(run_dir, episodes=3)
    final = torch.load(run_dir / "final.pt", weights_only=True)
    acting = seen["policy"].loss.state_dict()  # the loss the policy acts through
    assert acting.keys() == final.keys()
    assert all(torch.equal(acting[k], final[k]) for k in final)
    assert result["episodes"] == 3 and result["seed"] == EVAL_SEED
    assert result["lengths"] == [5, 5, 5] and len(result["successes"]) == 3
    assert result["success_rate"] == sum(result["successes"]) / 3
    output = run_dir / f"eval_final_3ep_seed{EVAL_SEED}.json"
    assert result["output"] == str(output)
    on_disk = json.loads(output.read_text())
    assert on_disk == {k: v for k, v in result.items() if k != "output"}


def test_same_seed_and_episodes_repeat_the_runs_own_evaluation(run_dir):
    last = json.loads((run_dir / "eval.jsonl").read_text().splitlines()[-1])
    result = evaluate_run(run_dir, episodes=1, weights=f"checkpoints/eval_step_{last['step']}.pt")
    assert (result["success_rate"], result["return"]) == (last["success_rate"], last["return"])
    assert result["output"].endswith(f"eval_eval_step_{last['step']}_1ep_seed{EVAL_SEED}.json")


def test_cli_prints_the_result(run_dir, capsys):
    assert main([str(run_dir), "--episodes", "2", "--seed", "3", "--override", "device=cpu"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["episodes"] == 2 and printed["seed"] == 3 and 0 <= printed["success_rate"] <= 1
    assert (run_dir / "eval_final_2ep_seed3.json").is_file()


def test_cli_errors_exit_2_naming_the_problem(run_dir, tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    assert "is not the directory of a training run" in capsys.readouterr().err
    assert main([str(run_dir), "--weights", "checkpoints/last.pt"]) == 2
    assert "last.pt is not a loss state dict (a trainer checkpoint?)" in capsys.readouterr().err
    assert main([str(run_dir), "--weights", "absent.pt"]) == 2
    assert "absent.pt: no such weights file" in capsys.readouterr().err
    assert main([str(run_dir), "--episodes", "0"]) == 2
    assert "episodes must be >= 1" in capsys.readouterr().err
    # CRR's weights into the BC agent the override builds: no critic to load them into.
    # A run older than config.yaml is composed again from its command line, so a group
    # override applies to it.
    legacy = tmp_path / "legacy"
    shutil.copytree(run_dir, legacy)
    (legacy / "config.yaml").unlink()
    assert main([str(legacy), "--override", "agent=bc"]) == 2
    assert "does not fit the agent" in capsys.readouterr().err


def test_a_run_without_hydra_files_is_rebuilt_from_its_saved_config(run_dir, tmp_path):
    """What the pipeline and srl.jobs.train make: config.yaml, no .hydra/."""
    bare = tmp_path / "bare"
    shutil.copytree(run_dir, bare, ignore=shutil.ignore_patterns(".hydra"))
    saved = yaml.safe_load((bare / "config.yaml").read_text())
    assert saved["task"]["name"] == "lift" and saved["train"]["steps"] == 6
    assert "hydra" not in saved and "run_name" not in saved  # only what decides the run
    out = evaluate_run(bare, episodes=1, overrides=["device=cpu"])
    again = evaluate_run(run_dir, episodes=1)
    assert out["success_rate"] == again["success_rate"] and out["lengths"] == again["lengths"]


@pytest.mark.slow
def test_console_script_on_a_run_srl_train_made(tmp_path):
    dataset = write_dataset(tmp_path / "lift-relabelled", relabel=True)
    run = tmp_path / "run"
    train = [sys.executable, "-m", "srl.cli.train", *_overrides(dataset), f"hydra.run.dir={run}"]
    proc = subprocess.run(train, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    evaluate = [sys.executable, "-m", "srl.cli.eval", str(run), "--episodes", "2"]
    proc = subprocess.run(evaluate, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout)["output"] == str(run / f"eval_final_2ep_seed{EVAL_SEED}.json")


def test_reuse_returns_a_saved_evaluation_of_the_same_weights_only(run_dir, monkeypatch):
    """``reuse=True``: the file of these weights, episodes and seed, written after the
    weights, is returned without an episode run; an older, foreign or damaged one is not."""
    first = evaluate_run(run_dir, episodes=2, seed=EVAL_SEED + 7)
    output = Path(first["output"])
    calls = []
    real = srl.jobs.evaluate.evaluate
    monkeypatch.setattr(srl.jobs.evaluate, "evaluate", lambda *a: calls.append(1) or real(*a))
    again = evaluate_run(run_dir, episodes=2, seed=EVAL_SEED + 7, reuse=True)
    assert again == first and not calls
    os.utime(output, (1, 1))  # written before the weights: evaluated again
    assert evaluate_run(run_dir, episodes=2, seed=EVAL_SEED + 7, reuse=True) == first
    assert len(calls) == 1
    for damaged in ("{not json", json.dumps({**first, "episodes": 3}), "[]"):
        output.write_text(damaged)
        evaluate_run(run_dir, episodes=2, seed=EVAL_SEED + 7, reuse=True)
    assert len(calls) == 4 and json.loads(output.read_text())["episodes"] == 2
    with pytest.raises(ValueError, match="overrides"):
        evaluate_run(run_dir, episodes=2, reuse=True, overrides=["device=cpu"])
