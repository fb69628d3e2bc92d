"""The offline trainer: shim, bad-input errors, NaN stop, hooks' state, every agent trains."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from torchrl.objectives import HardUpdate

import srl.trainers.offline
from srl.config import BCAgentConfig, CRRAgentConfig, validate
from srl.config import compose as compose_config
from srl.config.agent import CriticModelConfig, ModelConfig
from srl.data import TrajectoryDataset
from srl.jobs.train import build, run_train
from srl.nets import make_actor, make_critic
from srl.objectives import BCLoss, CriticWeightedPolicy, CRRConfig, CRRLoss, D4PGLoss
from srl.rewards.ground_truth import ground_truth_dataset
from srl.rewards.relabel import ground_truth_relabelled
from srl.trainers import (
    DatasetNotReadyError,
    NonFiniteLossError,
    OfflineCollector,
    TargetUpdate,
    TrainConfig,
    make_agent,
)

CONF = Path(__file__).resolve().parents[2] / "conf"


def make_cfg(dataset: Path, *overrides: str):
    base = [
        "task=lift", "obs=features", "scale=tiny", f"train.dataset={dataset}", "train.steps=12",
        "train.batch=8", "train.checkpoint_every=4", "train.eval_episodes=1",
        "train.progress=false", "train.logger=csv", "task.max_steps=5",
        "agent.model.hidden_dims=[8,8]",
    ]  # fmt: skip
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=[*base, *overrides])


def test_collector_yields_one_frame_per_update_and_resumes():
    collector = OfflineCollector(5)
    assert sum(b.numel() for b in collector) == 5
    collector.load_state_dict({"step": 3})
    assert len(list(collector)) == 2
    assert collector.state_dict() == {"step": 5}
    with pytest.raises(ValueError, match="total_steps must be >= 1"):
        OfflineCollector(0)


def test_unlabelled_dataset_is_refused_before_training(tmp_path, unlabelled_dir):
    with pytest.raises(DatasetNotReadyError, match=r"all zeros: dataset not relabelled"):
        build(make_cfg(unlabelled_dir), tmp_path)
    assert not (tmp_path / "checkpoints").exists()


def test_bc_trains_on_an_unlabelled_dataset(tmp_path, unlabelled_dir):
    """BC reads no reward, so the logged dataset needs no relabelling for it."""
    trainer, _ = build(make_cfg(unlabelled_dir, "agent=bc", "train.eval_every=0"), tmp_path)
    trainer.train()
    assert (tmp_path / "checkpoints").exists()


def test_reward_gt_trains_on_a_ground_truth_copy_made_once(tmp_path, solved_unlabelled_dir):
    """``srl-train reward=gt`` relabels the logged dataset with gt_success itself."""
    source = tmp_path / "data" / "lift-unlabelled"
    shutil.copytree(solved_unlabelled_dir, source)
    cfg = make_cfg(source, "reward=gt", "train.steps=2", "train.eval_every=0")
    summary = run_train(cfg, tmp_path / "run")
    copy = tmp_path / "data" / "relabelled" / "lift-unlabelled-gt"
    assert summary["dataset"] == str(copy) and summary["steps"] == 2
    rows = ground_truth_dataset(TrajectoryDataset(copy)).storage.get(slice(None))
    reward, success = rows.get(("next", "reward")), rows.get("gt_success").float()
    assert torch.equal(reward, success) and reward.sum() > 0
    # the source is untouched, and a second run reuses the copy
    assert (
        TrajectoryDataset(source, check_values=False)
        .storage.get(slice(None))
        .get(("next", "reward"))
        .sum()
        == 0
    )
    stamp = (copy / "manifest.json").stat().st_mtime_ns
    run_train(cfg, tmp_path / "run2")
    assert (copy / "manifest.json").stat().st_mtime_ns == stamp
    # a dataset whose rewards already are the ground truth is used as it is
    assert ground_truth_relabelled(copy).root == copy


def test_reward_gt_without_a_solved_step_is_refused(tmp_path, unlabelled_dir):
    source = tmp_path / "data" / "lift-unlabelled"
    shutil.copytree(unlabelled_dir, source)
    with pytest.raises(DatasetNotReadyError, match="no successful step"):
        build(make_cfg(source, "reward=gt"), tmp_path / "run")


def test_mismatched_action_dimensions_are_refused(tmp_path, relabelled_dir):
    # slide's arm has the same Jaco but the check compares against the env's action spec;
    # fake a mismatch by pointing the dataset manifest at a different action size
    manifest_path = relabelled_dir / "manifest.json"
    original = manifest_path.read_text()
    manifest = json.loads(original)
    manifest["keys"]["steps"]["action"]["shape"] = [7]
    try:
        manifest_path.write_text(json.dumps(manifest))
        with pytest.raises(Exception, match="7"):
            build(make_cfg(relabelled_dir), tmp_path)
    finally:
        manifest_path.write_text(original)


def test_check_dataset_names_action_and_observation_mismatches(relabelled_dir):
    from srl.data import TrajectoryDataset
    from srl.trainers import check_dataset

    ds = TrajectoryDataset(relabelled_dir)
    with pytest.raises(
        DatasetNotReadyError, match="actions have 9 dimensions but the env's have 7"
    ):
        check_dataset(ds, action_dim=7)
    with pytest.raises(
        DatasetNotReadyError, match=r"'proprio' has shape .* but the env emits \(5,\)"
    ):
        check_dataset(ds, action_dim=9, observation_shapes={"proprio": (5,)})
    check_dataset(ds, action_dim=9)


def test_nan_loss_stops_naming_step_and_key_and_keeps_the_last_good_checkpoint(
    tmp_path, relabelled_dir
):
    trainer, agent = build(make_cfg(relabelled_dir, "train.checkpoint_every=1"), tmp_path)
    original = agent.loss._qvalue_loss

    def poisoned(td):
        loss, meta = original(td)
        return (loss * float("nan"), meta) if trainer._optim_count == 7 else (loss, meta)

    agent.loss._qvalue_loss = poisoned
    with pytest.raises(NonFiniteLossError, match=r"step 7: loss_qvalue = nan") as info:
        trainer.train()
    assert (info.value.step, info.value.key) == (7, "loss_qvalue")
    saved = torch.load(tmp_path / "checkpoints" / "last.pt", weights_only=False)
    assert saved["step"] == 6
    # no update happened at step 7: the weights in memory are those of the checkpoint
    for key, value in agent.loss.state_dict().items():
        assert torch.equal(saved["trainer"]["loss_module"][key], value), key


def test_target_update_hook_keeps_the_hard_update_counter():
    loss = CRRLoss(
        make_actor(3, -torch.ones(2), torch.ones(2), in_keys=["observation"], hidden_dims=(4,)),
        make_critic(3, 2, in_keys=["observation"], hidden_dims=(4,)),
    )
    hook = TargetUpdate(HardUpdate(loss, value_network_update_interval=5))
    for _ in range(3):
        hook()
    restored = TargetUpdate(HardUpdate(loss, value_network_update_interval=5))
    restored.load_state_dict(hook.state_dict())
    assert restored.updater.counter == hook.updater.counter == 3


@pytest.mark.parametrize(
    "agent",
    [
        "agent=crr",
        "agent=crr_mc",
        "agent=bc",
        "agent=d4pg",
        "agent=crr agent.policy=cwp",
        "agent=crr agent.model.actor_std=0.1 agent.loss.return_weight=1.0 "
        "agent.model.hand_frame=false",
        "agent=crr_mc agent.loss.weight=exp agent.model.critic=scalar",
        "agent=d4pg agent.model.actor_std=0.1 agent.loss.return_weight=0.5",
    ],
)
def test_every_agent_trains_evaluates_logs_and_checkpoints(tmp_path, relabelled_dir, agent):
    cfg = make_cfg(relabelled_dir, *agent.split(), "train.eval_every=6", "train.log_every=2")
    summary = run_train(cfg, tmp_path)
    assert [e["step"] for e in summary["evaluations"]] == [6, 12]
    lines = (tmp_path / "eval.jsonl").read_text().splitlines()
    assert [json.loads(line)["step"] for line in lines] == [6, 12]
    assert json.loads((tmp_path / "summary.json").read_text())["steps"] == 12
    assert torch.load(tmp_path / "checkpoints" / "last.pt", weights_only=False)["step"] == 12
    scalars = tmp_path / "logs" / "scalars"
    logged = {str(p.relative_to(scalars).with_suffix("")) for p in scalars.rglob("*.csv")}
    loss_keys = {"loss_bc"} if "bc" in agent else {"loss_actor", "loss_qvalue"}
    assert loss_keys | {"eval/success_rate", "eval/return", "grad_norm"} <= logged


def test_train_config_names_bad_keys():
    with pytest.raises(ValueError, match="train.logger='mlflow' is not allowed"):
        TrainConfig(dataset="x", logger="mlflow")
    with pytest.raises(ValueError, match="train.steps must be >= 1"):
        TrainConfig(dataset="x", steps=0)


@pytest.mark.parametrize(
    "override, match",
    [
        ("agent.model.v_max=-1", "agent.model.v_min must be < agent.model.v_max"),
        ("agent.loss.return_weight=2", "agent.loss.return_weight must be in"),
        ("agent=d4pg agent.loss.num_qvalue_nets=0", "agent.loss.num_qvalue_nets must be"),
        ("agent.model.actor_std=0", "agent.model.actor_std must be > 0"),
        ("agent=bc agent.optim.lr=-1", "agent.optim.lr must be > 0"),
        ("device=tpu0", "device='tpu0' is not a torch device"),
        pytest.param(
            "device=cuda",
            "torch sees no CUDA device here",
            marks=pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA"),
        ),
    ],
)
def test_agent_config_errors_name_the_key(tmp_path, relabelled_dir, override, match):
    with pytest.raises(ValueError, match=match):
        build(make_cfg(relabelled_dir, *override.split()), tmp_path)


class Stop(Exception):
    pass


def interrupted_at(trainer, step: int):
    def stop() -> None:
        if trainer._optim_count == step:
            raise Stop

    trainer.register_op("post_steps", stop)  # after the checkpoint hook


@pytest.mark.parametrize("restore_rng", [True, False])
def test_in_process_resume_matches_only_with_the_whole_state(tmp_path, relabelled_dir, restore_rng):
    overrides = ("train.steps=12", "train.checkpoint_every=6", "train.eval_every=0")
    straight, _ = build(make_cfg(relabelled_dir, *overrides), tmp_path / "a")
    straight.train()

    first, _ = build(make_cfg(relabelled_dir, *overrides), tmp_path / "b")
    interrupted_at(first, 8)
    with pytest.raises(Stop):
        first.train()
    torch.manual_seed(123)  # whatever the process did in between
    resumed, agent = build(make_cfg(relabelled_dir, *overrides, "resume=true"), tmp_path / "b")
    if not restore_rng:
        torch.manual_seed(123)  # the control: everything restored but the RNG stream
    resumed.train()
    same = all(
        torch.equal(a, b)
        for a, b in zip(
            straight.loss_module.state_dict().values(), agent.loss.state_dict().values()
        )
    )
    assert same == restore_rng


def tiny_batch(obs) -> TensorDict:
    """Four transitions of ``obs()``'s observations, with rewards and returns-to-go."""
    return TensorDict(
        {**obs(), "action": torch.rand(4, 9) * 2 - 1, "return_to_go": torch.rand(4, 1) * 5,
         "next": {**obs(), "reward": torch.rand(4, 1),
                  "done": torch.zeros(4, 1, dtype=torch.bool),
                  "terminated": torch.zeros(4, 1, dtype=torch.bool)}}, [4],
    )  # fmt: skip


def composed_agent(name: str, *overrides: str):
    overrides = [f"agent={name}", "agent.model.hidden_dims=[8]", *overrides]
    return validate(compose_config(overrides))["agent"]


@pytest.mark.parametrize(
    "name, loss_cls, options",
    [
        ("crr", CRRLoss, {"weight": "exp", "advantage_q": "critic", "return_weight": 0.0}),
        ("crr_mc", CRRLoss, {"weight": "binary", "advantage_q": "return", "return_weight": 1.0}),
        ("d4pg", D4PGLoss, {"return_weight": 0.0}),
        ("bc", BCLoss, None),
    ],
)
@pytest.mark.parametrize("obs", ["features", "pixels"])
def test_make_agent_builds_each_agent_that_acts_and_learns(name, loss_cls, options, obs):
    cfg = composed_agent(name, "agent.model.hand_frame=false")  # features: 5 plain numbers
    if obs == "features":
        agent = make_agent(
            cfg, obs="features", action_low=-torch.ones(9), action_high=torch.ones(9),
            gamma=0.99, features_dim=5, proprio_dim=36,
        )  # fmt: skip
        batch = tiny_batch(lambda: {"features": torch.randn(4, 5), "proprio": torch.randn(4, 36)})
    else:
        agent = make_agent(
            cfg, obs="pixels", action_low=-torch.ones(9), action_high=torch.ones(9),
            gamma=0.99, proprio_dim=36,
        )  # fmt: skip
        pix = lambda: torch.randint(0, 256, (4, 64, 64, 3), dtype=torch.uint8)
        batch = tiny_batch(
            lambda: {"pixels_front": pix(), "pixels_hand": pix(), "proprio": torch.randn(4, 36)}
        )
    assert type(agent.loss) is loss_cls
    if options is not None:  # the loss runs with the config's own options object
        assert agent.loss.config is cfg.loss
        assert {key: getattr(agent.loss.config, key) for key in options} == options
    assert getattr(agent.loss, "needs_return_to_go", False) == (name == "crr_mc")
    out = agent.loss(batch)
    total = sum(v for k, v in out.items() if k.startswith("loss"))
    assert torch.isfinite(total)
    total.backward()
    assert agent.policy(batch[:1].exclude("action", "next"))["action"].shape == (1, 9)
    assert (agent.updater is None) == (name == "bc")
    if name == "crr":  # the paper's: hard target copies every 100 updates
        assert isinstance(agent.updater, HardUpdate)
        assert agent.updater.value_network_update_interval == 99


def test_make_agent_takes_agent_configs_built_in_python():
    """Agent configs built in Python, not composed: a plain CRRConfig serves as agent.loss."""
    cfg = CRRAgentConfig(
        model=CriticModelConfig(hidden_dims=[8], hand_frame=False),
        loss=CRRConfig(weight="binary"),
        policy="cwp",
    )
    agent = make_agent(
        cfg, obs="features", action_low=-torch.ones(9), action_high=torch.ones(9), gamma=0.99,
        features_dim=5, proprio_dim=36,
    )  # fmt: skip
    assert agent.loss.config.weight == "binary" and isinstance(agent.policy, CriticWeightedPolicy)
    assert agent.loss.qvalue_network is not None and not agent.loss.distributional  # scalar head
    bc = make_agent(
        BCAgentConfig(model=ModelConfig(hidden_dims=[8], actor_std=0.1, hand_frame=False)),
        obs="features",
        action_low=-torch.ones(9), action_high=torch.ones(9), gamma=0.99, features_dim=5,
        proprio_dim=36,
    )  # fmt: skip
    assert isinstance(bc.loss, BCLoss) and bc.updater is None


def test_episode_lists_come_from_json_lists_or_annotations(tmp_path):
    from srl.jobs.train import episode_ids

    (tmp_path / "ids.json").write_text("[3, 1]")
    (tmp_path / "annotations.json").write_text('{"demos": [2, 5], "validation": [0]}')
    (tmp_path / "other.json").write_text('{"validation": [0]}')
    assert episode_ids(str(tmp_path / "ids.json")) == [3, 1]
    assert episode_ids(str(tmp_path / "annotations.json")) == [2, 5]
    with pytest.raises(DatasetNotReadyError, match="without 'demos'"):
        episode_ids(str(tmp_path / "other.json"))


def test_the_trainer_keeps_a_bounded_log_history(tmp_path, relabelled_dir, monkeypatch):
    # TorchRL's Trainer keeps every logged value; over long runs that grew the heap by
    # gigabytes, so srl keeps LOG_HISTORY per key.
    monkeypatch.setattr(srl.trainers.offline, "LOG_HISTORY", 5)
    cfg = make_cfg(relabelled_dir, "agent=crr", "train.steps=12", "train.eval_every=0")
    trainer, _ = build(cfg, tmp_path)
    trainer.train()
    assert trainer._log_dict and all(len(v) <= 5 for v in trainer._log_dict.values())
    assert len(trainer._log_dict["loss_qvalue"]) == 5


def test_cosine_lr_schedule_decays_to_zero_and_resumes_on_its_curve(tmp_path, relabelled_dir):
    overrides = (
        "train.steps=12", "train.checkpoint_every=6", "train.eval_every=0",
        "agent.optim.lr_schedule=cosine", "agent.optim.lr=1e-3",
    )  # fmt: skip
    straight, _ = build(make_cfg(relabelled_dir, *overrides), tmp_path / "a")
    lrs = []
    straight.register_op("post_optim", lambda: lrs.append(straight.optimizer.param_groups[0]["lr"]))
    straight.train()
    expected = [1e-3 * (1 + math.cos(math.pi * k / 12)) / 2 for k in range(1, 13)]
    assert lrs == pytest.approx(expected, abs=1e-12)
    assert lrs[-1] == pytest.approx(0.0, abs=1e-12)

    first, _ = build(make_cfg(relabelled_dir, *overrides), tmp_path / "b")
    interrupted_at(first, 8)
    with pytest.raises(Stop):
        first.train()
    resumed, agent = build(make_cfg(relabelled_dir, *overrides, "resume=true"), tmp_path / "b")
    resumed.train()
    assert resumed.optimizer.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-12)
    for a, b in zip(straight.loss_module.state_dict().values(), agent.loss.state_dict().values()):
        assert torch.equal(a, b)


def test_precision_auto_resolves_for_the_device_and_the_summary_says_which(
    tmp_path, solved_unlabelled_dir, monkeypatch
):
    import srl.jobs.train as train_job
    from srl.nets.precision import PrecisionMLP

    monkeypatch.setattr(train_job, "native_bf16", lambda device: False)
    monkeypatch.setattr("srl.nets.precision.native_bf16", lambda device: False)
    source = tmp_path / "data" / "lift-unlabelled"
    shutil.copytree(solved_unlabelled_dir, source)
    cfg = make_cfg(source, "reward=gt", "train.steps=2", "train.eval_every=0",
                   "train.precision=auto")  # fmt: skip
    summary = run_train(cfg, tmp_path / "run")
    assert summary["precision"] == "fp32"
    assert summary["timing"]["updates"] == 2 and summary["timing"]["seconds"] > 0
    monkeypatch.setattr("srl.nets.precision.native_bf16", lambda device: True)
    trainer, agent = build(cfg, tmp_path / "run2")
    assert agent.precision == "bf16"
    nets = [*agent.loss.actor_network.modules(), *agent.loss.qvalue_network.modules()]
    assert {m.precision for m in nets if isinstance(m, PrecisionMLP)} == {"bf16"}
