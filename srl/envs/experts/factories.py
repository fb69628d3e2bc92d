"""One expert factory per task, each configuring a generic expert with the task's geometry.

A factory takes the ``composer.Environment`` and reads privileged state from its task.
"""

from __future__ import annotations

import numpy as np
from dm_control import composer

from srl.envs.control import quat_to_mat, yaw_of
from srl.envs.experts.pick_place import PickPlaceExpert
from srl.envs.experts.place import ClearGraspPlaceExpert
from srl.envs.experts.push import PushExpert

# A Duplo brick's centre above its frame origin, and the rise of its grasp point.
_BRICK_CENTRE_Z = 0.0096


def _brick_grasp(brick):
    """Pinch a Duplo brick at its centre, closing along its short (x) side."""

    def grasp(physics):
        pos, quat = brick.get_pose(physics)
        rot = quat_to_mat(quat)
        return np.asarray(pos) + rot @ np.array([0.0, 0.0, _BRICK_CENTRE_Z]), rot[:2, 0]

    return grasp


def box(env: composer.Environment) -> PickPlaceExpert:
    task = env.task

    def goal(physics):
        pos, _ = task.box_frame(physics)
        # Release the brick ~1.5 cm above the wall tops and let it drop in, so the
        # fingers never enter the box.
        return np.array([pos[0], pos[1], task.box.wall_top + _BRICK_CENTRE_Z + 0.015]), None

    def walls(physics):
        pos, rot = task.box_frame(physics)
        o = task.box.outer_half
        corners = np.array([[i * o, j * o, 0.0] for i in (-1, 0, 1) for j in (-1, 0, 1)])
        return (pos + corners @ rot.T)[:, :2]

    return PickPlaceExpert(env, _brick_grasp(task.brick), goal, obstacles=walls, release_dz=0.0)


def stack_banana(env: composer.Environment) -> PickPlaceExpert:
    task = env.task

    def grasp(physics):
        pos, quat = task.banana.get_pose(physics)
        return np.asarray(pos), quat_to_mat(quat)[:2, 1]  # close across the banana's axis

    def goal(physics):
        base_pos, base_quat = task.base.get_pose(physics)
        rot = quat_to_mat(base_quat)
        height = task.BASE_HALF[2] + task.BANANA_RADIUS + 0.005
        # Lay the banana along the base's long (x) side: close along the base's y.
        return np.asarray(base_pos) + rot @ np.array([0.0, 0.0, height]), yaw_of(rot[:2, 1])

    def base(physics):
        return np.asarray(task.base.get_pose(physics)[0])[None, :2]

    return PickPlaceExpert(env, grasp, goal, obstacles=base, grasp_dz=0.008, release_dz=0.0)


def slide(env: composer.Environment) -> PushExpert:
    return PushExpert(env)


def lift(env: composer.Environment) -> PickPlaceExpert:
    return PickPlaceExpert(env, _brick_grasp(env.task._prop), None, lift_z=0.45)


def place_cradle(env: composer.Environment) -> ClearGraspPlaceExpert:
    task = env.task

    def goal(physics):
        target = physics.bind(task._pedestal.target_site).xpos.copy()
        target[2] += 0.012 + _BRICK_CENTRE_Z
        return target, None

    def pedestal(physics):
        # The column and the cradle spheres: the brick often lies right beside them.
        return task._pedestal.mjcf_model.find_all("geom")

    return ClearGraspPlaceExpert(env, task._prop, goal, pedestal, centre_z=_BRICK_CENTRE_Z)


def insertion(env: composer.Environment):
    from srl.envs.experts.insertion import make_insertion_expert

    return make_insertion_expert(env)
