"""Scaffolding shared by srl's custom Jaco tasks: arena, arm, hand, camera, success helpers.

Follows dm_control's ``manipulation/{lift,place}.py``. Subclasses build their props in
``__init__``, place them in ``initialize_episode`` and implement ``success``,
``props`` and ``target_points`` (the goal locations that go into the features).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer import initializers
from dm_control.composer.variation import distributions
from dm_control.manipulation.shared import (
    arenas,
    cameras,
    constants,
    observations,
    robots,
    workspaces,
)

from srl.envs.control import quat_to_mat, yaw_quat

# The 20x20 cm workspace in which props spawn, as the paper's basket.
WORKSPACE_LOW, WORKSPACE_HIGH = -0.1, 0.1
_TCP_BOX = workspaces.BoundingBox(lower=(-0.1, -0.1, 0.2), upper=(0.1, 0.1, 0.4))
# A prop slower than this is "at rest".
REST_SPEED = 0.03  # m/s
REST_ANGULAR_SPEED = 0.5  # rad/s
# Where a prop from the previous episode waits, so the new layout cannot hit it.
PARKING_POSITION = (0.5, -0.5, 0.1)


class JacoTask(composer.Task):
    """A Jaco arm and three-finger hand on dm_control's standard arena with a front camera."""

    def __init__(self) -> None:
        obs_settings = observations.VISION
        self._arena = arenas.Standard()
        self._arm = robots.make_arm(obs_settings=obs_settings)
        self._hand = robots.make_hand(obs_settings=obs_settings)
        self._arm.attach(self._hand)
        self._arena.attach_offset(self._arm, offset=robots.ARM_OFFSET)
        self.control_timestep = constants.CONTROL_TIMESTEP
        self._task_observables = cameras.add_camera_observables(
            self._arena, obs_settings, cameras.FRONT_CLOSE
        )
        self._tcp_initializer = initializers.ToolCenterPointInitializer(
            self._hand,
            self._arm,
            position=distributions.Uniform(*_TCP_BOX),
            quaternion=workspaces.DOWN_QUATERNION,
        )
        self._robot_geom_ids: set[int] = set()

    @property
    def root_entity(self) -> composer.Entity:
        return self._arena

    @property
    def arm(self):
        return self._arm

    @property
    def hand(self):
        return self._hand

    @property
    def task_observables(self):
        return self._task_observables

    @property
    def props(self) -> Sequence[composer.Entity]:
        """The free objects whose poses go into the ``features`` observation."""
        raise NotImplementedError

    def target_points(self, physics: mjcf.Physics) -> np.ndarray:
        """(k, 3) goal locations that go into the ``features`` observation."""
        raise NotImplementedError

    def success(self, physics: mjcf.Physics) -> bool:
        """Whether the current state solves the task."""
        raise NotImplementedError

    def get_reward(self, physics: mjcf.Physics) -> float:
        return float(self.success(physics))

    def after_compile(self, physics: mjcf.Physics, random_state: np.random.RandomState) -> None:
        geoms = self._arm.mjcf_model.find_all("geom") + self._hand.mjcf_model.find_all("geom")
        self._robot_geom_ids = set(physics.bind(geoms).element_id.tolist())

    def initialize_robot(self, physics: mjcf.Physics, random_state: np.random.RandomState) -> None:
        self._hand.set_grasp(physics, close_factors=random_state.uniform())
        self._tcp_initializer(physics, random_state)

    def robot_touches(self, physics: mjcf.Physics, prop: composer.Entity) -> bool:
        """True if any arm or hand geom is in contact with a geom of ``prop``."""
        prop_ids = set(physics.bind(prop.mjcf_model.find_all("geom")).element_id.tolist())
        contact = physics.data.contact
        for g1, g2 in zip(contact.geom1, contact.geom2, strict=True):
            if (g1 in prop_ids and g2 in self._robot_geom_ids) or (
                g2 in prop_ids and g1 in self._robot_geom_ids
            ):
                return True
        return False

    @staticmethod
    def at_rest(physics: mjcf.Physics, prop: composer.Entity) -> bool:
        v, w = prop.get_velocity(physics)
        return bool(np.linalg.norm(v) < REST_SPEED and np.linalg.norm(w) < REST_ANGULAR_SPEED)

    def place_fixture(
        self, physics: mjcf.Physics, random_state, fixture: composer.Entity,
        prop: composer.Entity, min_gap: float,
    ) -> np.ndarray:  # fmt: skip
        """Moves ``fixture`` to a random pose and returns a start xy for ``prop`` clear of it.

        Last episode's ``prop`` is parked first: it may rest on the fixture's old pose.
        """
        fixture_xy, yaw, start = fixture_and_start(random_state, min_gap)
        self.park(physics, prop)
        fixture.set_pose(physics, position=(*fixture_xy, 0.0), quaternion=yaw_quat(yaw))
        return start

    @staticmethod
    def park(physics: mjcf.Physics, prop: composer.Entity) -> None:
        """Moves a prop out of the workspace, at rest."""
        prop.set_pose(physics, position=PARKING_POSITION, quaternion=(1.0, 0.0, 0.0, 0.0))
        prop.set_velocity(physics, velocity=np.zeros(3), angular_velocity=np.zeros(3))


def uniform_xy(random_state: np.random.RandomState) -> np.ndarray:
    """A point drawn uniformly from the workspace."""
    return random_state.uniform(WORKSPACE_LOW, WORKSPACE_HIGH, 2)


def fixture_and_start(
    random_state: np.random.RandomState, min_gap: float
) -> tuple[np.ndarray, float, np.ndarray]:
    """A fixed object's xy and yaw, and a prop start at least ``min_gap`` from it along
    one of its axes, by joint rejection sampling (the fingers must clear the fixture)."""
    for _ in range(1000):
        fixture, yaw, start = (
            uniform_xy(random_state),
            random_state.uniform(-np.pi, np.pi),
            uniform_xy(random_state),
        )
        rot = quat_to_mat(yaw_quat(yaw))[:2, :2]
        if np.max(np.abs(rot.T @ (start - fixture))) > min_gap:
            break
    return fixture, yaw, start


def body_frame(physics: mjcf.Physics, entity: composer.Entity) -> tuple[np.ndarray, np.ndarray]:
    """An entity's root-body position (3,) and rotation matrix (3, 3)."""
    body = physics.bind(entity.mjcf_model.worldbody)
    return body.xpos.copy(), body.xmat.reshape(3, 3).copy()
