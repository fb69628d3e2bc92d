"""Pick-and-place next to tall obstacles: plan a grasp whose hand sweep clears them.

In dm_control's ``place_cradle`` the brick often lies beside the pedestal, a 7 cm-radius
column topped by a cradle that reaches 8.3 cm out. A top-down grasp centred on the brick
then puts a finger, or the 9 cm-wide palm, into the column. This expert scores candidate
grasps (closing axis, yaw, grasp-point offsets, finger pre-shape) with the hand's own
collision meshes against the obstacles and the prop, and takes the simplest one that
clears the obstacles along its whole vertical descent.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from dm_control import composer

from srl.envs.control import down_rotation, yaw_of
from srl.envs.experts.base import FINGERS_CLOSE, FINGERS_OPEN
from srl.envs.experts.pick_place import GoalFn, PickPlaceExpert

_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
_MESH = int(mujoco.mjtGeom.mjGEOM_MESH)

FrameFn = Callable[[object], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class _Obstacle:
    """The points within ``radius`` of an upright box: a rectangle (centre, 2x2 rotation,
    half sizes) swept from ``z0`` to ``z1``. Spheres and vertical capsules have zero half
    sizes; tilted shapes become chains of spheres or their bounding sphere."""

    xy: np.ndarray
    rot: np.ndarray
    half: np.ndarray
    z0: float
    z1: float
    radius: float

    @classmethod
    def ball(cls, centre: np.ndarray, radius: float, z1: float | None = None) -> _Obstacle:
        z1 = centre[2] if z1 is None else z1
        return cls(centre[:2], np.eye(2), np.zeros(2), float(centre[2]), float(z1), float(radius))


@dataclass(frozen=True)
class GraspPlan:
    """One candidate grasp, relative to the prop's frame.

    Attributes:
        axis: prop-frame axis the fingers close along (0 = x, 1 = y).
        sign: which of the two symmetric hand yaws (+1 or -1).
        yaw: extra turn of the closing axis about z (rad).
        offset: shift of the grasp point along the prop's other horizontal axis (m).
        shift: shift of the hand along its closing axis (m); the fingers then close
            off-centre and drag the prop toward the middle of the hand.
        open_q: finger pre-shape (joint position) while approaching.
        cost: preference (lower is simpler and faster).
        clearance: smallest hand-to-obstacle distance along the descent (m).
        prop_clearance: smallest hand-to-prop distance in the grasp pose (m).
    """

    axis: int
    sign: float
    yaw: float
    offset: float
    shift: float
    open_q: float
    cost: float = 0.0
    clearance: float = -np.inf
    prop_clearance: float = -np.inf


def _obstacle_distance(obstacles: Sequence[_Obstacle], points: np.ndarray, rise: float):
    """Distance (N,) from each point's vertical sweep ``[z, z + rise]`` to the obstacles.

    Zero inside an obstacle (penetration depth is not needed to reject a plan).
    """
    dist = np.full(len(points), np.inf)
    for ob in obstacles:
        local = np.abs((points[:, :2] - ob.xy) @ ob.rot) - ob.half
        rho = np.linalg.norm(np.maximum(local, 0.0), axis=1)
        gap = np.maximum(0.0, np.maximum(ob.z0 - (points[:, 2] + rise), points[:, 2] - ob.z1))
        dist = np.minimum(dist, np.hypot(rho, gap) - ob.radius)
    return dist


class ClearGraspPlaceExpert(PickPlaceExpert):
    """:class:`PickPlaceExpert` for a box-shaped prop, with obstacle-aware grasp planning.

    It plans a :class:`GraspPlan` at reset, and again whenever the prop has moved during
    an approach; travels above the obstacles; descends vertically into the planned pose;
    and hands over to the base class from the ``close`` phase on (lift, carry, lower,
    release, retreat).

    Args:
        env: the composer environment.
        frame: ``physics -> (centre (3,), rotation (3, 3))`` of the prop's bounding box;
            its x and y axes are the candidate closing axes, and its centre is the grasp
            point the goal refers to.
        goal: ``physics -> (goal for the prop's grasp point, yaw or None)``.
        obstacle_geoms: ``physics -> geoms`` (MJCF elements) the hand must avoid;
            spheres, capsules and upright boxes are exact, other types use their
            bounding sphere.
        half_extents: the bounding box's half sizes along its axes (m).
        axes: the frame axes the fingers may close along; the first is preferred.
        open_qs: finger pre-shapes to try; the first is the default.
        offsets: grasp-point shifts along the non-closing axis to try (m, both signs).
        shifts: hand shifts along the closing axis to try (m, both signs).
        yaws: extra closing-axis turns to try (rad, both signs).
        min_clearance: plans at least this far from every obstacle count as clear.
        min_prop_clearance: fingers must open at least this far around the prop.
        funnel: with a slope (m of height per m of misalignment), approach and carry are
            each one memoryless feedback law instead of a hover-then-descend sequence
            (see :meth:`_funnel_height`): the hand may sit lower the better it is lined
            up over the grasp point (or the prop over the goal), so the action is a
            function of the current state, which a memoryless policy can imitate.
            ``None``: the phased approach (line up at a safe height, then descend).
        **kwargs: passed to :class:`PickPlaceExpert`.
    """

    def __init__(
        self,
        env: composer.Environment,
        frame: FrameFn,
        goal: GoalFn,
        obstacle_geoms: Callable[[object], Sequence[object]],
        *,
        half_extents: tuple[float, float, float],
        axes: Sequence[int] = (0, 1),
        open_qs: Sequence[float] = (0.6, 0.8, 0.45, 0.3),
        offsets: Sequence[float] = (0.0, 0.01, 0.02),
        shifts: Sequence[float] = (0.0, 0.01, 0.02),
        yaws: Sequence[float] = (0.0, np.deg2rad(10)),
        min_clearance: float = 0.012,
        min_prop_clearance: float = 0.005,
        funnel: float | None = None,
        **kwargs,
    ) -> None:
        self.funnel = funnel
        self.frame, self.obstacle_geoms = frame, obstacle_geoms
        self.half_extents = np.asarray(half_extents, dtype=float)
        self.axes, self.open_qs = tuple(axes), tuple(open_qs)
        self.offsets, self.shifts, self.yaws = (
            _symmetric(offsets),
            _symmetric(shifts),
            _symmetric(yaws),
        )
        self.min_clearance, self.min_prop_clearance = min_clearance, min_prop_clearance
        self.plan = GraspPlan(self.axes[0], 1.0, 0.0, 0.0, 0.0, self.open_qs[0])
        self._clouds: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._cloud_model = None
        self._top, self._planned_at = 0.0, (np.zeros(3), np.eye(3))
        self._mirror: GraspPlan | None = None
        super().__init__(env, self._grasp, goal, open_q=self.open_qs[0], **kwargs)

    # ------------------------------------------------------------------ geometry
    def _prop_frame(self, physics) -> tuple[np.ndarray, np.ndarray]:
        centre, rot = self.frame(physics)
        return np.asarray(centre, dtype=float), np.asarray(rot, dtype=float)

    def _grasp(self, physics) -> tuple[np.ndarray, np.ndarray]:
        centre, rot = self._prop_frame(physics)
        return centre, rot[:2, self.plan.axis]

    def _hand_cloud(self, open_q: float) -> tuple[np.ndarray, np.ndarray]:
        """Hand collision-mesh vertices (N, 3) and the grip site (3,), in the TCP frame.

        Computed on a private ``MjData`` at the model's reference pose (``qpos0``) with the
        fingers at ``open_q``, so the episode's state is never touched and the cached points
        depend on the model and ``open_q`` alone, to the last bit: made in whichever episode
        first asks, a generation resumed at another episode writes the same bytes.
        """
        physics = self.env.physics
        model = physics.model.ptr
        if self._cloud_model is not model:  # the model was recompiled
            self._clouds, self._cloud_model = {}, model
        if open_q not in self._clouds:
            data = mujoco.MjData(model)  # its qpos is the model's qpos0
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
                    corners = np.array(list(itertools.product((-1, 1), repeat=3)))
                    local = model.geom_aabb[gid, :3] + corners * model.geom_aabb[gid, 3:]
                world = data.geom_xpos[gid] + local @ data.geom_xmat[gid].reshape(3, 3).T
                points.append((world - tcp) @ rot)
            grip = (data.site_xpos[self.ctl.grip_id] - tcp) @ rot
            self._clouds[open_q] = (np.concatenate(points), grip)
        return self._clouds[open_q]

    def _obstacles(self, physics) -> list[_Obstacle]:
        out = []
        for geom in self.obstacle_geoms(physics):
            bound = physics.bind(geom)
            gid = bound.element_id
            if physics.model.geom_contype[gid] == 0 and physics.model.geom_conaffinity[gid] == 0:
                continue  # visual only
            kind, centre = int(physics.model.geom_type[gid]), np.array(bound.xpos)
            rot, size = bound.xmat.reshape(3, 3), np.array(bound.size, dtype=float)
            upright = abs(rot[2, 2]) > 0.999
            if kind == _SPHERE:
                out.append(_Obstacle.ball(centre, size[0]))
            elif kind == _CAPSULE and upright:
                out.append(_Obstacle.ball(centre - [0, 0, size[1]], size[0], centre[2] + size[1]))
            elif kind == _CAPSULE:
                half = rot[:, 2] * size[1]
                count = int(np.ceil(4 * size[1] / size[0])) + 1  # spheres r/2 apart
                out += [
                    _Obstacle.ball(centre + s * half, size[0]) for s in np.linspace(-1, 1, count)
                ]
            elif kind == _BOX and upright:
                out.append(
                    _Obstacle(
                        centre[:2],
                        rot[:2, :2],
                        size[:2],
                        centre[2] - size[2],
                        centre[2] + size[2],
                        0.0,
                    )
                )
            else:
                out.append(_Obstacle.ball(centre, physics.model.geom_rbound[gid]))
        return out

    # ------------------------------------------------------------------ planning
    def _pose(self, physics, plan: GraspPlan) -> tuple[np.ndarray, np.ndarray]:
        """Target TCP position and rotation for ``plan`` at the prop's current pose."""
        centre, rot = self._prop_frame(physics)
        c, s = np.cos(plan.yaw), np.sin(plan.yaw)
        target_rot = down_rotation(plan.sign * np.array([[c, -s], [s, c]]) @ rot[:2, plan.axis])
        other = np.r_[rot[:2, 1 - plan.axis], 0.0]
        other /= max(np.linalg.norm(other), 1e-9)
        _, grip = self._hand_cloud(plan.open_q)
        # Put the hand's centre line (the grip site's x/y) over the grasp point.
        point = centre + plan.offset * other + plan.shift * target_rot[:, 0]
        point[2] += self.grasp_dz
        return point - target_rot @ np.array([grip[0], grip[1], 0.0]), target_rot

    def _candidates(self) -> list[GraspPlan]:
        """Every candidate, cheapest first."""
        physics = self.env.physics
        _, prop_rot = self._prop_frame(physics)
        hand_yaw = yaw_of(self.ctl.tcp()[1][:, 0])
        plans = []
        for axis, sign, yaw, offset, shift, open_q in itertools.product(
            self.axes, (1.0, -1.0), self.yaws, self.offsets, self.shifts, self.open_qs
        ):
            if abs(offset) > self.half_extents[1 - axis] - 0.006:
                continue  # the fingers would pinch only the prop's edge
            # The wrist turns slowly (half a turn takes ~100 steps) and the controller's
            # orientation error vanishes near a half turn: prefer the nearer yaw.
            turn = abs(
                (yaw_of(sign * prop_rot[:2, axis]) + yaw - hand_yaw + np.pi) % (2 * np.pi) - np.pi
            )
            cost = (
                abs(offset) / 0.01
                + abs(shift) / 0.01
                + abs(yaw) / np.deg2rad(10)
                + 0.5 * (open_q != self.open_qs[0])
                + 1.5 * (axis != self.axes[0])  # e.g. across a brick's long side
                + 3.0 * turn / np.pi
            )
            plans.append(GraspPlan(axis, sign, yaw, offset, shift, open_q, cost=cost))
        return sorted(plans, key=lambda p: p.cost)

    def _score(self, physics, plan: GraspPlan, obstacles: Sequence[_Obstacle]) -> GraspPlan:
        tcp, rot = self._pose(physics, plan)
        cloud, _ = self._hand_cloud(plan.open_q)
        world = tcp + cloud @ rot.T
        # The fingers must come down beside the prop, not on it.
        centre, prop_rot = self._prop_frame(physics)
        q = np.abs((world - centre) @ prop_rot) - self.half_extents
        prop = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
        # The hand descends vertically from above the obstacles: check the whole sweep.
        rise = max(0.0, self._top - world[:, 2].min()) + 0.02
        clearance = _obstacle_distance(obstacles, world, rise).min()
        return replace(plan, clearance=float(clearance), prop_clearance=float(prop.min()))

    def _replan(self) -> None:
        physics = self.env.physics
        obstacles = self._obstacles(physics)
        self._top = max((ob.z1 + ob.radius for ob in obstacles), default=0.0)
        self._planned_at = self._prop_frame(physics)
        best = None
        for plan in self._candidates():
            plan = self._score(physics, plan, obstacles)
            if plan.prop_clearance < self.min_prop_clearance:
                continue
            if plan.clearance >= self.min_clearance:
                self.plan = plan  # the cheapest clear plan
                self._mirror = self._clear_mirror(physics, obstacles)
                return
            if best is None or plan.clearance > best.clearance:
                best = plan
        self.plan = best if best is not None else self.plan
        self._mirror = None

    def _clear_mirror(self, physics, obstacles: Sequence[_Obstacle]) -> GraspPlan | None:
        """With a funnel: the plan's twin a half turn away (same grasp line and point),
        if it is clear too; the approach then takes whichever is nearer the hand's yaw."""
        if self.funnel is None:
            return None
        twin = self._score(
            physics, replace(self.plan, sign=-self.plan.sign, shift=-self.plan.shift), obstacles
        )
        clear = twin.clearance >= self.min_clearance
        return twin if clear and twin.prop_clearance >= self.min_prop_clearance else None

    # ------------------------------------------------------------------ control
    def reset(self) -> None:
        super().reset()
        self._replan()

    def set_phase(self, phase: str) -> None:
        super().set_phase(phase)
        if phase == "approach" and self.t > 0:  # a re-grasp: the prop has moved
            self._replan()

    @staticmethod
    def _funnel_height(misalignment: float, slope: float, top: float) -> float:
        """Height above the target the hand may be at: 0 within 3 mm, ``top`` far off.

        A cone around the target (``slope`` m/m) clipped at ``top``: the commanded height
        falls smoothly as the misalignment shrinks, and rises again if it grows (a push,
        a drift), with no switch for a policy to time.
        """
        return float(np.clip(slope * (misalignment - 0.003), 0.0, top))

    def act(self) -> np.ndarray:
        physics, ctl = self.env.physics, self.ctl
        if self.funnel is not None and self.phase in ("approach", "descend"):
            return self._funnel_approach()
        if self.funnel is not None and self.phase in ("carry", "lower"):
            return self._funnel_carry()
        if self.phase == "lift":
            action = super().act()
            # The base class starts carrying 10 cm below the lift height, which would
            # sweep the prop through the top of a tall obstacle: keep rising until clear.
            bottom = self._prop_frame(physics)[0][2] - self.half_extents[2]
            low = bottom < self._top + 0.02 and ctl.tcp()[0][2] < self.lift_z - 0.01
            if self.phase == "carry" and low:
                self.phase = "lift"
            return action
        if self.phase not in ("approach", "descend"):
            return super().act()
        if self.phase == "approach":  # a dropped prop may still be tumbling
            self._check_plan()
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
            # Line up precisely: the descent is a straight line from here.
            lined_up = not travelling and err < 0.005 and rot_err < 0.03
            if lined_up or self.t_phase > 120:
                self.set_phase("descend")
        else:
            dq, err, _ = ctl.arm_action(target, target_rot)
            if err < 0.006 or self.t_phase > 60:
                self.hold, self.hold_rot = target.copy(), target_rot
                self.set_phase("close")
        return self.finish(dq, fingers)

    def _check_plan(self) -> None:
        """Re-plans if the prop moved or turned since the plan (checked every few steps:
        a plan with no clear candidate scores them all)."""
        if self.t_phase % 4 == 0:
            (pos, rot), (pos0, rot0) = self._prop_frame(self.env.physics), self._planned_at
            turned = np.arccos(np.clip((np.trace(rot0.T @ rot) - 1) / 2, -1.0, 1.0))
            if np.linalg.norm(pos - pos0) > 0.005 or turned > 0.1:
                self._replan()

    def _funnel_approach(self) -> np.ndarray:
        """Approach and descent in one: head for the grasp pose, no lower than the funnel.

        The misalignment is the TCP's horizontal distance from the grasp pose plus 5 cm
        per radian of wrist error; the hand rises straight up first only when it is below
        the funnel and more than 3 cm off (it would otherwise sweep sideways into an
        obstacle). Closes once within 6 mm of the grasp pose.
        """
        physics, ctl = self.env.physics, self.ctl
        self._check_plan()
        tcp, rot = ctl.tcp()
        hand_yaw = yaw_of(rot[:, 0])
        target, target_rot = self._pose(physics, self.plan)
        if self._mirror is not None:
            # Of the two half-turn twins, head for the one nearer the hand's yaw now: a
            # hand that drifts past the middle keeps going that way.
            twin, twin_rot = self._pose(physics, self._mirror)
            if abs(_wrap(yaw_of(twin_rot[:, 0]) - hand_yaw)) < abs(
                _wrap(yaw_of(target_rot[:, 0]) - hand_yaw)
            ):
                self.plan, self._mirror = self._mirror, self.plan
                target, target_rot = twin, twin_rot
            # Turn the wrist at sin(2 d) / 2 for a yaw error d rather than sin(d): the
            # same near the target, and zero, not a jump from one turn to the other, a
            # quarter turn away where the two twins swap.
            d = _wrap(hand_yaw - yaw_of(target_rot[:, 0]))
            yaw = hand_yaw - np.arcsin(np.sin(2 * d) / 2)
            steer_rot = down_rotation(np.array([np.cos(yaw), np.sin(yaw)]))
        else:
            steer_rot = target_rot
        cloud, _ = self._hand_cloud(self.plan.open_q)
        drop = -(cloud @ target_rot.T)[:, 2].min()  # lowest hand point below the TCP
        safe_dz = max(0.10, self._top + drop + 0.03 - target[2])
        xy_err = float(np.linalg.norm(tcp[:2] - target[:2]))
        rot_err = float(
            np.linalg.norm(0.5 * sum(np.cross(rot[:, i], target_rot[:, i]) for i in range(3)))
        )
        height = self._funnel_height(xy_err + 0.05 * rot_err, self.funnel, safe_dz)
        goal = np.r_[target[:2], target[2] + height]
        if xy_err > 0.03 and tcp[2] < goal[2] - 0.02:
            goal[:2] = tcp[:2]  # rise clear of the obstacles before travelling
        dq, err, _ = ctl.arm_action(goal, steer_rot)
        fingers = np.clip(8.0 * (self.plan.open_q - self.finger_q()), -5, 5)
        if np.linalg.norm(tcp - target) < 0.006 or self.t_phase > 240:
            self.hold, self.hold_rot = target.copy(), target_rot
            self.set_phase("close")
        return self.finish(dq, fingers)

    def _funnel_carry(self) -> np.ndarray:
        """Carry and lowering in one: the prop heads for the goal, no lower than the
        funnel (its top the carry height 5 cm above the goal), at the lowering speed once
        inside it; released when it is at the goal height and within 1 cm of the goal, or
        when it has stopped sinking (it rests on something)."""
        physics, ctl = self.env.physics, self.ctl
        centre, _ = self._prop_frame(physics)
        tcp, _ = ctl.tcp()
        goal, _ = self.goal(physics)
        if np.linalg.norm(tcp - centre) > 0.08:  # dropped it: start over
            self.set_phase("approach")
            return self.finish(np.zeros(6), FINGERS_OPEN)
        xy_err = float(np.linalg.norm((goal - centre)[:2]))
        height = self._funnel_height(xy_err, self.funnel, 0.05)
        target = tcp + (goal - centre)
        target[2] = min(tcp[2] + (goal[2] + self.release_dz + height - centre[2]), self.lift_z)
        vmax = self.lower_speed if height < 0.05 else None
        dq, _, _ = ctl.arm_action(target, self.hold_rot, vmax=vmax)
        dz = 1.0 if self._last_z is None else abs(centre[2] - self._last_z)
        self._last_z = centre[2]
        low = centre[2] - goal[2] < self.release_dz + 0.003
        stalled = dz < 2e-4 and centre[2] - goal[2] < 0.03 and height < 0.01
        if (low and xy_err < 0.01) or stalled or self.t_phase > 240:
            self.release_tcp, self.release_rot = tcp.copy(), self.hold_rot
            self.set_phase("release")
        return self.finish(dq, FINGERS_CLOSE)


def _wrap(angle: float) -> float:
    """``angle`` in [-pi, pi)."""
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def _symmetric(values: Sequence[float]) -> tuple[float, ...]:
    """The values and their negatives, sorted, without duplicates."""
    return tuple(sorted({float(v) * s for v in values for s in (1.0, -1.0)}))
