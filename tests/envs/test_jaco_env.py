"""JacoEnv as a TorchRL env: specs, layout, seeding, endings, the expert, bad input."""

from __future__ import annotations

import functools
import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from srl.envs import PAPER_TASKS, TASKS, ExpertPolicy, JacoEnv, layout, make_env
from srl.envs.layout import PROPRIO_DIM


@pytest.mark.parametrize("task", sorted(TASKS))
def test_specs_pass_torchrl_checks_with_features(task):
    env = make_env(task, obs="features", seed=0)
    check_env_specs(env)
    td = env.reset()
    assert td["proprio"].shape == (PROPRIO_DIM,) and td["proprio"].dtype == torch.float32
    assert td["features"].shape == env.observation_spec["features"].shape
    assert "pixels_front" not in td.keys()
    env.close()


@pytest.mark.parametrize("task", sorted(TASKS))
def test_observations_follow_the_layout(task):
    env = make_env(task, obs="both", seed=0, image_size=16)
    spec = env.observation_spec
    assert set(layout.OBS_KEYS["both"]) <= set(spec.keys())
    for key in layout.PIXEL_KEYS:
        assert spec[key].shape == (16, 16, 3)
    assert spec[layout.PROPRIO_KEY].shape == (layout.PROPRIO_DIM,)
    size = layout.features_dim(env.num_props, env.num_goals)
    assert env.num_props >= 1 and spec[layout.FEATURES_KEY].shape == (size,)
    td = env.reset()
    data = env.physics.data
    # the slices the hand-frame terms read hold what the layout says they hold
    hand = td["proprio"][layout.PROPRIO_HAND_ROTATION].double()
    np.testing.assert_allclose(hand.numpy(), data.site_xmat[env._tcp], atol=1e-6)
    features, grips = td["features"], []
    for i, qadr in enumerate(env._prop_qpos):
        prop = features[layout.PROP_FEATURES * i : layout.PROP_FEATURES * (i + 1)]
        quat = data.qpos[qadr + 3 : qadr + 7]
        np.testing.assert_allclose(prop[layout.PROP_QUATERNION].numpy(), quat, atol=1e-6)
        grips.append(prop[:3] - prop[layout.PROP_GRIP])
    for start in range(layout.PROP_FEATURES * env.num_props, size, layout.GOAL_FEATURES):
        goal = features[start : start + layout.GOAL_FEATURES]
        grips.append(goal[:3] - goal[layout.GOAL_GRIP])
    # every grip-point vector is measured from the same grip point
    torch.testing.assert_close(torch.stack(grips), grips[0].expand(len(grips), 3))
    env.close()


def test_pixels_are_two_hwc_uint8_cameras_that_see_different_things():
    env = make_env("box", obs="both", seed=0)
    check_env_specs(env)
    td = env.rollout(3)
    for key in ("pixels_front", "pixels_hand"):
        frames = td["next", key]
        assert frames.shape == (3, 64, 64, 3) and frames.dtype == torch.uint8
        assert frames.float().std() > 5  # a rendered scene, not a blank buffer
    assert not torch.equal(td["next", "pixels_front"], td["next", "pixels_hand"])
    env.close()


def test_image_size_is_configurable():
    env = make_env("lift", obs="pixels", seed=0, image_size=32)
    assert env.reset()["pixels_hand"].shape == (32, 32, 3)
    env.close()


def test_same_seed_same_first_observation_and_rollout():
    actions = torch.rand(30, 9, generator=torch.Generator().manual_seed(0)) * 2 - 1

    def rollout(env, seed):
        env.set_seed(seed)
        td = env.reset()
        out = [td["pixels_front"].clone()]
        for a in actions:
            td["action"] = a * env.action_spec.space.high
            td = env.step(td)["next"]
            out.append(td["pixels_front"].clone())
            out.append(td["proprio"].clone())
        return out

    env = make_env("stack_banana", obs="pixels", seed=0)
    first = rollout(env, 7)
    env.rollout(50)  # play on, so that a stale state would show
    again = rollout(env, 7)
    other = make_env("stack_banana", obs="pixels", seed=7)
    fresh = [other.reset()["pixels_front"]]
    assert all(torch.equal(a, b) for a, b in zip(first, again, strict=True))
    assert torch.equal(first[0], fresh[0])
    assert not torch.equal(rollout(env, 8)[0], first[0])
    env.close()
    other.close()


def test_reward_is_success_and_episode_ends_20_steps_after_solved():
    env = make_env("lift", obs="features", seed=0, expert=True)
    td = env.rollout(400, ExpertPolicy(env.action_spec))
    nxt = td["next"]
    solved_at = env.tracker.solved_at
    assert solved_at is not None
    assert td.shape[0] == solved_at + 20
    assert nxt["terminated"][-1].item() and not nxt["truncated"][-1].item()
    assert not nxt["done"][:-1].any()
    assert torch.equal(nxt["reward"], nxt["success"].float())
    # Solved means the success held for the 5 steps before it.
    assert nxt["success"][solved_at - 5 : solved_at].all()
    assert not nxt["solved"][: solved_at - 1].any() and nxt["solved"][solved_at - 1 :].all()
    env.close()


def test_unsolved_episode_is_truncated_at_400_steps():
    env = make_env("slide", obs="features", seed=0)
    td = env.rollout(1000, lambda td: td.set("action", torch.zeros(9)))
    assert td.shape[0] == 400
    assert td["next", "truncated"][-1].item() and not td["next", "terminated"][-1].item()
    assert td["next", "reward"].sum() == 0
    env.close()


def test_episode_limits_are_configurable():
    env = make_env("slide", obs="features", seed=0, max_steps=30)
    assert env.rollout(1000).shape[0] == 30
    env.close()


@pytest.mark.parametrize("task", sorted(TASKS))
def test_expert_solves_a_few_episodes(task):
    env = make_env(task, obs="features", seed=0, expert=True)
    policy = ExpertPolicy(env.action_spec)
    solved = 0
    for _ in range(2):
        td = env.rollout(400, policy)
        solved += bool(td["next", "solved"][-1])
    assert solved == 2
    env.close()


def test_expert_policy_noise_is_seeded_and_bounded():
    env = make_env("lift", obs="features", seed=0, expert=True)
    td = env.reset()
    a = ExpertPolicy(env.action_spec, noise=0.5, seed=1)(td.clone())["action"]
    b = ExpertPolicy(env.action_spec, noise=0.5, seed=1)(td.clone())["action"]
    assert torch.equal(a, b) and not torch.equal(a, td["expert_action"])
    assert env.action_spec.is_in(a)
    with pytest.raises(KeyError, match="expert=True"):
        ExpertPolicy(env.action_spec)(make_env("lift", obs="features").reset())
    env.close()


def test_paper_tasks_are_registered():
    assert set(PAPER_TASKS) <= set(TASKS)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"task": "stack"}, "Unknown task 'stack'.*box, insertion"),
        ({"task": "box", "obs": "rgb"}, "obs must be one of"),
        ({"task": "box", "image_size": 0}, "image_size must be a positive integer"),
        ({"task": "box", "image_size": -64}, "image_size must be a positive integer"),
        ({"task": "box", "max_steps": 0}, "max_steps"),
    ],
)
def test_bad_arguments_fail_at_construction_with_what_to_do(kwargs, match):
    with pytest.raises(ValueError, match=match):
        JacoEnv(**kwargs)


_BUILD = "from srl.envs import make_env; make_env('lift', obs='pixels')"


@pytest.mark.parametrize(
    "backend, expect",
    [("vulkan", "MUJOCO_GL='vulkan' is not a MuJoCo rendering backend"),
     ("glfw", "Rendering the cameras failed with MUJOCO_GL='glfw'")],
)  # fmt: skip
def test_unusable_gl_backend_fails_with_the_fix(backend, expect):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "PYOPENGL_PLATFORM")}
    env["MUJOCO_GL"] = backend
    proc = subprocess.run(
        [sys.executable, "-c", _BUILD], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode != 0
    assert "RenderingUnavailableError" in proc.stderr and expect in proc.stderr
    assert "libosmesa6" in proc.stderr and "MUJOCO_GL" in proc.stderr


def test_parallel_env_with_spawned_workers():
    from torchrl.envs import ParallelEnv

    fns = [functools.partial(make_env, "lift", obs="pixels", seed=i) for i in range(2)]
    penv = ParallelEnv(2, fns, mp_start_method="spawn")
    try:
        td = penv.rollout(4, break_when_any_done=False)
        assert td["next", "pixels_front"].shape == (2, 4, 64, 64, 3)
        # Two seeds, two different scenes.
        assert not torch.equal(td["pixels_front"][0, 0], td["pixels_front"][1, 0])
    finally:
        penv.close()


def test_multiprocess_collector_runs_the_expert_in_its_workers():
    from torchrl.collectors import MultiSyncCollector

    fns = [
        functools.partial(make_env, "lift", obs="features", seed=i, expert=True) for i in range(2)
    ]
    spec = make_env("lift", obs="features", expert=True).action_spec
    collector = MultiSyncCollector(
        fns, ExpertPolicy(spec), frames_per_batch=100, total_frames=200, cat_results="stack"
    )
    try:
        batches = list(collector)
    finally:
        collector.shutdown()
    assert sum(b.numel() for b in batches) == 200
    batch = batches[-1]
    assert torch.equal(batch["action"], batch["expert_action"])


def test_proprio_and_features_read_the_simulator():
    """proprio has the finger velocities; features' relative vectors start at the grip point."""
    env = make_env("lift", obs="features", seed=0)
    td = env.rollout(5, break_when_any_done=False)[-1]["next"]
    physics, task = env.composer_env.physics, env.composer_env.task
    fingers = physics.bind(task.hand.joints)
    proprio = td["proprio"].double().numpy()
    assert np.allclose(proprio[18:21], fingers.qpos, atol=1e-5)
    assert np.allclose(proprio[21:24], fingers.qvel, atol=1e-4)
    tcp = physics.bind(task.hand.tool_center_point).xpos
    grip = physics.bind(task.hand.grip_site).xpos.copy()
    grip[2] = tcp[2]  # on the hand's centre line, at the pinch height
    assert np.allclose(proprio[24:27], tcp, atol=1e-5)
    features = td["features"].double().numpy()
    assert np.allclose(features[13:16], features[:3] - grip, atol=1e-5)
    assert np.allclose(features[19:22], features[16:19] - grip, atol=1e-5)
    # The grip point is ~1.5 cm from the pinch site: the vectors would differ by that.
    assert np.linalg.norm((grip - tcp)[:2]) > 0.01
