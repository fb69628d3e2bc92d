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
# Half sizes of a Duplo brick's box about that centre (x is the short side), studs included.
_BRICK_HALF = (0.016, 0.032, 0.012)


def _brick_grasp(brick):
    """Pinch a Duplo brick at its centre, closing along its short (x) side."""

    def grasp(physics):
        centre, rot = _brick_frame(brick)(physics)
        return centre, rot[:2, 0]

    return grasp


def _brick_frame(brick):
    """A Duplo brick's bounding-box centre and axes."""

    def frame(physics):
        pos, quat = brick.get_pose(physics)
        rot = quat_to_mat(quat)
        return np.asarray(pos) + rot @ np.array([0.0, 0.0, _BRICK_CENTRE_Z]), rot

    return frame


#: Slope of the box expert's approach and carry funnels (m of height per m off).
BOX_FUNNEL = 4.0


def box(env: composer.Environment) -> ClearGraspPlaceExpert:
    task = env.task

    def goal(physics):
        pos, _ = task.box_frame(physics)
        # Release the brick ~1.5 cm above the wall tops and let it drop in, so the
        # fingers never enter the box.
        return np.array([pos[0], pos[1], task.box.wall_top + _BRICK_CENTRE_Z + 0.015]), None

    def walls(physics):
        # A brick close to the box puts a finger on a wall top unless the grasp avoids it.
        return task.box.mjcf_model.find_all("geom")

    return ClearGraspPlaceExpert(
        env, _brick_frame(task.brick), goal, walls, half_extents=_BRICK_HALF, release_dz=0.0,
        funnel=BOX_FUNNEL,
    )  # fmt: skip


def stack_banana(env: composer.Environment) -> ClearGraspPlaceExpert:
    task = env.task
    radius, half_length = task.BANANA_RADIUS, task.BANANA_HALF_LENGTH

    def frame(physics):
        # The capsule is symmetric about its axis (body x) and may have rolled, so build
        # the frame from that axis alone: y, the closing axis, is horizontal across it.
        pos, quat = task.banana.get_pose(physics)
        x = quat_to_mat(quat)[:, 0] * np.array([1.0, 1.0, 0.0])
        x /= max(np.linalg.norm(x), 1e-9)
        z = np.array([0.0, 0.0, 1.0])
        return np.asarray(pos), np.stack([x, np.cross(z, x), z], axis=1)

    def goal(physics):
        base_pos, base_quat = task.base.get_pose(physics)
        rot = quat_to_mat(base_quat)
        height = task.BASE_HALF[2] + radius + 0.005
        # Lay the banana along the base's long (x) side: close along the base's y.
        return np.asarray(base_pos) + rot @ np.array([0.0, 0.0, height]), yaw_of(rot[:2, 1])

    def base(physics):
        return task.base.mjcf_model.find_all("geom")

    return ClearGraspPlaceExpert(
        env,
        frame,
        goal,
        base,
        half_extents=(half_length + radius, radius, radius),
        axes=(1,),  # only across the banana
        grasp_dz=0.008,
        release_dz=0.0,
    )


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

    return ClearGraspPlaceExpert(
        env, _brick_frame(task._prop), goal, pedestal, half_extents=_BRICK_HALF
    )


def insertion(env: composer.Environment):
    from srl.envs.experts.insertion import make_insertion_expert

    return make_insertion_expert(env)
