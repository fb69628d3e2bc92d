"""Push expert for ``slide``: push the puck along the puck-to-target line with closed fingers."""

from __future__ import annotations

import numpy as np
from dm_control import composer

from srl.envs.control import down_rotation
from srl.envs.experts.base import FINGERS_CLOSE, Expert


class PushExpert(Expert):
    """Approach behind the puck, descend, push through it toward the target, retreat.

    The pusher is the TCP between the closed fingertips; the hand points down with the
    finger-closing axis across the push line. The heading is recomputed every step, and
    the expert lifts and re-approaches when the puck drifts off the line.

    Args:
        env: a composer environment running :class:`srl.envs.tasks.slide.Slide`.
        push_z: TCP height while pushing.
        standoff: distance behind the puck's edge to start pushing from.
        push_through: aim this far beyond the puck's centre.
        push_speed: TCP speed while pushing (m/s).
        align_tolerance: heading error (rad) that triggers a re-approach.
    """

    def __init__(
        self,
        env: composer.Environment,
        *,
        push_z: float = 0.02,
        standoff: float = 0.05,
        push_through: float = 0.03,
        push_speed: float = 0.08,
        align_tolerance: float = np.deg2rad(25),
    ) -> None:
        super().__init__(env)
        self.push_z, self.standoff, self.push_through = push_z, standoff, push_through
        self.push_speed, self.align_tolerance = push_speed, align_tolerance

    def act(self) -> np.ndarray:
        physics, ctl, task = self.env.physics, self.ctl, self.task
        puck = np.asarray(task.puck.get_pose(physics)[0])
        to_target = task.target_position(physics)[:2] - puck[:2]
        dist = np.linalg.norm(to_target)
        d = to_target / max(dist, 1e-6)
        tcp, rot = ctl.tcp()
        offset = ctl.grip_offset()
        hand = tcp - offset  # the hand's centre line
        d3 = np.r_[d, 0.0]
        target_rot = down_rotation(np.array([-d[1], d[0]]), rot)
        behind = puck - d3 * (task.PUCK_RADIUS + self.standoff) + offset
        phase = self.phase

        if phase == "approach":  # above the pre-push point
            dq, err, rot_err = ctl.arm_action(np.r_[behind[:2], self.push_z + 0.08], target_rot)
            if (err < 0.015 and rot_err < 0.1 and self.t_phase > 15) or self.t_phase > 120:
                self.set_phase("descend")
        elif phase == "descend":
            dq, err, _ = ctl.arm_action(np.r_[behind[:2], self.push_z], target_rot, vmax=0.15)
            if err < 0.008 or self.t_phase > 60:
                self.set_phase("push")
        elif phase == "push":
            target = puck + d3 * self.push_through + offset
            target[2] = self.push_z
            dq, _, _ = ctl.arm_action(target, target_rot, vmax=self.push_speed)
            rel = puck[:2] - hand[:2]
            cos = rel @ d / max(np.linalg.norm(rel), 1e-6)
            heading_err = np.arccos(np.clip(cos, -1, 1))
            if dist < 0.008:
                self.set_phase("retreat")
            elif heading_err > self.align_tolerance and dist > 0.025 and np.linalg.norm(rel) < 0.08:
                # Near the target the heading is ill-defined, so keep pushing there.
                self.set_phase("realign")
        elif phase == "realign":  # lift clear of the puck, then go behind it again
            target = tcp.copy()
            target[2] = self.push_z + 0.06
            dq, _, _ = ctl.arm_action(target, target_rot)
            if tcp[2] > self.push_z + 0.05 or self.t_phase > 30:
                self.set_phase("approach")
        else:  # retreat: straight up
            target = tcp.copy()
            target[2] = 0.2
            dq, _, _ = ctl.arm_action(target, target_rot, vmax=0.1)
            if dist > 0.02 and self.t_phase > 30:  # the puck moved away again
                self.set_phase("approach")
        return self.finish(dq, FINGERS_CLOSE)
