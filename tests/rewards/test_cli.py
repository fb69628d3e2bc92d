"""``srl-reward``: every method trains from the composed config and writes its outputs."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

import srl.cli.reward
import srl.config  # noqa: F401  (registers the schemas)
from srl.data import TrajectoryDataset
from srl.jobs.reward import run_reward
from srl.nets.precision import resolve_precision
from srl.rewards import METHODS, RewardRelabel
from tests.cli.hydra_main import run_main
from tests.rewards.conftest import SEED

CONF = Path(__file__).resolve().parents[2] / "conf"


def overrides(toy_dir, method, supervision):
    return [
        "task=lift", "obs=features", "scale=tiny", f"reward={method}",
        f"supervision={supervision}", f"seed={SEED}", f"data.root={toy_dir.parent}",
        f"data.name={toy_dir.name}", "supervision.probability=1.0",
        "supervision.reward_fraction=1.0", "supervision.validation_fraction=0.0625",
        "reward.t0=3", "reward.eval_every=20", "reward.trail_frames=2", "reward.progress=false",
        "reward.iterations=1",
    ]  # fmt: skip


@pytest.mark.parametrize("method", METHODS)
def test_every_method_runs_and_writes_its_outputs(toy_dir, tmp_path, method):
    supervision = "timestep" if method.startswith("sup") else "episode"
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=overrides(toy_dir, method, supervision))
    metrics = run_reward(cfg, tmp_path)
    out = tmp_path / f"reward={method},supervision={supervision},budget=1"
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk["quality"] == metrics["quality"] and on_disk["counts"]["demos"] == 7
    assert json.loads((out / "annotations.json").read_text())["validation"] == [5]
    transform = RewardRelabel.load(out / "reward_model.pt")
    relabelled = TrajectoryDataset(out / "relabelled", verify_hash=True)
    rewards = relabelled.storage.get(slice(None)).get(("next", "reward"))
    assert rewards.shape == (160, 1) and ((rewards >= 0) & (rewards <= 1)).all()
    if method == "gt":
        assert metrics["quality"]["auc_pr"] == 1.0
        truth = TrajectoryDataset(toy_dir, with_ground_truth=True).storage.get(slice(None))
        assert torch.equal(rewards, truth.get("gt_success").float())
    if method == "sqil":  # 1 on D_E's 68 rows, 0 elsewhere; V (unseen) all 0
        assert float(rewards.sum()) == 68.0 and metrics["quality"]["precision"] == 0.0
    if method == "constant":  # 1 everywhere, V included
        assert bool((rewards == 1).all()) and metrics["quality"]["recall"] == 1.0
    if method == "gt_demos":  # the truth on D_E's 68 rows (28 positive), 0 elsewhere
        truth = TrajectoryDataset(toy_dir, with_ground_truth=True).storage.get(slice(None))
        assert float(rewards.sum()) == 28.0
        assert bool((rewards <= truth.get("gt_success").float()).all())
    if method == "ot":  # no net: every row relabelled from the transport's table
        assert type(transform.model).__name__ == "StepLookupReward"
        assert torch.allclose(rewards.reshape(-1), transform.model.values)
    netless = ("gt", "sqil", "constant", "gt_demos", "ot")
    assert metrics["precision"] == (None if method in netless else "fp32")  # features: fp32
    if method not in netless:
        assert type(transform.model).__name__ in ("NetReward", "MeanReward")
        assert (out / "checkpoints").is_dir() and metrics["models"]


def test_console_script(toy_dir, tmp_path):
    if shutil.which("srl-reward") is None:
        pytest.skip("srl-reward is not installed (pip install -e .)")
    args = overrides(toy_dir, "sup_and_flat", "timestep") + [f"hydra.run.dir={tmp_path}"]
    proc = subprocess.run(["srl-reward", *args], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "sup_and_flat on lift (timestep, 1x): V AUC-PR" in proc.stdout


def test_wrong_obs_for_the_dataset_names_the_keys(toy_dir, tmp_path):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=overrides(toy_dir, "tgr", "episode") + ["obs=pixels"])
    with pytest.raises(ValueError, match=r"reads \['pixels_front', 'pixels_hand', 'proprio'\]"):
        run_reward(cfg, tmp_path)


@pytest.mark.parametrize("precision", [None, "auto"])
def test_a_pixel_reward_from_the_cli(tmp_path, precision):
    from tests.rewards.conftest import EPISODES
    from tests.rewards.toy import write_toy_dataset

    pix = write_toy_dataset(tmp_path / "data" / "pix", EPISODES, pixels=True)
    args = overrides(pix, "tgr", "episode") + [
        "obs=pixels", "reward.pixel_channels=4", "reward.hidden_dims=[8]", "reward.relabel=false",
    ] + ([f"reward.pixel_precision={precision}"] if precision else [])  # fmt: skip
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=args)
    metrics = run_reward(cfg, tmp_path / "run")
    assert metrics["obs"] == "pixels" and 0.0 <= metrics["quality"]["auc_pr"] <= 1.0
    # the tiny scale's fp32, or auto as this CPU resolves it (the nets ran in it)
    assert metrics["precision"] == resolve_precision(precision or "fp32")
    assert metrics["config"]["pixel_precision"] == (precision or "fp32")
    model = RewardRelabel.load(
        tmp_path / "run" / "reward=tgr,supervision=episode,budget=1" / "reward_model.pt"
    ).model
    assert model.obs == "pixels" and ("next", "pixels_hand") in model.in_keys
    assert model.head.encoder.precision == metrics["precision"]  # and relabels in it


def srl_reward(monkeypatch, toy_dir, run_dir, *extra: str) -> int:
    args = overrides(toy_dir, "tgr", "episode") + [
        "reward.relabel=false",
        f"hydra.run.dir={run_dir}",
    ]
    return run_main(srl.cli.reward.main, [*args, *extra], monkeypatch, prog="srl-reward")


def test_a_rerun_into_the_same_folder_with_another_t0_is_refused(
    toy_dir, tmp_path, monkeypatch, caplog
):
    assert srl_reward(monkeypatch, toy_dir, tmp_path) == 0
    out = tmp_path / "reward=tgr,supervision=episode,budget=1"
    metrics = (out / "metrics.json").read_text()
    assert json.loads((out / "reward_config.json").read_text())["reward"]["t0"] == 3
    assert srl_reward(monkeypatch, toy_dir, tmp_path, "reward.t0=5") == 2
    assert f"{out} holds a reward run of another configuration (reward.t0: 3 there, 5 now)" in (
        caplog.text
    )
    assert "Write to another run directory" in caplog.text
    assert (out / "metrics.json").read_text() == metrics  # the old run's outputs stay its own
    # the same configuration again, or one that only reports otherwise, reuses the folder
    assert srl_reward(monkeypatch, toy_dir, tmp_path, "reward.threads=2") == 0


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_device_cuda_without_cuda_is_refused_before_any_compute(
    toy_dir, tmp_path, monkeypatch, caplog
):
    assert srl_reward(monkeypatch, toy_dir, tmp_path, "device=cuda") == 2
    assert "device='cuda', but torch sees no CUDA device here; use device=cpu." in caplog.text
    assert (
        not list(tmp_path.iterdir())
        or not (tmp_path / "reward=tgr,supervision=episode,budget=1").exists()
    )


def test_mixed_supervision_trains_tgr_and_sup_on_both_kinds_of_label(toy_dir, tmp_path):
    """Half the cost on step labels at k = 1 (p = 1/2 each): every demonstration is drawn,
    some with step labels; the counts, the saved set and the cost say which."""
    extra = ["supervision.timestep_share=0.5", "supervision.timestep_cost=1"]
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=overrides(toy_dir, "tgr_and_sup", "mixed") + extra)
    metrics = run_reward(cfg, tmp_path)
    out = tmp_path / "reward=tgr_and_sup,supervision=mixed,budget=1"
    counts, saved = metrics["counts"], json.loads((out / "annotations.json").read_text())
    assert counts["demos"] == 7 and 0 < counts["labelled"] < 7
    assert counts["annotation_cost"] == 7.0  # k = 1: a step-labelled episode costs one label
    assert len(saved["labelled"]) == counts["labelled"] and saved["timestep_share"] == 0.5
    assert set(saved["labelled"]) <= set(saved["demos"])
    assert type(RewardRelabel.load(out / "reward_model.pt").model).__name__ == "NetReward"


@pytest.mark.parametrize("method", ["tgr", "sqil"])
def test_a_threshold_relabels_with_its_0_1_reward_and_scores_r_on_v(toy_dir, tmp_path, method):
    """``reward.threshold=0.5``: the saved transform and the relabelled copy write
    [R >= 0.5]; V's scores are the model's R (the same as without it); SQIL's reward is
    {0, 1} already and takes none."""
    runs = {}
    for name, extra in (("plain", []), ("cut", ["reward.threshold=0.5"])):
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = compose("config", overrides=overrides(toy_dir, method, "episode") + extra)
        runs[name] = run_reward(cfg, tmp_path / name)
        (out,) = (tmp_path / name).glob("reward=*")
        data = TrajectoryDataset(out / "relabelled").storage.get(slice(None))
        runs[name]["rewards"] = data.get(("next", "reward")).reshape(-1)
        runs[name]["transform"] = RewardRelabel.load(out / "reward_model.pt")
    assert runs["cut"]["quality"] == runs["plain"]["quality"]
    plain, cut = runs["plain"]["rewards"], runs["cut"]["rewards"]
    expected = 0.5 if method == "tgr" else None
    assert runs["cut"]["transform"].threshold == expected
    assert torch.equal(cut, (plain >= 0.5).float() if expected else plain)
    if method == "tgr":
        assert not set(plain.unique().tolist()) <= {0.0, 1.0}
