"""``box``: put a Duplo brick into an open box fixed to the table."""

from __future__ import annotations

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer import initializers
from dm_control.entities import props
from dm_control.manipulation.shared import constants, workspaces

from srl.envs.control import quat_to_mat
from srl.envs.tasks.base import JacoTask, body_frame

_BROWN = (0.6, 0.45, 0.3, 1.0)
# Height of a Duplo brick's centre above its frame origin.
BRICK_CENTRE_Z = 0.0096


class OpenBox(composer.Entity):
    """An open-top box of five box geoms; its frame is at the floor's underside."""

    def _build(
        self,
        inner_half: float = 0.05,
        wall_height: float = 0.04,
        wall_thickness: float = 0.008,
        floor_thickness: float = 0.005,
        name: str = "open_box",
    ) -> None:
        self.inner_half = inner_half
        self.floor_top = floor_thickness
        self.wall_top = floor_thickness + wall_height
        self.outer_half = inner_half + wall_thickness
        self._mjcf_root = mjcf.element.RootElement(model=name)
        body = self._mjcf_root.worldbody
        t, h, o = wall_thickness, wall_height, self.outer_half
        body.add(
            "geom", name="floor", type="box", rgba=_BROWN,
            pos=(0, 0, floor_thickness / 2), size=(o, o, floor_thickness / 2),
        )  # fmt: skip
        zc = floor_thickness + h / 2
        for i, s in enumerate((-1, 1)):
            body.add(
                "geom", name=f"wall_x{i}", type="box", rgba=_BROWN,
                pos=(s * (inner_half + t / 2), 0, zc), size=(t / 2, o, h / 2),
            )  # fmt: skip
            body.add(
                "geom", name=f"wall_y{i}", type="box", rgba=_BROWN,
                pos=(0, s * (inner_half + t / 2), zc), size=(inner_half, t / 2, h / 2),
            )  # fmt: skip
        body.add(
            "site", name="inner", type="box", group=constants.TASK_SITE_GROUP,
            pos=(0, 0, zc), size=(inner_half, inner_half, h / 2), rgba=constants.GREEN,
        )  # fmt: skip

    @property
    def mjcf_model(self):
        return self._mjcf_root


class PutInBox(JacoTask):
    """Put a brick into an open box.

    Success: the brick's centre is inside the box's inner volume (below the wall tops),
    the brick is at rest, and no arm or hand geom touches it.
    """

    # Minimum brick-to-box-centre distance along a box axis at the start. The pre-shaped
    # fingers reach ~5 cm from the pinch point; at 10 cm a finger landed on a wall top in
    # 3/20 expert episodes.
    MIN_START_GAP = 0.12

    def __init__(self) -> None:
        super().__init__()
        self._brick = props.Duplo()
        self._arena.add_free_entity(self._brick)
        self._box = OpenBox()
        self._arena.attach(self._box)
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
        return self._brick

    @property
    def box(self) -> OpenBox:
        return self._box

    @property
    def props(self):
        return (self._brick,)

    def initialize_episode(self, physics, random_state) -> None:
        # A brick start well outside the box (~30% of draws accepted).
        self._brick_xy = self.place_fixture(
            physics, random_state, self._box, self._brick, self.MIN_START_GAP
        )
        self.initialize_robot(physics, random_state)
        self._brick_placer(physics, random_state)

    def box_frame(self, physics) -> tuple[np.ndarray, np.ndarray]:
        """Box floor position (3,) and rotation (3, 3)."""
        return body_frame(physics, self._box)

    def brick_centre(self, physics) -> np.ndarray:
        pos, quat = self._brick.get_pose(physics)
        return np.asarray(pos) + quat_to_mat(quat) @ np.array([0.0, 0.0, BRICK_CENTRE_Z])

    def target_points(self, physics) -> np.ndarray:
        pos, rot = self.box_frame(physics)
        # The box centre and a point on its x wall give position and yaw.
        return np.stack([pos, pos + rot[:, 0] * self._box.outer_half])

    def success(self, physics) -> bool:
        pos, rot = self.box_frame(physics)
        p = rot.T @ (self.brick_centre(physics) - pos)
        inside = bool(np.all(np.abs(p[:2]) < self._box.inner_half)) and (
            self._box.floor_top < p[2] < self._box.wall_top
        )
        return (
            inside
            and self.at_rest(physics, self._brick)
            and not self.robot_touches(physics, self._brick)
        )
