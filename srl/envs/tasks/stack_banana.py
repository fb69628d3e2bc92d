"""``stack_banana``: put an elongated "banana" (a capsule) to rest on top of a movable box."""

from __future__ import annotations

import numpy as np
from dm_control.composer import initializers
from dm_control.composer.variation import distributions
from dm_control.entities import props
from dm_control.manipulation.shared import workspaces

from srl.envs.control import quat_to_mat
from srl.envs.tasks.base import WORKSPACE_HIGH, WORKSPACE_LOW, JacoTask, uniform_xy


class StackBanana(JacoTask):
    """Put a capsule on a box-shaped base.

    Success: the banana's centre lies over the base's top face, at most 1 cm above
    touching it, the banana is at rest, and no arm or hand geom touches it.
    """

    BANANA_RADIUS, BANANA_HALF_LENGTH = 0.015, 0.05
    BASE_HALF = (0.04, 0.03, 0.02)
    MIN_START_DISTANCE = 0.10

    def __init__(self) -> None:
        super().__init__()
        # Rolling friction (condim 6) keeps the capsule from rolling off the base: without
        # it, 11/20 expert placements rolled away after release.
        self._banana = props.Primitive(
            geom_type="capsule",
            size=[self.BANANA_RADIUS, self.BANANA_HALF_LENGTH],
            quat=(np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0),  # capsule axis along body x
            rgba=(0.95, 0.8, 0.1, 1.0),
            condim=6,
            friction=(1.0, 0.005, 0.001),
            name="banana",
        )
        self._base = props.Primitive(
            geom_type="box", size=list(self.BASE_HALF), density=2000.0,
            rgba=(0.3, 0.35, 0.8, 1.0), name="base",
        )  # fmt: skip
        for prop in (self._banana, self._base):
            self._arena.add_free_entity(prop)
        half_height = self.BASE_HALF[2] + 1e-4  # just clear of the table
        self._base_placer = initializers.PropPlacer(
            props=[self._base],
            position=distributions.Uniform(
                (WORKSPACE_LOW, WORKSPACE_LOW, half_height),
                (WORKSPACE_HIGH, WORKSPACE_HIGH, half_height),
            ),
            quaternion=workspaces.uniform_z_rotation,
            settle_physics=True,
        )
        self._base_xy = np.zeros(2)
        self._banana_placer = initializers.PropPlacer(
            props=[self._banana],
            position=self._banana_start,
            quaternion=workspaces.uniform_z_rotation,
            settle_physics=True,
            max_attempts_per_prop=50,
        )

    @property
    def banana(self) -> props.Primitive:
        return self._banana

    @property
    def base(self) -> props.Primitive:
        return self._base

    @property
    def props(self):
        return (self._banana, self._base)

    def _banana_start(self, initial_value=None, current_value=None, random_state=None):
        # Keep the banana's centre (where it is grasped) clear of the base; the placer
        # itself rejects overlapping poses.
        for _ in range(1000):
            xy = uniform_xy(random_state)
            if np.linalg.norm(xy - self._base_xy) > self.MIN_START_DISTANCE:
                break
        return np.array([xy[0], xy[1], self.BANANA_RADIUS + 1e-4])

    def initialize_episode(self, physics, random_state) -> None:
        # Last episode's banana would be in the way of the base while it settles.
        self.park(physics, self._banana)
        self.initialize_robot(physics, random_state)
        self._base_placer(physics, random_state, ignore_contacts_with_entities=[self._banana])
        self._base_xy = np.asarray(self._base.get_pose(physics)[0])[:2]
        self._banana_placer(physics, random_state)

    def banana_in_base_frame(self, physics) -> np.ndarray:
        base_pos, base_quat = self._base.get_pose(physics)
        pos, _ = self._banana.get_pose(physics)
        return quat_to_mat(base_quat).T @ (np.asarray(pos) - np.asarray(base_pos))

    def target_points(self, physics) -> np.ndarray:
        # The base is itself a prop, so its pose is already in the features.
        return np.zeros((0, 3))

    def success(self, physics) -> bool:
        p = self.banana_in_base_frame(physics)
        hx, hy, hz = self.BASE_HALF
        on_top = abs(p[0]) < hx and abs(p[1]) < hy and hz < p[2] < hz + self.BANANA_RADIUS + 0.01
        return (
            bool(on_top)
            and self.at_rest(physics, self._banana)
            and not self.robot_touches(physics, self._banana)
        )
