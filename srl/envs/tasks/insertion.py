"""``insertion``: push a Duplo brick onto another one so that its holes seat on the studs."""

from __future__ import annotations

import numpy as np
from dm_control.composer import initializers
from dm_control.entities import props
from dm_control.manipulation import bricks
from dm_control.manipulation.shared import workspaces

from srl.envs.tasks.base import JacoTask, body_frame

# Duplo 2x4 geometry (dm_control's duplo2x4.xml), in the brick frame at its underside.
BRICK_HEIGHT = 0.0192  # body height; the studs rise 4.6 mm above it
BRICK_CENTRE_Z = 0.0096
BRICK_HALF_LENGTH = 0.0318  # along the brick's y axis; the short side (x) is 3.2 cm


class Insertion(JacoTask):
    """Seat a free Duplo brick on the studs of a brick fixed to the table.

    Both bricks are dm_control's ``Duplo(flanges=False)``: without the flanges a free,
    aligned brick clicks on under 2-3 N of downward force instead of about 20 N. The
    base brick is attached to the table (no joint) at a random position and yaw in the
    workspace, so pressing cannot push it away; the top brick starts upright on the
    table, at least ``MIN_START_GAP`` from the base along one of the base's axes.

    Success: the bricks are clicked together, i.e. the sum of the distances from two
    diagonally opposite studs of the base to the matching holes of the top brick is at
    most 1 mm (dm_control's ``_min_stud_to_hole_distance``, the smaller of the two
    matchings, as a 2x4 brick seats either way round); the top brick is at rest (below
    3 cm/s and 0.5 rad/s); and no arm or hand geom touches it, so a brick held or
    pressed into place does not count until the hand has let go.
    """

    # Minimum base-to-brick distance along a base axis at the start, so the pre-shaped
    # fingers grasping the top brick stay clear of the base (as in ``box``).
    MIN_START_GAP = 0.12
    CLICK_DISTANCE = 1e-3  # m, dm_control's ``bricks._CLICK_THRESHOLD``

    def __init__(self) -> None:
        super().__init__()
        self._base = props.Duplo(flanges=False, color=(0.2, 0.4, 0.9))
        self._arena.attach(self._base)
        self._brick = props.Duplo(flanges=False, color=(0.9, 0.2, 0.1))
        self._arena.add_free_entity(self._brick)
        self._brick_xy = np.zeros(2)
        self._brick_placer = initializers.PropPlacer(
            props=[self._brick],
            position=lambda *args, **kwargs: np.array([*self._brick_xy, 1e-6]),
            quaternion=workspaces.uniform_z_rotation,
            settle_physics=True,
            max_attempts_per_prop=50,
        )

    @property
    def brick(self) -> props.Duplo:
        """The free brick to insert."""
        return self._brick

    @property
    def base(self) -> props.Duplo:
        """The brick fixed to the table."""
        return self._base

    @property
    def props(self):
        # The base is fixed; its pose enters the features through ``target_points``.
        return (self._brick,)

    def initialize_episode(self, physics, random_state) -> None:
        self._brick_xy = self.place_fixture(
            physics, random_state, self._base, self._brick, self.MIN_START_GAP
        )
        self.initialize_robot(physics, random_state)
        self._brick_placer(physics, random_state)

    def base_frame(self, physics) -> tuple[np.ndarray, np.ndarray]:
        """Base brick frame (its underside centre) position (3,) and rotation (3, 3)."""
        return body_frame(physics, self._base)

    def stud_to_hole_distance(self, physics) -> float:
        """Sum of the two corner stud-to-hole distances (m), the smaller of the two matchings.

        A clicked brick settles at about 0.5 mm (the soft contacts let it sink in a
        little); one resting unclicked on the stud tops, at about 4 mm.
        """
        return float(bricks._min_stud_to_hole_distance(physics, self._base, self._brick))

    def clicked(self, physics) -> bool:
        """Whether the top brick is seated on the base's studs."""
        return self.stud_to_hole_distance(physics) <= self.CLICK_DISTANCE

    def target_points(self, physics) -> np.ndarray:
        pos, rot = self.base_frame(physics)
        top = pos + rot[:, 2] * BRICK_HEIGHT
        # The base's top centre, and the end of its long (y) axis, which gives its yaw.
        return np.stack([top, top + rot[:, 1] * BRICK_HALF_LENGTH])

    def success(self, physics) -> bool:
        return (
            self.clicked(physics)
            and self.at_rest(physics, self._brick)
            and not self.robot_touches(physics, self._brick)
        )
