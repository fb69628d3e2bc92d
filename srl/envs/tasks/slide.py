"""``slide``: push a puck along the table onto a visible target disc without lifting it."""

from __future__ import annotations

import numpy as np
from dm_control.composer import initializers
from dm_control.entities import props
from dm_control.manipulation.shared import workspaces

from srl.envs.tasks.base import WORKSPACE_HIGH, WORKSPACE_LOW, JacoTask, uniform_xy


class Slide(JacoTask):
    """Push a puck onto a target disc 10-15 cm away.

    Success: the puck's centre is within ``TARGET_RADIUS`` (xy) of the target, the puck
    stands on the table (z within 5 mm of its resting height) and it has not been lifted
    more than 2 cm at any time this episode.
    """

    PUCK_RADIUS, PUCK_HALF_HEIGHT = 0.025, 0.015
    TARGET_RADIUS = 0.03
    DISTANCE_RANGE = (0.10, 0.15)
    LIFT_TOLERANCE = 0.02

    def __init__(self) -> None:
        super().__init__()
        self._puck = props.Primitive(
            geom_type="cylinder",
            size=[self.PUCK_RADIUS, self.PUCK_HALF_HEIGHT],
            rgba=(0.2, 0.6, 0.9, 1.0),
            friction=(0.5, 0.005, 0.0001),
            name="puck",
        )
        self._arena.add_free_entity(self._puck)
        # A visible flat disc; sites never collide.
        self._target = self._arena.mjcf_model.worldbody.add(
            "site", name="target", type="cylinder", size=[self.TARGET_RADIUS, 0.0005],
            pos=(0, 0, 0.0005), rgba=(1.0, 0.0, 0.0, 0.7),
        )  # fmt: skip
        self._puck_xy = np.zeros(2)
        self._puck_placer = initializers.PropPlacer(
            props=[self._puck],
            position=lambda *a, **k: np.array([*self._puck_xy, self.PUCK_HALF_HEIGHT + 1e-4]),
            quaternion=workspaces.uniform_z_rotation,
            settle_physics=True,
            max_attempts_per_prop=50,
        )
        self._rest_z = self.PUCK_HALF_HEIGHT
        self._lifted = False

    @property
    def puck(self) -> props.Primitive:
        return self._puck

    @property
    def props(self):
        return (self._puck,)

    def target_position(self, physics) -> np.ndarray:
        return physics.bind(self._target).xpos.copy()

    def target_points(self, physics) -> np.ndarray:
        return self.target_position(physics)[None]

    def initialize_episode(self, physics, random_state) -> None:
        for _ in range(1000):
            puck = uniform_xy(random_state)
            angle = random_state.uniform(-np.pi, np.pi)
            distance = random_state.uniform(*self.DISTANCE_RANGE)
            target = puck + distance * np.array([np.cos(angle), np.sin(angle)])
            if np.all((target > WORKSPACE_LOW) & (target < WORKSPACE_HIGH)):
                break
        physics.bind(self._target).pos = (*target, 0.0005)
        self._puck_xy = puck
        self.initialize_robot(physics, random_state)
        self._puck_placer(physics, random_state)
        self._rest_z = float(self._puck.get_pose(physics)[0][2])
        self._lifted = False

    def after_step(self, physics, random_state) -> None:
        if self._puck.get_pose(physics)[0][2] > self._rest_z + self.LIFT_TOLERANCE:
            self._lifted = True

    def success(self, physics) -> bool:
        pos = np.asarray(self._puck.get_pose(physics)[0])
        near = np.linalg.norm(pos[:2] - self.target_position(physics)[:2]) < self.TARGET_RADIUS
        on_table = pos[2] < self._rest_z + 0.005
        return bool(near and on_table and not self._lifted)
