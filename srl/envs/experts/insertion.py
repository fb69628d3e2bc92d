"""Insertion expert: pick a Duplo brick, set it on the base's studs, press it home."""

from __future__ import annotations

import numpy as np
from dm_control import composer

from srl.envs.control import down_rotation, quat_to_mat, yaw_of
from srl.envs.experts.base import FINGERS_CLOSE, FINGERS_OPEN
from srl.envs.experts.pick_place import PickPlaceExpert
from srl.envs.tasks.insertion import BRICK_CENTRE_Z, BRICK_HEIGHT

# Height of the brick's centre above its seated pose when its holes first meet the studs.
_STUD_HEIGHT = 0.0046


class InsertionExpert(PickPlaceExpert):
    """Pick-and-place onto the base brick, then press the brick down with the fingertips.

    ``PickPlaceExpert`` grasps the brick at mid-height and lifts it. The expert then
    carries it over the base, yaw-aligned with it modulo 180 degrees (the 2x4 brick's
    symmetry) to within ``align_tolerance``, lowers it until its holes have met the
    studs and lets go: the loose brick settles on the stud tops, unclicked, often tipped
    by ~8 degrees. With the fingers closed into a fist the expert then presses the top
    face straight down at ``press_speed`` (``press``), at a point shifted towards the
    raised side of a tipped brick, until the brick is fully down and level; it rises and
    checks. A brick that has not clicked is pressed again, up to ``max_presses`` times;
    one that has left the studs or tipped over is grasped again.

    What did not work: pushing the brick home while still holding it jams it (the hand
    holds it a fraction of a millimetre off where the studs want it, and the stud-tube
    friction then exceeds the arm's push, even at 40 N), and turning the hand to level
    the brick (it tilts 2-8 degrees in the three-finger grasp) stalls the arm near its
    wrist singularity.

    Args:
        env: a composer environment running :class:`srl.envs.tasks.insertion.Insertion`.
        grasp_dz: pinch height above the brick's centre; at mid-height (0) the brick
            tilts least in the grasp.
        lift_z: TCP height to lift the brick to before carrying it.
        hover_dz: height above the seated pose where the brick is aligned before lowering.
        align_tolerance: xy error to reach before lowering (m); relaxed over time.
        yaw_tolerance: yaw error to reach before lowering (rad); relaxed over time.
        lower_tolerance: xy error beyond which lowering pauses (m); relaxed over time.
        press_speed: TCP speed limit while pressing (m/s). The velocity-servoed arm
            pushes the harder the faster it is told to move: at 0.01 no press clicked
            the brick, at 0.02 about half, from 0.03 all.
        press_hold: steps to keep pressing once the brick is fully down.
        max_presses: presses before grasping the brick again.
        ki: integral gain on the xy error while carrying and lowering.
        tilt_shift: how far towards the raised side of a tipped brick to press (m).
        tilt_threshold: tilt (degrees) from which the press point is shifted.
    """

    def __init__(
        self,
        env: composer.Environment,
        *,
        grasp_dz: float = 0.0,
        lift_z: float = 0.2,
        hover_dz: float = 0.012,
        align_tolerance: float = 0.0007,
        yaw_tolerance: float = 0.005,
        lower_tolerance: float = 0.0015,
        press_speed: float = 0.05,
        press_hold: int = 3,
        max_presses: int = 3,
        ki: float = 0.1,
        tilt_shift: float = 0.008,
        tilt_threshold: float = 2.0,
    ) -> None:
        task = env.task
        self._task = task

        def grasp(physics):
            pos, quat = task.brick.get_pose(physics)
            rot = quat_to_mat(quat)
            # Pinch the brick at its centre, closing along its 3.2 cm (x) side.
            return np.asarray(pos) + rot @ np.array([0.0, 0.0, BRICK_CENTRE_Z]), rot[:2, 0]

        def goal(physics):
            pos, rot = task.base_frame(physics)
            centre = pos + rot @ np.array([0.0, 0.0, BRICK_HEIGHT + BRICK_CENTRE_Z])
            return centre, yaw_of(rot[:2, 0])

        def base(physics):
            return task.base_frame(physics)[0][None, :2]

        super().__init__(
            env, grasp, goal, obstacles=base, grasp_dz=grasp_dz, lift_z=lift_z, release_dz=0.0
        )
        self.hover_dz = hover_dz
        self.align_tolerance, self.yaw_tolerance = align_tolerance, yaw_tolerance
        self.lower_tolerance = lower_tolerance
        self.press_speed, self.press_hold = press_speed, press_hold
        self.max_presses, self.ki = max_presses, ki
        self.tilt_shift, self.tilt_threshold = tilt_shift, tilt_threshold
        self.presses = 0
        self._xy_bias = np.zeros(2)

    def reset(self) -> None:
        super().reset()
        self.presses = 0
        self._xy_bias = np.zeros(2)

    def set_phase(self, phase: str) -> None:
        if phase == "carry":
            self._xy_bias = np.zeros(2)
        super().set_phase(phase)

    def _yaw_error(self, physics) -> float:
        """Goal yaw minus brick yaw, wrapped to [-pi/2, pi/2) by the half-turn symmetry."""
        _, axis = self.grasp(physics)
        _, goal_yaw = self.goal(physics)
        return (goal_yaw - yaw_of(axis) + np.pi / 2) % np.pi - np.pi / 2

    def _on_base(self, physics) -> bool:
        """Whether the brick rests on the studs roughly in place, so pressing may seat it."""
        centre, _ = self.grasp(physics)
        goal, _ = self.goal(physics)
        d = centre - goal
        level = self._tilt(physics) < 0.25
        return bool(level and np.linalg.norm(d[:2]) < 0.004 and -0.002 < d[2] < 0.007)

    def _tilt(self, physics) -> float:
        """Angle between the brick's up axis and the vertical (rad)."""
        up_z = quat_to_mat(self._task.brick.get_pose(physics)[1])[2, 2]
        return float(np.arccos(np.clip(up_z, -1.0, 1.0)))

    def _tilt_shift(self, physics) -> np.ndarray:
        """Press point shift (2,) toward the raised side of a brick tipped on the studs."""
        up = quat_to_mat(self._task.brick.get_pose(physics)[1])[:, 2]
        n = np.linalg.norm(up[:2])
        if n < np.sin(np.deg2rad(self.tilt_threshold)):
            return np.zeros(2)
        return -up[:2] / n * self.tilt_shift

    def act(self) -> np.ndarray:
        if self.phase in ("approach", "descend", "close", "lift", "retreat"):
            return super().act()
        physics, ctl, task = self.env.physics, self.ctl, self._task
        centre, _ = self.grasp(physics)
        goal, _ = self.goal(physics)
        tcp, rot = ctl.tcp()
        top = centre[2] + BRICK_HEIGHT - BRICK_CENTRE_Z
        phase = self.phase

        if phase in ("carry", "lower"):
            fingers = FINGERS_CLOSE
            if np.linalg.norm(tcp - centre) > 0.08:  # dropped it: start over
                self.set_phase("approach")
                return self.finish(np.zeros(6), FINGERS_OPEN)
            yaw_err = self._yaw_error(physics)
            yaw = yaw_of(rot[:, 0]) + yaw_err
            target_rot = down_rotation(np.array([np.cos(yaw), np.sin(yaw)]))
            aim = goal.copy()
            xy_off = np.linalg.norm((goal - centre)[:2])
            if phase == "carry":
                # Come in from above: the further away in xy, the higher.
                aim[2] += self.hover_dz + min(xy_off, 0.05)
            elif xy_off < self.lower_tolerance * (1 + self.t_phase / 30):
                aim[2] -= 0.005  # below the first stud contact, where the phase ends
            else:  # drifted off (action noise): hold the height until aligned again
                aim[2] = centre[2]
            err = aim - centre
            # Integral action on xy: with P-control alone the velocity-servoed arm sags
            # about 1 mm under gravity and never reached the alignment tolerance.
            if np.linalg.norm(err[:2]) < 0.01:
                self._xy_bias = np.clip(self._xy_bias + self.ki * err[:2], -0.005, 0.005)
            target = tcp + err + np.r_[self._xy_bias, 0.0]
            if phase == "carry":
                dq, _, _ = ctl.arm_action(target, target_rot)
                # Relax the tolerances over time, so that action noise cannot stall here.
                relax = 1.0 + self.t_phase / 40
                aligned = (
                    np.linalg.norm(err[:2]) < self.align_tolerance * relax
                    and abs(err[2]) < 0.003 * relax
                    and abs(yaw_err) < self.yaw_tolerance * relax
                )
                if aligned or self.t_phase > 120:
                    self.set_phase("lower")
            else:
                # Slow down to 1 cm/s as the holes near the studs.
                height = centre[2] - goal[2] - _STUD_HEIGHT
                vmax = float(np.clip(2.0 * height, 0.01, 0.05))
                dq, _, _ = ctl.arm_action(target, target_rot, vmax=vmax)
                if height < -0.0006 or self.t_phase > 60:  # the studs are in the holes
                    self.release_tcp, self.release_rot = tcp.copy(), target_rot
                    # Open just enough to let go: closing into a fist again is slow.
                    self._open_q = self.finger_q() - 0.35
                    self.set_phase("release")

        elif phase == "release":
            dq, _, _ = ctl.arm_action(self.release_tcp, self.release_rot)
            fingers = np.clip(8.0 * (self._open_q - self.finger_q()), -5, 5)
            if self.t_phase >= 6:
                self._clear_first = True
                self.set_phase("rise")

        elif phase == "rise":  # up, closing the fingers into a fist once clear of the brick
            target = self.release_tcp.copy()
            target[2] = max(target[2], top + 0.01) + 0.015
            dq, err, _ = ctl.arm_action(target, self.release_rot)
            if self._clear_first and tcp[2] < top + 0.012:
                fingers = np.clip(8.0 * (self._open_q - self.finger_q()), -5, 5)
            else:
                self._clear_first = False
                fingers = FINGERS_CLOSE
            closed = np.all(self.finger_q() > 1.25)
            if (closed and err < 0.005) or self.t_phase > 40:
                self.set_phase("check")

        elif phase == "press":
            target = np.array([*self.press_xy, top - 0.005])
            dq, _, _ = ctl.arm_action(target, self.release_rot, vmax=self.press_speed)
            fingers = FINGERS_CLOSE
            # Pushed fully down and level; the brick springs back ~0.5 mm on release.
            seated = centre[2] - goal[2] < 3e-4 and self._tilt(physics) < np.deg2rad(1.5)
            self._held = self._held + 1 if seated else 0
            if self._held > self.press_hold or self.t_phase > 40:
                self.presses += 1
                self._clear_first = False
                self.set_phase("rise")

        else:  # check: hover and decide
            dq, _, _ = ctl.arm_action(tcp, self.release_rot)
            fingers = FINGERS_CLOSE
            if task.clicked(physics):
                self.set_phase("retreat")
            elif self._on_base(physics) and self.presses < self.max_presses:
                # Fix the press point: following the brick sideways as it seats would
                # push it against the studs.
                self.press_xy = (centre + ctl.grip_offset())[:2] + self._tilt_shift(physics)
                self._held = 0
                self.set_phase("press")
            else:
                self.presses = 0
                self.set_phase("approach")
        return self.finish(dq, fingers)


def make_insertion_expert(env: composer.Environment) -> InsertionExpert:
    """The scripted expert for ``insertion``."""
    return InsertionExpert(env)
