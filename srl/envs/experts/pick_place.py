"""Pick-and-place expert: approach, descend, close, lift, carry, lower, release, retreat."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from dm_control import composer

from srl.envs.control import down_rotation, yaw_of
from srl.envs.experts.base import FINGERS_CLOSE, FINGERS_OPEN, Expert

GraspFn = Callable[[object], tuple[np.ndarray, np.ndarray]]
GoalFn = Callable[[object], tuple[np.ndarray, float | None]]
ObstaclesFn = Callable[[object], np.ndarray]


class PickPlaceExpert(Expert):
    """Grasps a prop from above and releases it at a goal.

    Args:
        env: the composer environment.
        grasp: ``physics -> (grasp point (3,), closing axis (2,))``: where to pinch the
            prop and the horizontal axis the fingers close along.
        goal: ``physics -> (goal for the grasp point (3,), closing-axis yaw or None)``.
            ``None`` as the goal (the function itself) means lift only.
        obstacles: ``physics -> (k, 2)`` points the fingers should keep away from when
            choosing between the two symmetric grasp yaws.
        grasp_dz: pinch height above the grasp point.
        lift_z: TCP height while carrying.
        release_dz: release when the grasp point is this far above the goal.
        open_q: finger pre-shape while approaching (joint position).
        lower_speed: TCP speed while lowering.
        retreat_dz: how far to rise after releasing.
    """

    # Approximate finger positions in the TCP frame (xy), to choose the grasp yaw.
    _FINGER_POINTS = np.array([[0.05, -0.01], [-0.05, -0.04], [-0.05, 0.01], [-0.02, -0.015]])

    def __init__(
        self,
        env: composer.Environment,
        grasp: GraspFn,
        goal: GoalFn | None,
        *,
        obstacles: ObstaclesFn | None = None,
        grasp_dz: float = 0.012,
        lift_z: float = 0.25,
        release_dz: float = 0.01,
        open_q: float = 0.6,
        lower_speed: float = 0.08,
        retreat_dz: float = 0.25,
    ) -> None:
        super().__init__(env)
        self.grasp, self.goal, self.obstacles = grasp, goal, obstacles
        self.grasp_dz, self.lift_z, self.release_dz = grasp_dz, lift_z, release_dz
        self.open_q, self.lower_speed, self.retreat_dz = open_q, lower_speed, retreat_dz
        self.grasp_sign = 1.0

    def reset(self) -> None:
        super().reset()
        physics = self.env.physics
        centre, axis = self.grasp(physics)
        self.grasp_sign = 1.0
        if self.obstacles is not None:
            obstacles = np.atleast_2d(self.obstacles(physics))
            clearance = {}
            for sign in (1.0, -1.0):
                rot = down_rotation(sign * axis)
                fingers = centre[:2] + self._FINGER_POINTS @ rot[:2, :2].T  # (4, 2)
                clearance[sign] = np.linalg.norm(fingers[:, None] - obstacles[None], axis=-1).min()
            self.grasp_sign = max(clearance, key=clearance.get)
        self._last_z = None

    def act(self) -> np.ndarray:
        physics, ctl = self.env.physics, self.ctl
        centre, axis = self.grasp(physics)
        tcp, rot = ctl.tcp()
        offset = ctl.grip_offset()
        fingers = np.clip(8.0 * (self.open_q - self.finger_q()), -5, 5)  # pre-shape
        phase = self.phase

        if phase in ("approach", "descend"):
            target_rot = down_rotation(self.grasp_sign * axis)
            target = centre + offset + np.array([0, 0, self.grasp_dz])
            if phase == "approach":
                target[2] += 0.10
            dq, err, rot_err = ctl.arm_action(target, target_rot)
            if phase == "approach" and ((err < 0.015 and rot_err < 0.05) or self.t_phase > 120):
                self.set_phase("descend")
            elif phase == "descend" and (err < 0.006 or self.t_phase > 60):
                self.hold, self.hold_rot = target.copy(), target_rot
                self.set_phase("close")

        elif phase == "close":
            dq, _, _ = ctl.arm_action(self.hold, self.hold_rot)
            fingers = FINGERS_CLOSE
            stalled = self.t_phase > 2 and np.all(np.abs(self.finger_qvel()) < 0.05)
            if stalled or self.t_phase > 40:
                self.grasp_z0 = centre[2]
                self.set_phase("lift")

        elif phase == "lift":
            target = self.hold.copy()
            target[2] = self.lift_z
            dq, _, _ = ctl.arm_action(target, self.hold_rot)
            fingers = FINGERS_CLOSE
            if self.goal is not None and (tcp[2] > self.lift_z - 0.1 or self.t_phase > 60):
                # Grasp again if the prop did not come up with the hand.
                self.set_phase("carry" if centre[2] > self.grasp_z0 + 0.03 else "approach")

        elif phase in ("carry", "lower"):
            goal, goal_yaw = self.goal(physics)
            fingers = FINGERS_CLOSE
            target_rot, yaw_err = self.hold_rot, 0.0
            if goal_yaw is not None:  # turn the held prop about z (mod pi)
                yaw_err = (goal_yaw - yaw_of(axis) + np.pi / 2) % np.pi - np.pi / 2
                yaw = yaw_of(rot[:, 0]) + yaw_err
                target_rot = down_rotation(np.array([np.cos(yaw), np.sin(yaw)]))
            target = tcp + (goal - centre)
            if np.linalg.norm(tcp - centre) > 0.08:  # dropped it: start over
                self.set_phase("approach")
                return self.finish(np.zeros(6), FINGERS_OPEN)
            if phase == "carry":
                target[2] = min(tcp[2] + (goal[2] + 0.05 - centre[2]), self.lift_z)
                dq, _, _ = ctl.arm_action(target, target_rot)
                aligned = np.linalg.norm((goal - centre)[:2]) < 0.004 and abs(yaw_err) < 0.03
                if aligned or self.t_phase > 120:
                    self.set_phase("lower")
            else:
                target[2] = tcp[2] + (goal[2] + self.release_dz - centre[2])
                dq, _, _ = ctl.arm_action(target, target_rot, vmax=self.lower_speed)
                dz = 1.0 if self._last_z is None else abs(centre[2] - self._last_z)
                self._last_z = centre[2]
                stalled = self.t_phase > 5 and dz < 2e-4 and centre[2] - goal[2] < 0.03
                if centre[2] - goal[2] < self.release_dz + 0.003 or stalled or self.t_phase > 80:
                    self.release_tcp, self.release_rot = tcp.copy(), target_rot
                    self.set_phase("release")

        elif phase == "release":
            dq, _, _ = ctl.arm_action(self.release_tcp, self.release_rot)
            fingers = FINGERS_OPEN
            if self.t_phase > 10:
                self.set_phase("retreat")

        else:  # retreat: straight up with open fingers
            target = self.release_tcp.copy()
            target[2] += self.retreat_dz
            dq, _, _ = ctl.arm_action(target, self.release_rot, vmax=0.15)
            fingers = FINGERS_OPEN
        return self.finish(dq, fingers)
