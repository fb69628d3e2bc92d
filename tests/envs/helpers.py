"""Helpers that drive the simulator of a JacoEnv directly, for success-detection tests."""

from __future__ import annotations

import numpy as np
from dm_control.utils import inverse_kinematics

from srl.envs.control import quat_to_mat


def move_tcp(env, position, quaternion=None) -> None:
    """Puts the pinch site at ``position`` (m), optionally oriented, by arm-joint IK."""
    task, physics = env.task, env.physics
    result = inverse_kinematics.qpos_from_site_pose(
        physics,
        task.hand.tool_center_point.full_identifier,
        target_pos=np.asarray(position, dtype=float),
        target_quat=None if quaternion is None else np.asarray(quaternion, dtype=float),
        joint_names=[joint.full_identifier for joint in task.arm.joints],
        inplace=True,
    )
    assert result.success, "IK failed to move the hand away"
    physics.forward()


def park_arm(env) -> None:
    """Moves the hand high above the workspace, far from every prop."""
    move_tcp(env, (0.0, 0.3, 0.45))


def settle(env, steps: int = 25, fingers: float = 0.0) -> None:
    """Steps the simulator with the arm holding still and the given finger command."""
    action = np.r_[np.zeros(6), np.full(3, fingers)]
    for _ in range(steps):
        env.composer_env.step(action)


def yaw_of_quat(quat) -> float:
    rot = quat_to_mat(quat)
    return float(np.arctan2(rot[1, 0], rot[0, 0]))
