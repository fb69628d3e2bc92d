"""obs.policy_frames: the policy reads its last k steps, the same window in the env
(TorchRL's CatFrames) and in the batches (srl.trainers.FrameHistory)."""

from __future__ import annotations

import json

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from srl.config import validate
from srl.data import ShardWriter, TrajectoryDataset, episode_record
from srl.data.schema import observation_keys
from srl.envs import FEATURES_KEY, HAND_FRAME_KEY, PROPRIO_KEY, make_env
from srl.jobs.train import (
    RUN_CONFIG,
    batch_history,
    build,
    check_resumable,
    make_policy_env,
    policy_keys,
    policy_transform,
    run_train,
)
from srl.pipeline.stages import policy_inputs
from srl.trainers import FrameHistory
from tests.trainers.conftest import LENGTHS
from tests.trainers.test_trainer import make_cfg

FRAMES = 3


def encoder_loc(agent) -> torch.Tensor:
    """The agent's feature encoder's input normalization offset, one entry per input."""
    return next(v for k, v in agent.loss.state_dict().items() if k.endswith("module.loc"))


def test_history_rows_stay_in_the_episode_and_repeat_its_first_step(relabelled_dir):
    data = TrajectoryDataset(relabelled_dir)
    first, second = 0, LENGTHS[0]  # the first rows of episodes 0 and 1
    rows = torch.tensor([first, first + 1, first + 2, first + 5, second, second + 1])
    assert data.history_rows(rows, FRAMES).tolist() == [
        [0, 0], [0, 0], [0, 1], [3, 4], [second, second], [second, second],
    ]  # fmt: skip
    assert data.history_rows(rows, 1).shape == (6, 0)
    with pytest.raises(ValueError, match="frames must be an integer >= 1"):
        data.history_rows(rows, 0)


class Replay:
    """A policy that plays back recorded actions, one per call."""

    def __init__(self, actions: torch.Tensor) -> None:
        self.actions, self.t = actions, 0

    def __call__(self, td):
        td.set("action", self.actions[self.t])
        self.t += 1
        return td


def test_batches_read_the_window_the_env_gives(tmp_path):
    """An episode is logged; the env built for a policy with history replays its actions;
    every step's window of features, proprio and hand_frame, at the root and under
    "next", is the one FrameHistory builds from the logged rows."""
    steps = 12
    env = make_env("lift", obs="features", seed=3, expert=True)
    generator = torch.Generator().manual_seed(0)
    actions = torch.rand(steps, env.action_spec.shape[-1], generator=generator) * 2 - 1
    logged = env.rollout(steps, Replay(actions), break_when_any_done=False)
    env.close()
    writer = ShardWriter(tmp_path / "ds", shard_steps=50)
    writer.add(0, episode_record(logged, observation_keys("features")))
    writer.finalise(task="lift", obs="features", generator={"test": True})

    cfg = make_cfg(tmp_path / "ds", "agent=crr", f"obs.policy_frames={FRAMES}", "task.max_steps=50")
    schemas = validate(cfg)
    task, obs, agent_cfg = schemas["task"], schemas["obs"], schemas["agent"]
    policy_env = make_policy_env(task, obs, agent_cfg, seed=3)
    rollout = policy_env.rollout(steps, Replay(actions), break_when_any_done=False)
    policy_env.close()

    data = TrajectoryDataset(tmp_path / "ds")
    transform = policy_transform(agent_cfg, "features", policy_env.num_props)
    batch = transform(data.storage.get(torch.arange(steps)))
    batch.set("index", torch.arange(steps))
    batch = batch_history(data, agent_cfg, obs, transform)(batch)
    keys = policy_keys(agent_cfg, "features")
    assert keys == (FEATURES_KEY, PROPRIO_KEY, HAND_FRAME_KEY)
    assert rollout.get(FEATURES_KEY).shape[-1] == FRAMES * logged.get(FEATURES_KEY).shape[-1]
    for key in keys:
        torch.testing.assert_close(batch.get(key), rollout.get(key))
        torch.testing.assert_close(batch.get(("next", key)), rollout.get(("next", key)))


def test_frame_history_refuses_one_frame_and_names_missing_keys(relabelled_dir):
    data = TrajectoryDataset(relabelled_dir)
    with pytest.raises(ValueError, match="frames >= 2"):
        FrameHistory(data, 1, (FEATURES_KEY,))
    history = FrameHistory(data, 2, ("no_such_key",))
    batch = TensorDict({"index": torch.tensor([0, 1]), "no_such_key": torch.zeros(2, 1)}, [2])
    with pytest.raises(KeyError, match="no_such_key"):
        history(batch)
    storage = data.storage  # its key set is read once: later calls still check it
    assert storage.rows(torch.tensor([0, 1]), [FEATURES_KEY]).batch_size == (2,)
    with pytest.raises(KeyError, match="no_such_key"):
        storage.rows(torch.tensor([0]), ["no_such_key"])
    with pytest.raises(IndexError, match="storage row"):
        storage.rows(torch.tensor([len(storage)]), [FEATURES_KEY])


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["obs.policy_frames=0"], "obs.policy_frames must be >= 1"),
        (["obs=pixels", "obs.policy_frames=2"], "a pixel policy reads one frame"),
    ],
)
def test_bad_policy_frames_are_refused_naming_the_key(relabelled_dir, overrides, match):
    with pytest.raises(ValueError, match=match):
        validate(make_cfg(relabelled_dir, *overrides))


@pytest.mark.parametrize("agent", ["agent=crr", "agent=bc", "agent=crr_mc"])
def test_a_policy_with_history_trains_and_evaluates(tmp_path, relabelled_dir, agent):
    cfg = make_cfg(relabelled_dir, agent, "obs.policy_frames=2", "train.eval_every=6")
    _, stacked = build(cfg, tmp_path / "stacked")
    _, single = build(make_cfg(relabelled_dir, agent), tmp_path / "single")
    stacked_loc, single_loc = encoder_loc(stacked), encoder_loc(single)
    # each input over two steps, each step with the one-step statistics
    sizes = (22, 36, 15)  # features, proprio, hand_frame of lift
    assert single_loc.numel() == sum(sizes) and stacked_loc.numel() == 2 * sum(sizes)
    expected = torch.cat([part.repeat(2) for part in single_loc.split(sizes)])
    torch.testing.assert_close(stacked_loc, expected)
    summary = run_train(cfg, tmp_path / "run")
    assert [e["step"] for e in summary["evaluations"]] == [6, 12]
    saved = OmegaConf.load(tmp_path / "run" / RUN_CONFIG)
    assert saved.obs.policy_frames == 2


def test_one_frame_keeps_old_keys_and_old_runs_resume(tmp_path, relabelled_dir):
    """policy_frames=1 leaves the train stage's key as it was, and a run saved before the
    option existed resumes; another value is another key and refuses to resume."""
    one = make_cfg(relabelled_dir, "obs.policy_frames=1")
    assert policy_inputs(one) == {}
    assert policy_inputs(make_cfg(relabelled_dir, "obs.policy_frames=4")) == {"policy_frames": 4}
    run = tmp_path / "run"
    run_train(make_cfg(relabelled_dir, "train.steps=4"), run)
    saved = OmegaConf.to_container(OmegaConf.load(run / RUN_CONFIG))
    del saved["obs"]["policy_frames"]  # as the runs made before the option
    (run / RUN_CONFIG).write_text(json.dumps(saved))
    check_resumable(make_cfg(relabelled_dir, "train.steps=4", "resume=true"), run)
    with pytest.raises(Exception, match="obs.policy_frames"):
        check_resumable(make_cfg(relabelled_dir, "obs.policy_frames=2", "resume=true"), run)


def test_a_feature_policy_s_env_renders_nothing_and_runs_the_same_episodes(relabelled_dir):
    """obs.env=both with obs.policy=features: the evaluation env emits features only, and
    the same actions give the same features as the env that renders."""
    cfg = make_cfg(relabelled_dir, "obs=both", "obs.policy=features", "task.max_steps=50")
    schemas = validate(cfg)
    env = make_policy_env(schemas["task"], schemas["obs"], schemas["agent"], seed=5)
    assert not [key for key in env.observation_spec.keys() if str(key).startswith("pixels")]
    rendering = make_env("lift", obs="both", seed=5)
    generator = torch.Generator().manual_seed(1)
    actions = torch.rand(8, env.action_spec.shape[-1], generator=generator) * 2 - 1
    plain = env.rollout(8, Replay(actions), break_when_any_done=False)
    rendered = rendering.rollout(8, Replay(actions), break_when_any_done=False)
    env.close(), rendering.close()
    assert "pixels_front" in rendered.keys()
    for key in (FEATURES_KEY, PROPRIO_KEY):
        torch.testing.assert_close(plain.get(("next", key)), rendered.get(("next", key)))
