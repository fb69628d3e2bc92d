"""The box expert's funnel: its approach and carry are functions of the current state."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from srl.envs import ExpertPolicy, make_env
from srl.envs.experts import factories
from srl.envs.experts.place import ClearGraspPlaceExpert
from tests.envs.helpers import move_tcp


def test_funnel_height_is_a_cone_clipped_at_its_top():
    height = ClearGraspPlaceExpert._funnel_height
    assert height(0.0, 4.0, 0.1) == 0.0
    assert height(0.003, 4.0, 0.1) == 0.0
    assert height(0.013, 4.0, 0.1) == pytest.approx(0.04)
    assert height(0.5, 4.0, 0.1) == 0.1
    values = [height(m, 4.0, 0.1) for m in np.linspace(0, 0.1, 50)]
    assert np.all(np.diff(values) >= 0)


def test_only_the_box_expert_uses_the_funnel():
    for task, funnel in (("box", factories.BOX_FUNNEL), ("place_cradle", None)):
        env = make_env(task, obs="features", seed=0, expert=True)
        assert env.expert.funnel == funnel
        env.close()


def test_box_approach_is_memoryless():
    """A fresh expert, reset in any state of the running expert's approach, acts the same.

    This is what a memoryless policy can imitate: the phased approach hovered, then
    descended, so the same state got "hover" or "descend" depending on the past.
    """
    env = make_env("box", obs="features", seed=3, expert=True)
    fresh = factories.box(env.composer_env)
    td = env.reset()
    compared = 0
    for t in range(200):
        if env.expert.phase != "approach":
            break
        if t % 5 == 0 and t > 0:
            fresh.reset()  # plans from this state, in phase "approach"
            assert (fresh.plan.axis, fresh.plan.sign) == (
                env.expert.plan.axis,
                env.expert.plan.sign,
            )
            np.testing.assert_allclose(fresh.act(), td["expert_action"].numpy(), atol=1e-5)
            compared += 1
        td["action"] = td["expert_action"]
        td = env.step(td)["next"]
    assert compared >= 5
    assert env.expert.phase == "close"
    env.close()


def test_box_expert_rises_when_pushed_off_its_descent():
    """Knocked 3 cm sideways near the bottom of its descent, the hand goes back up."""
    env = make_env("box", obs="features", seed=3, expert=True)
    td = env.reset()
    expert = env.expert
    for _ in range(200):
        target, _ = expert._pose(env.physics, expert.plan)
        if np.linalg.norm(expert.ctl.tcp()[0] - target) < 0.02:
            break
        td["action"] = td["expert_action"]
        td = env.step(td)["next"]
    assert expert.phase == "approach"
    tcp, rot = expert.ctl.tcp()
    side = rot[:, 1] * np.array([1.0, 1.0, 0.0])  # along the brick, away from the fingers
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.reshape(-1))
    move_tcp(env, tcp + 0.03 * side / np.linalg.norm(side), quat)
    dq = expert.act()[:6]
    jacp = np.zeros((3, env.physics.model.nv))
    mujoco.mj_jacSite(env.physics.model.ptr, env.physics.data.ptr, jacp, None, expert.ctl.tcp_id)
    assert expert.phase == "approach"
    assert (jacp[:, expert.ctl.dofs] @ dq)[2] > 0.05  # m/s up
    env.close()


def test_box_expert_still_solves_with_noise():
    env = make_env("box", obs="features", seed=1, expert=True)
    policy = ExpertPolicy(env.action_spec, noise=0.1, seed=0)
    with torch.no_grad():
        solved = sum(bool(env.rollout(400, policy)["next", "solved"][-1]) for _ in range(3))
    assert solved == 3
    env.close()


def _wrist_rate(env, yaw_offset: float) -> tuple[float, float]:
    """The box expert's commanded yaw rate (rad/s) with the hand ``yaw_offset`` from its
    planned grasp yaw, and the chosen plan's sign."""
    expert = env.expert
    _, target_rot = expert._pose(env.physics, expert.plan)
    yaw = np.arctan2(target_rot[1, 0], target_rot[0, 0]) + yaw_offset
    x = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    rot = np.stack([x, np.cross([0.0, 0.0, -1.0], x), [0.0, 0.0, -1.0]], axis=1)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.reshape(-1))
    move_tcp(env, expert.ctl.tcp()[0], quat)
    expert.phase, expert.t_phase = "approach", 1
    dq = expert.act()[:6]
    jacr = np.zeros((3, env.physics.model.nv))
    mujoco.mj_jacSite(env.physics.model.ptr, env.physics.data.ptr, None, jacr, expert.ctl.tcp_id)
    return float((jacr[:, expert.ctl.dofs] @ dq)[2]), expert.plan.sign


def test_box_wrist_command_is_continuous_where_the_grasp_twins_swap():
    """A quarter turn from the grasp yaw the two half-turn twins are equally near: the
    wrist command fades to zero there instead of jumping from one full turn to the other,
    and the hand keeps turning the way it has drifted."""
    env = make_env("box", obs="features", seed=3, expert=True)
    env.reset()
    assert env.expert._mirror is not None  # both twins clear in this episode
    sign = env.expert.plan.sign
    fast, _ = _wrist_rate(env, np.deg2rad(45))
    below, sign_below = _wrist_rate(env, np.deg2rad(88))
    above, sign_above = _wrist_rate(env, np.deg2rad(92))
    assert abs(fast) > 0.8  # the phased expert's sin(d) law: ~1.5 rad/s at 88 deg too
    assert abs(below) < 0.25 and abs(above) < 0.25
    assert np.sign(below) == np.sign(fast) == -np.sign(above)  # back to the nearer twin
    assert sign_below == sign and sign_above == -sign
    env.close()


@pytest.mark.parametrize("task", ["stack_banana", "box"])
def test_the_hand_cloud_does_not_depend_on_the_episode_it_was_first_computed_in(task):
    """The expert caches its hand's collision points (TCP frame) across episodes: made in
    whichever episode came first, they must be the same bytes, or a generation resumed at
    another episode writes other expert actions than one that never stopped."""
    env = make_env(task, obs="features", seed=0, expert=True)
    expert = env.expert
    open_q = expert.open_qs[0]
    td = env.reset()
    first = expert._hand_cloud(open_q)
    for _ in range(30):  # the arm elsewhere, the fingers moved
        td["action"] = td["expert_action"]
        td = env.step(td)["next"]
    expert._clouds = {}  # as a fresh worker has it
    again = expert._hand_cloud(open_q)
    env.close()
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
