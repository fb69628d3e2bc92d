"""Ground-truth success per task: driven into a solved state and into unsolved ones."""

from __future__ import annotations

import numpy as np
import pytest
from dm_control.manipulation.shared import workspaces

from srl.envs import make_env
from srl.envs.control import yaw_quat
from tests.envs.helpers import move_tcp, park_arm, settle, yaw_of_quat


@pytest.fixture(scope="module")
def envs():
    made = {}

    def get(task):
        if task not in made:
            made[task] = make_env(task, obs="features", seed=0)
        made[task].reset()
        return made[task]

    yield get
    for env in made.values():
        env.close()


@pytest.mark.parametrize("task", ["box", "slide", "stack_banana", "lift", "place_cradle"])
def test_initial_state_is_not_a_success(envs, task):
    env = envs(task)
    for _ in range(3):
        env.reset()
        assert not env.success_now()


def test_box_brick_resting_inside_is_success(envs):
    env = envs("box")
    task, physics = env.task, env.physics
    park_arm(env)
    pos, rot = task.box_frame(physics)
    yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
    task.brick.set_pose(
        physics, position=pos + [0, 0, task.box.floor_top + 1e-3], quaternion=yaw_quat(yaw)
    )
    settle(env)
    assert env.success_now()
    # Resting on top of a wall is not inside.
    wall = pos + rot[:, 0] * (task.box.inner_half + 0.004)
    task.brick.set_pose(physics, position=wall + [0, 0, task.box.wall_top + 1e-3])
    physics.forward()
    assert not env.success_now()


def test_box_brick_held_inside_is_not_success(envs):
    env = envs("box")
    task, physics = env.task, env.physics
    pos, rot = task.box_frame(physics)
    task.brick.set_pose(physics, position=pos + [0, 0, task.box.floor_top + 1e-3])
    park_arm(env)
    settle(env, 30, fingers=5.0)  # close the fingers, away from the brick
    settle(env, 25)
    assert env.success_now()
    # Press the closed fingertips onto the brick's top: in contact, so not released.
    move_tcp(env, task.brick_centre(physics) + [0, 0, 0.005], workspaces.DOWN_QUATERNION)
    assert task.robot_touches(physics, task.brick)
    assert not env.success_now()


def test_slide_puck_on_target(envs):
    env = envs("slide")
    task, physics = env.task, env.physics
    park_arm(env)
    target = task.target_position(physics)
    task.puck.set_pose(physics, position=[target[0], target[1], task.PUCK_HALF_HEIGHT + 1e-4])
    settle(env)
    assert env.success_now()
    offset = target + [task.TARGET_RADIUS + 0.01, 0, task.PUCK_HALF_HEIGHT]
    task.puck.set_pose(physics, position=offset)
    physics.forward()
    assert not env.success_now()


def test_slide_lifting_the_puck_forfeits_the_episode(envs):
    env = envs("slide")
    task, physics = env.task, env.physics
    park_arm(env)
    target = task.target_position(physics)
    task.puck.set_pose(physics, position=[target[0], target[1], 0.1])  # lifted 8.5 cm
    settle(env, 1)
    task.puck.set_pose(physics, position=[target[0], target[1], task.PUCK_HALF_HEIGHT + 1e-4])
    settle(env)
    assert not env.success_now()


def test_stack_banana_on_base(envs):
    env = envs("stack_banana")
    task, physics = env.task, env.physics
    park_arm(env)
    base_pos, base_quat = task.base.get_pose(physics)
    top = np.asarray(base_pos) + [0, 0, task.BASE_HALF[2] + task.BANANA_RADIUS + 1e-3]
    task.banana.set_pose(physics, position=top, quaternion=yaw_quat(yaw_of_quat(base_quat)))
    settle(env)
    assert env.success_now()
    # Next to the base, on the table.
    side = np.asarray(base_pos) + [0.0, 0.0, 0.0]
    side[:2] += 0.09
    side[2] = task.BANANA_RADIUS + 1e-4
    task.banana.set_pose(physics, position=side)
    settle(env, 5)
    assert not env.success_now()


def test_lift_brick_high_is_success(envs):
    env = envs("lift")
    task, physics = env.task, env.physics
    park_arm(env)
    task._prop.set_pose(physics, position=[0.0, 0.0, 0.34])
    physics.forward()
    assert env.success_now()
    task._prop.set_pose(physics, position=[0.0, 0.0, 0.2])
    physics.forward()
    assert not env.success_now()


def test_place_cradle_needs_the_hand_away(envs):
    env = envs("place_cradle")
    task, physics = env.task, env.physics
    target = physics.bind(task._pedestal.target_site).xpos.copy()
    task._prop.set_pose(physics, position=target)
    move_tcp(env, target + [0.0, 0.0, 0.08])  # placed, but the hand hovers over it
    assert not env.success_now()
    park_arm(env)
    task._prop.set_pose(physics, position=target)
    physics.forward()
    assert env.success_now()
