"""The ``insertion`` task: success detection in staged states, start states, features."""

from __future__ import annotations

import numpy as np
import pytest
from dm_control.manipulation.shared import workspaces

from srl.envs import make_env
from srl.envs.control import quat_to_mat, yaw_of, yaw_quat
from srl.envs.tasks.insertion import BRICK_CENTRE_Z, BRICK_HEIGHT, Insertion
from tests.envs.helpers import move_tcp, park_arm, settle

# Height of the studs above the base's top face: a brick placed this much higher rests
# on the stud tops.
STUD_HEIGHT = 0.0047


@pytest.fixture(scope="module")
def env():
    env = make_env("insertion", obs="features", seed=0)
    yield env
    env.close()


def place_brick(env, offset=(0.0, 0.0, 0.0), yaw: float = 0.0, base_xy=None) -> None:
    """Resets, parks the arm, and puts the top brick ``offset`` (base frame) from seated.

    ``base_xy`` moves the base there first, with zero yaw.
    """
    env.reset()
    task, physics = env.task, env.physics
    if base_xy is not None:
        task.base.set_pose(physics, position=(*base_xy, 0.0), quaternion=(1.0, 0.0, 0.0, 0.0))
    park_arm(env)
    pos, rot = task.base_frame(physics)
    position = pos + rot @ (np.array([0.0, 0.0, BRICK_HEIGHT]) + np.asarray(offset))
    task.brick.set_pose(physics, position=position, quaternion=yaw_quat(yaw_of(rot[:, 0]) + yaw))
    task.brick.set_velocity(physics, velocity=np.zeros(3), angular_velocity=np.zeros(3))


def test_features_hold_the_brick_and_the_base_targets(env):
    env.reset()
    task, physics = env.task, env.physics
    assert isinstance(task, Insertion)
    assert list(task.props) == [task.brick]  # the base is fixed, not a free prop
    assert env.observation_spec["features"].shape == (16 + 2 * 6,)
    top, yaw_point = task.target_points(physics)
    pos, rot = task.base_frame(physics)
    np.testing.assert_allclose(top, pos + [0.0, 0.0, BRICK_HEIGHT], atol=1e-6)
    np.testing.assert_allclose(yaw_point - top, rot[:, 1] * 0.0318, atol=1e-6)


def test_start_is_unsolved_with_the_brick_clear_of_the_base(env):
    for _ in range(5):
        env.reset()
        task, physics = env.task, env.physics
        assert not env.success_now()
        assert task.stud_to_hole_distance(physics) > 0.05
        pos, rot = task.base_frame(physics)
        brick_pos, brick_quat = task.brick.get_pose(physics)
        local = rot.T @ (np.asarray(brick_pos) - pos)
        assert np.max(np.abs(local[:2])) > Insertion.MIN_START_GAP - 1e-3
        assert quat_to_mat(brick_quat)[2, 2] > 0.99  # upright on the table
        assert np.all(np.abs(pos[:2]) <= 0.1)  # base inside the workspace


@pytest.mark.parametrize("half_turn", [False, True])
def test_seated_brick_is_a_success(env, half_turn):
    place_brick(env, yaw=np.pi if half_turn else 0.0)  # it seats either way round
    settle(env, 10)
    task, physics = env.task, env.physics
    assert task.stud_to_hole_distance(physics) <= task.CLICK_DISTANCE
    assert env.success_now()


def test_brick_on_the_stud_tops_is_not_a_success(env):
    place_brick(env, offset=(0.0, 0.0, STUD_HEIGHT + 0.0003))
    settle(env, 10)
    task, physics = env.task, env.physics
    # At rest on the studs, partly over them, but not clicked.
    assert task.at_rest(physics, task.brick)
    assert 2e-3 < task.stud_to_hole_distance(physics) < 1e-2
    assert not env.success_now()


def test_brick_offset_by_one_stud_is_not_a_success(env):
    place_brick(env, offset=(0.0, 0.016, STUD_HEIGHT + 0.0003))
    settle(env, 10)
    assert env.task.stud_to_hole_distance(env.physics) > 0.02
    assert not env.success_now()


def test_moving_brick_is_not_a_success(env):
    place_brick(env)
    settle(env, 10)
    assert env.success_now()
    env.task.brick.set_velocity(env.physics, velocity=np.array([0.0, 0.0, 0.1]))
    assert not env.success_now()


def test_brick_pressed_by_the_hand_is_not_a_success(env):
    place_brick(env, base_xy=(0.0, 0.0))  # where the IK below converges
    settle(env, 30, fingers=5.0)  # close the fingers, away from the brick
    assert env.success_now()
    task, physics = env.task, env.physics
    centre = task.brick.get_pose(physics)[0] + np.array([0.0, 0.0, BRICK_CENTRE_Z])
    # The closed fingertips on the brick's top face: clicked, but not let go of.
    move_tcp(env, centre + [0.0, 0.0, 0.014], workspaces.DOWN_QUATERNION)
    assert task.clicked(physics)
    assert task.robot_touches(physics, task.brick)
    assert not env.success_now()
