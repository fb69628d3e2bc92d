"""Pick-and-place next to tall obstacles: plan a grasp whose hand sweep clears them.

In dm_control's ``place_cradle`` the brick often lies beside the pedestal, a 7 cm-radius
column topped by a cradle that reaches 8.3 cm out. A top-down grasp across the brick's
short side, centred on the brick, then puts a finger or the 9 cm-wide palm inside the
column. This expert scores candidate grasps (closing axis, yaw, offset along the brick,
finger pre-shape) against the obstacles with the hand's own collision meshes, and takes
the simplest one that clears them along its whole vertical descent.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from dm_control import composer

from srl.envs.control import down_rotation, quat_to_mat
from srl.envs.experts.pick_place import GoalFn, PickPlaceExpert

_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_MESH = int(mujoco.mjtGeom.mjGEOM_MESH)


@dataclass(frozen=True)
class GraspPlan:
    """One candidate grasp, relative to the prop's frame.

    Attributes:
        axis: prop-frame axis the fingers close along (0 = x, 1 = y).
        sign: which of the two symmetric hand yaws (+1 or -1).
        yaw: extra turn of the closing axis about z (rad).
        offset: shift of the grasp point along the prop's other horizontal axis (m).
        open_q: finger pre-shape (joint position) while approaching.
        clearance: smallest hand-to-obstacle distance along the descent (m).
        cost: preference among clear plans (lower is simpler).
    """

    axis: int
    sign: float
    yaw: float
    offset: float
    open_q: float
    clearance: float = 0.0
    cost: float = 0.0


class ClearGraspPlaceExpert(PickPlaceExpert):
    """:class:`PickPlaceExpert` for a box-shaped prop, with obstacle-aware grasp planning.

    At every (re-)approach it plans a :class:`GraspPlan`, travels above the obstacles,
    descends vertically into the planned pose, and hands over to the base class from the
    ``close`` phase on (lift, carry, lower, release, retreat).

    Args:
        env: the composer environment.
        prop: the prop entity; its frame's x and y axes are the candidate closing axes.
        goal: ``physics -> (goal for the prop's grasp point, yaw or None)``.
        obstacle_geoms: ``physics -> geoms`` (MJCF elements) the hand must avoid;
            spheres and capsules are exact, other types use their bounding sphere.
        centre_z: height of the prop's grasp point above its frame origin.
        open_qs: per closing axis (x, y), the finger pre-shapes to try; the first is the
            default. Closing along a longer side needs the fingers opened wider.
        offsets: per closing axis, the grasp-point shifts to try (m, both signs).
        yaws: extra closing-axis turns to try (rad, both signs).
        min_clearance: plans at least this far from every obstacle count as clear.
        **kwargs: passed to :class:`PickPlaceExpert`.
    """

    def __init__(
        self,
        env: composer.Environment,
        prop: composer.Entity,
        goal: GoalFn,
        obstacle_geoms: Callable[[object], Sequence[object]],
        *,
        centre_z: float = 0.0,
        open_qs: tuple[Sequence[float], Sequence[float]] = ((0.6, 0.8), (0.35,)),
        offsets: tuple[Sequence[float], Sequence[float]] = ((0.0, 0.01, 0.02), (0.0, 0.01)),
        yaws: Sequence[float] = (0.0, np.deg2rad(10)),
        min_clearance: float = 0.012,
        **kwargs,
    ) -> None:
        self.prop, self.centre_z, self.obstacle_geoms = prop, centre_z, obstacle_geoms
        self.open_qs, self.offsets, self.yaws = open_qs, offsets, tuple(yaws)
        self.min_clearance = min_clearance
        self.plan = GraspPlan(axis=0, sign=1.0, yaw=0.0, offset=0.0, open_q=open_qs[0][0])
        self._clouds: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._cloud_model = None
        self._top = 0.0
        super().__init__(env, self._grasp, goal, open_q=open_qs[0][0], **kwargs)

    # ------------------------------------------------------------------ geometry
    def _prop_frame(self, physics) -> tuple[np.ndarray, np.ndarray]:
        pos, quat = self.prop.get_pose(physics)
        rot = quat_to_mat(quat)
        return np.asarray(pos) + rot[:, 2] * self.centre_z, rot

    def _grasp(self, physics) -> tuple[np.ndarray, np.ndarray]:
        centre, rot = self._prop_frame(physics)
        return centre, rot[:2, self.plan.axis]

    def _hand_cloud(self, open_q: float) -> tuple[np.ndarray, np.ndarray]:
        """Hand collision-mesh vertices (N, 3) and the grip site (3,), in the TCP frame.

        Computed on a private ``MjData`` with the fingers at ``open_q``, so the episode's
        state is never touched.
        """
        physics = self.env.physics
        model = physics.model.ptr
        if self._cloud_model is not model:  # the model was recompiled
            self._clouds, self._cloud_model = {}, model
        if open_q not in self._clouds:
            data = mujoco.MjData(model)
            data.qpos[:] = physics.data.qpos
            data.qpos[physics.bind(self.task.hand.joints).qposadr.astype(int)] = open_q
            mujoco.mj_kinematics(model, data)
            tcp = data.site_xpos[self.ctl.tcp_id]
            rot = data.site_xmat[self.ctl.tcp_id].reshape(3, 3)
            points = []
            for geom in self.task.hand.mjcf_model.find_all("geom"):
                gid = physics.bind(geom).element_id
                if model.geom_contype[gid] == 0 and model.geom_conaffinity[gid] == 0:
                    continue  # visual only
                mesh = model.geom_dataid[gid]
                if model.geom_type[gid] == _MESH and mesh >= 0:
                    start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
                    local = model.mesh_vert[start : start + count][:: max(1, count // 150)]
                else:  # a primitive: its bounding-box corners
                    corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T
                    local = model.geom_aabb[gid, :3] + corners * model.geom_aabb[gid, 3:]
                world = data.geom_xpos[gid] + local @ data.geom_xmat[gid].reshape(3, 3).T
                points.append((world - tcp) @ rot)
            grip = (data.site_xpos[self.ctl.grip_id] - tcp) @ rot
            self._clouds[open_q] = (np.concatenate(points), grip)
        return self._clouds[open_q]

    def _obstacles(self, physics) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """(type, centre, size, z axis) of every obstacle geom."""
        out = []
        for geom in self.obstacle_geoms(physics):
            bound = physics.bind(geom)
            kind = int(physics.model.geom_type[bound.element_id])
            size = np.array(bound.size, dtype=float)
            if kind not in (_SPHERE, _CAPSULE):
                kind, size = _SPHERE, np.array([physics.model.geom_rbound[bound.element_id]])
            out.append((kind, np.array(bound.xpos), size, bound.xmat.reshape(3, 3)[:, 2].copy()))
        return out

    @staticmethod
    def _distance(obstacles, points: np.ndarray) -> np.ndarray:
        """Distance (N,) from each point to the nearest obstacle surface."""
        dist = np.full(len(points), np.inf)
        for kind, centre, size, z_axis in obstacles:
            if kind == _CAPSULE:
                a, ab = centre - z_axis * size[1], 2 * z_axis * size[1]
                s = np.clip((points - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0)
                d = np.linalg.norm(points - (a + s[:, None] * ab), axis=1) - size[0]
            else:
                d = np.linalg.norm(points - centre, axis=1) - size[0]
            dist = np.minimum(dist, d)
        return dist

    @staticmethod
    def _top_of(obstacles) -> float:
        tops = [
            c[2] + s[0] + (abs(z[2]) * s[1] if kind == _CAPSULE else 0.0)
            for kind, c, s, z in obstacles
        ]
        return max(tops, default=0.0)

    # ------------------------------------------------------------------ planning
    def _pose(self, physics, plan: GraspPlan) -> tuple[np.ndarray, np.ndarray]:
        """Target TCP position and rotation for ``plan`` at the prop's current pose."""
        centre, rot = self._prop_frame(physics)
        c, s = np.cos(plan.yaw), np.sin(plan.yaw)
        axis = plan.sign * np.array([[c, -s], [s, c]]) @ rot[:2, plan.axis]
        target_rot = down_rotation(axis)
        other = rot[:, 1 - plan.axis].copy()
        other[2] = 0.0
        other /= max(np.linalg.norm(other), 1e-9)
        _, grip = self._hand_cloud(plan.open_q)
        # Put the hand's centre line (the grip site's x/y) over the grasp point.
        point = centre + plan.offset * other + np.array([0.0, 0.0, self.grasp_dz])
        return point - target_rot @ np.array([grip[0], grip[1], 0.0]), target_rot

    def _score(self, physics, plan: GraspPlan, obstacles) -> GraspPlan:
        tcp, rot = self._pose(physics, plan)
        cloud, _ = self._hand_cloud(plan.open_q)
        world = tcp + cloud @ rot.T
        # The hand descends vertically from above the obstacles: check the whole sweep.
        rise = max(0.0, self._top_of(obstacles) - world[:, 2].min()) + 0.02
        heights = np.arange(0.0, rise + 0.01, 0.01)
        sweep = (world[None] + heights[:, None, None] * np.array([0.0, 0.0, 1.0])).reshape(-1, 3)
        cost = (
            abs(plan.offset) / 0.01
            + abs(plan.yaw) / np.deg2rad(10)
            + 0.5 * (plan.open_q != self.open_qs[plan.axis][0])
            + 1.5 * (plan.axis != 0)  # across the long side the fingers barely fit
        )
        return replace(plan, clearance=float(self._distance(obstacles, sweep).min()), cost=cost)

    def _replan(self) -> None:
        physics = self.env.physics
        obstacles = self._obstacles(physics)
        self._top = self._top_of(obstacles)
        yaws = sorted({y * s for y in self.yaws for s in (1, -1)})
        plans = []
        for axis in (0, 1):
            offsets = sorted({o * s for o in self.offsets[axis] for s in (1, -1)})
            for sign in (1.0, -1.0):
                for yaw in yaws:
                    for offset in offsets:
                        for open_q in self.open_qs[axis]:
                            plan = GraspPlan(axis, sign, yaw, offset, open_q)
                            plans.append(self._score(physics, plan, obstacles))
        clear = [p for p in plans if p.clearance >= self.min_clearance]
        if clear:
            self.plan = min(clear, key=lambda p: (p.cost, -p.clearance))
        else:
            self.plan = max(plans, key=lambda p: p.clearance)

    # ------------------------------------------------------------------ control
    def reset(self) -> None:
        super().reset()
        self._replan()

    def set_phase(self, phase: str) -> None:
        super().set_phase(phase)
        if phase == "approach" and self.t > 0:  # a re-grasp: the prop has moved
            self._replan()

    def act(self) -> np.ndarray:
        if self.phase not in ("approach", "descend"):
            return super().act()
        physics, ctl = self.env.physics, self.ctl
        tcp, _ = ctl.tcp()
        target, target_rot = self._pose(physics, self.plan)
        fingers = np.clip(8.0 * (self.plan.open_q - self.finger_q()), -5, 5)
        if self.phase == "approach":
            cloud, _ = self._hand_cloud(self.plan.open_q)
            drop = -(cloud @ target_rot.T)[:, 2].min()  # lowest hand point below the TCP
            safe_z = max(target[2] + 0.10, self._top + drop + 0.03)
            goal = np.r_[target[:2], safe_z]
            travelling = np.linalg.norm(tcp[:2] - goal[:2]) > 0.03
            if travelling and tcp[2] < safe_z - 0.02:
                goal[:2] = tcp[:2]  # rise clear of the obstacles before travelling
            dq, err, rot_err = ctl.arm_action(goal, target_rot)
            over = np.linalg.norm(goal[:2] - target[:2]) < 1e-9
            if (over and err < 0.015 and rot_err < 0.05) or self.t_phase > 120:
                self.set_phase("descend")
        else:
            dq, err, _ = ctl.arm_action(target, target_rot)
            if err < 0.006 or self.t_phase > 60:
                self.hold, self.hold_rot = target.copy(), target_rot
                self.set_phase("close")
        return self.finish(dq, fingers)
