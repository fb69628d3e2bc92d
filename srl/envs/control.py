"""Resolved-rate Cartesian control of the Jaco pinch site in joint-velocity space.

The scripted experts steer the tool centre point (TCP, the pinch site) with P-control of
its pose, mapped to the 6 arm joint velocities through a damped least-squares Jacobian
inverse and scaled into the action bounds, so experts emit the env's own 9-D actions.
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import composer


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """(4,) wxyz quaternion -> (3, 3) rotation matrix."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def yaw_quat(yaw: float) -> np.ndarray:
    """Rotation about the world z axis as a wxyz quaternion."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def yaw_of(v: np.ndarray) -> float:
    """Heading of the xy part of ``v``."""
    return float(np.arctan2(v[1], v[0]))


def down_rotation(x_axis: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
    """TCP orientation pointing down, with the finger-closing axis (TCP x) along ``x_axis``.

    The grasp is symmetric under a 180 degree yaw, so with ``current`` the sign closest to
    the current orientation is chosen.
    """
    x = np.array([x_axis[0], x_axis[1], 0.0])
    x /= np.linalg.norm(x)
    if current is not None and np.dot(x, current[:, 0]) < 0:
        x = -x
    z = np.array([0.0, 0.0, -1.0])
    return np.stack([x, np.cross(z, x), z], axis=1)


class CartesianController:
    """Maps a desired TCP pose to arm joint velocities within the action bounds.

    Args:
        env: the composer environment whose task has ``arm`` and ``hand``.
        damping: damped least-squares regulariser.
        vmax: linear speed limit of the TCP (m/s).
        wmax: angular speed limit (rad/s).
        kp: position gain (1/s).
        kr: orientation gain (1/s).
    """

    def __init__(
        self,
        env: composer.Environment,
        *,
        damping: float = 1e-2,
        vmax: float = 0.3,
        wmax: float = 1.5,
        kp: float = 6.0,
        kr: float = 4.0,
    ) -> None:
        self.env = env
        self.damping, self.vmax, self.wmax, self.kp, self.kr = damping, vmax, wmax, kp, kr
        spec = env.action_spec()
        self.low, self.high = spec.minimum.astype(float), spec.maximum.astype(float)

    def refresh(self) -> None:
        """Looks up model ids; call after every reset (ids change if the model recompiles)."""
        physics, task = self.env.physics, self.env.task
        self.physics = physics
        self.tcp_id = physics.model.name2id(task.hand.tool_center_point.full_identifier, "site")
        self.grip_id = physics.model.name2id(task.hand.grip_site.full_identifier, "site")
        self.dofs = physics.bind(task.arm.joints).dofadr.astype(int)
        nv = physics.model.nv
        self._jacp, self._jacr = np.zeros((3, nv)), np.zeros((3, nv))

    def tcp(self) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) and rotation matrix (3, 3)."""
        data = self.physics.data
        return data.site_xpos[self.tcp_id].copy(), data.site_xmat[self.tcp_id].reshape(3, 3).copy()

    def grip_offset(self) -> np.ndarray:
        """Pinch site minus grip site, (3,) with z = 0.

        The pinch site sits ~1.5 cm off the hand's centre line, so xy goals are expressed
        for the grip site by adding this offset.
        """
        data = self.physics.data
        offset = data.site_xpos[self.tcp_id] - data.site_xpos[self.grip_id]
        offset[2] = 0.0
        return offset

    def arm_action(
        self, target_pos: np.ndarray, target_rot: np.ndarray, vmax: float | None = None
    ) -> tuple[np.ndarray, float, float]:
        """Joint velocities (6,) toward the target pose, and the position/orientation errors."""
        pos, rot = self.tcp()
        v = self.kp * (target_pos - pos)
        v = _clip_norm(v, self.vmax if vmax is None else vmax)
        err = 0.5 * sum(np.cross(rot[:, i], target_rot[:, i]) for i in range(3))
        w = _clip_norm(self.kr * err, self.wmax)
        mujoco.mj_jacSite(
            self.physics.model.ptr, self.physics.data.ptr, self._jacp, self._jacr, self.tcp_id
        )
        jac = np.vstack([self._jacp[:, self.dofs], self._jacr[:, self.dofs]])  # (6, 6)
        dq = jac.T @ np.linalg.solve(jac @ jac.T + self.damping * np.eye(6), np.concatenate([v, w]))
        scale = np.max(np.abs(dq) / self.high[:6])
        if scale > 1:
            dq /= scale
        return dq, float(np.linalg.norm(target_pos - pos)), float(np.linalg.norm(err))


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = np.linalg.norm(v)
    return v * (limit / n) if n > limit else v
