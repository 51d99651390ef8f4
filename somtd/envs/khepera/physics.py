"""pymunk physics for A x E Khepera worlds: one Space per agent, its E worlds tiled far apart.

Drive. Each robot is a dynamic circle driven like pymunk's ``tank.py`` example: a kinematic control body
carries the commanded velocity, and a PivotJoint (``max_bias = 0``, ``max_force`` = wheel friction) makes the
robot follow it. The joint and the contacts are solved together, so a wall always wins against the drive and
the robot cannot be pushed through it, unlike setting the robot's velocity every step (which re-injects the
velocity after the contact solve and was measured to creep through thin walls). Contacts are frictionless and
inelastic (smooth wooden blocks): a robot driven into a wall at an angle slides along it. Frictionless
contacts on a round body act through its centre and exert no torque, so the heading is exactly the integral of
the commanded turn rate: tank.py's GearJoint would only reproduce that (it did, to 1e-16), at a quarter of the
solver's time, so the heading is taken from the exact kinematics and pymunk only moves the robot's centre.

One env step = one priming ``Space.step`` plus ``physics_substeps`` steps of ``step_duration / substeps``.
pymunk integrates positions with the velocities solved in the *previous* step, so the robot, whose velocity is
zeroed at the start of each env step, does not move in the priming step: that step only solves the joint (and
any contacts) for the commanded velocity. The following substeps then move it by exactly ``v * step_duration``
in free space, which is what the look-ahead model predicts. For arc actions (``turn_forward_speed != 0``) the
control velocity is updated every substep to the chord of the exact arc.

``collision_slop`` is 0.1 mm (pymunk's 0.1 default is meant for pixels: 10 cm here) and ``collision_bias``
1e-6 (an overlap shrinks ~30% per 25 ms substep instead of ~15%). The drive joint's ``max_force`` is only
1.25x what reaching full speed in one substep needs (``KheperaParams.drive_force_margin``): pymunk solves
joints after contacts in each iteration, and a much stronger drive (5 N was tried) re-pushes the robot into
the wall in every one of the 10 iterations, so it overlapped by the whole substep's travel and more (4.4 mm).
Measured now (tests/test_khepera_physics.py, 2000 steps driving into a wall, a box at 30 degrees, a circle,
and a 5 mm thick block at 0.5 m/s): the worst overlap is one substep's travel plus the slop (2.4-2.5 mm at the
default 1 cm per step), the centre never enters an obstacle. ``KheperaParams`` refuses settings where a
substep would move the robot more than a quarter of its radius.

Layout, measured (pymunk 7.1, this 2-core Xeon, robots with pivot + gear joints, wall box + 6 blocks per
world):

=======================================  ==========  ============  =============
us per ``Space.step`` call               1 world     16 worlds     256 worlds
=======================================  ==========  ============  =============
one Space, worlds tiled 2 m apart         1.6         6.6 (0.41/w)  57-115 (0.22-0.45/w)
one Space per world (Python loop)         3.6         44  (2.7/w)   589 (2.3/w)
one Space, one arena copy, robots         --          --            73-84 (0.29-0.33/w)
  overlapping (shape-filter group)
=======================================  ==========  ============  =============

Tiling wins by 5-10x over a Space per world (the Python call per ``step`` dominates) and beats overlapping all
robots in one arena copy (the broadphase then pairs up robots only to filter them). The compromise taken: one
Space *per agent* with that agent's E worlds tiled, so agent k of a population runs exactly the operations of
a solo run with seed k (the solver's contact ordering depends on the Space's contents), at the cost of A
``step`` calls per substep instead of one. Bodies are read and written in bulk with ``pymunk.batch`` (1 call
per Space), not per body (0.5-2 us per attribute access).

Only robots that could touch something this step (clearance < one step's travel + contact tolerance + 5 mm,
``robot.active_reach``) are simulated; the rest move by the exact kinematics (what pymunk gives without a
contact, to rounding; tests/test_khepera_physics.py compares both). The others stay in the Space, parked
beside their world with the drive joint removed: measured, 256 parked robots cost 13 us per ``Space.step`` (vs
148 us when all are driven), and toggling a joint is cheaper than adding and removing robots, which reorders
pymunk's body array and forced a rebuild of the bulk-access row map (170-230 us per env step). With a
wall-avoiding policy about 6% of the robots are simulated, with uniform random actions ~75% (they pile up at
the walls).

``step`` mutates the Spaces. What matters is the poses: they are written into pymunk at the start of every
step (velocities zeroed) and the pending overlap correction is dropped after contacts (``flush_bias``), so a
step without contact depends on the pose alone, exactly. The one hidden state left is pymunk's warm start: the
drive joint and contacts begin each solve from the impulses accumulated in the previous step, which pymunk
offers no way to save or reset. It only matters while a robot is pushing against something; measured, a
checkpoint resumed in a fresh env then drifts from the original run by < 0.1 mm over 40 steps (free robots
match to 1e-12).
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as pb
from pymunk._chipmunk_cffi import lib as _lib

from somtd.envs.khepera import _kernels
from somtd.envs.khepera.arena import Arena
from somtd.envs.khepera.robot import KheperaParams, action_deltas, action_poses, kinematic_pose

_update_position = _lib.cpBodyUpdatePosition
SNAP = 1e-12
"""A simulated pose within this (metres, radians) of the kinematic one is snapped to it (free motion)."""
CAT_STATIC = 0b01
CAT_ROBOT = 0b10
WALL_RADIUS = 0.01
"""Border walls are pymunk Segments of this radius, centred outside the desk so the inner face is the edge."""
WORLD_GAP = 1.0
"""Metres between tiled worlds (>> sensor range + robot)."""
_BF = pb.BodyFields
_FIELDS = _BF.POSITION | _BF.ANGLE | _BF.VELOCITY | _BF.ANGULAR_VELOCITY
_VEL_FIELDS = pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
_NO_CHORD = np.zeros((0, 2))  # [0, 2]: drive_rows computes the chord itself


def add_static_arena(space: pymunk.Space, arena: Arena, offset: tuple[float, float]) -> None:
    """Add the arena's walls and blocks to ``space``'s static body, shifted by ``offset``."""
    ox, oy = offset
    w, h = arena.size
    r = WALL_RADIUS
    sb = space.static_body
    shapes: list[pymunk.Shape] = []
    # inner faces on the desk edges; ends extended by r so the corners are closed
    for a, b in (
        ((-r, -r), (w + r, -r)),
        ((w + r, -r), (w + r, h + r)),
        ((w + r, h + r), (-r, h + r)),
        ((-r, h + r), (-r, -r)),
    ):
        shapes.append(pymunk.Segment(sb, (a[0] + ox, a[1] + oy), (b[0] + ox, b[1] + oy), r))
    for box in arena.boxes:
        shapes.append(pymunk.Poly(sb, [(float(x) + ox, float(y) + oy) for x, y in box.corners()], radius=0.0))
    for c in arena.circles:
        shapes.append(pymunk.Circle(sb, c.radius, offset=(c.center[0] + ox, c.center[1] + oy)))
    for s in shapes:
        s.friction = 0.0
        s.elasticity = 0.0
        s.filter = pymunk.ShapeFilter(categories=CAT_STATIC)
    space.add(*shapes)


class PhysicsWorlds:
    """The pymunk side of ``KheperaEnv``: A Spaces x E tiled worlds, stepped in bulk.

    Only worlds flagged ``active`` (robot near a wall or block) are simulated. Every robot (body, shape and
    kinematic control body) stays in its Space for good, so the bulk-access row order never changes; an
    inactive robot is parked in the empty gap beside its world with its drive joint removed, where it
    costs little per substep and touches nothing. Inactive worlds move by the exact kinematics, which is what
    pymunk would produce without a contact (to rounding).
    """

    def __init__(self, arena: Arena, params: KheperaParams, num_agents: int, num_envs: int):
        """Build it; the arguments are described in the class docstring."""
        self.arena, self.params = arena, params
        self.num_agents, self.num_envs = num_agents, num_envs
        cols = max(1, math.ceil(math.sqrt(num_envs)))
        w, h = arena.size
        e = np.arange(num_envs)  # [E]
        off = np.stack([(e % cols) * (w + WORLD_GAP), (e // cols) * (h + WORLD_GAP)], axis=1)  # [E, 2]
        self.offsets = off.astype(np.float64)  # [E, 2]
        park = self.offsets - WORLD_GAP / 2  # [E, 2] mid-gap, below-left of each world: nothing there
        self.spaces: list[pymunk.Space] = []
        self._objs: list[list[tuple]] = []  # per agent, per world: (ctrl, body, shape, pivot)
        self._ptrs: list[list] = []  # per agent, per world: the robot's cpBody pointer
        self.joined = np.zeros((num_agents, num_envs), dtype=bool)  # [A, E] drive joint in the Space
        self._rob_rows: list[np.ndarray] = []  # per agent: bulk-access row of each world's robot [E]
        self._ctrl_rows: list[np.ndarray] = []  # per agent: row of each world's control body [E]
        self._arr: list[np.ndarray] = []  # per agent: bulk-write array [NB, 6] (x, y, angle, vx, vy, w)
        self._buf: list[pb.Buffer] = []  # per agent: pymunk buffer over that array
        self._park = np.concatenate([park, np.zeros((num_envs, 4))], axis=1)  # [E, 6] parked row values
        self._get_buf = pb.Buffer()
        self.query_filter = pymunk.ShapeFilter(mask=CAT_STATIC)
        self.deltas = action_deltas(params)  # [K, 3]
        self._twist = params.action_twist()  # [K], [K] linear and angular speed of each action
        self._arcs = bool(np.any((self._twist[0] != 0.0) & (self._twist[1] != 0.0)))  # some action drives an arc
        p = params
        moment = pymunk.moment_for_circle(p.mass, 0.0, p.body_radius)
        max_force = p.drive_force()
        for _ in range(num_agents):
            space = pymunk.Space()
            space.iterations = p.solver_iterations
            space.collision_slop = p.collision_slop
            space.collision_bias = p.collision_bias
            space.collision_persistence = 1  # cache only contacts that touched in the latest substep
            space.gravity = (0.0, 0.0)
            for i in range(num_envs):
                add_static_arena(space, arena, (float(self.offsets[i, 0]), float(self.offsets[i, 1])))
            objs = []
            for i in range(num_envs):
                ctrl = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
                body = pymunk.Body(p.mass, moment)
                ctrl.position = body.position = (float(park[i, 0]), float(park[i, 1]))
                shape = pymunk.Circle(body, p.body_radius)
                shape.friction, shape.elasticity = 0.0, 0.0
                shape.filter = pymunk.ShapeFilter(categories=CAT_ROBOT)
                pivot = pymunk.PivotJoint(ctrl, body, (0.0, 0.0), (0.0, 0.0))
                pivot.max_bias = 0.0  # velocity only: never drags the robot to the control body's position
                pivot.max_force = max_force
                space.add(ctrl, body, shape)
                objs.append((ctrl, body, shape, pivot))
            # bulk-access rows, in the Space's body order (fixed from now on: bodies are never removed)
            buf = pb.Buffer()
            pb.get_space_bodies(space, pb.BodyFields.BODY_ID | _FIELDS, buf)
            ids = np.frombuffer(buf.int_buf(), dtype=np.uintp).tolist()  # [NB]
            row_of = {v: r for r, v in enumerate(ids)}
            self._rob_rows.append(np.array([row_of[o[1].id] for o in objs], dtype=np.int64))  # [E]
            self._ctrl_rows.append(np.array([row_of[o[0].id] for o in objs], dtype=np.int64))  # [E]
            arr = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(len(ids), 6).copy()  # [NB, 6]
            sbuf = pb.Buffer()
            sbuf.set_float_buf(arr.reshape(-1))
            self._arr.append(arr)
            self._buf.append(sbuf)
            self.spaces.append(space)
            self._objs.append(objs)
            self._ptrs.append([o[1]._body for o in objs])

    def _sync_joints(self, a: int, want: np.ndarray) -> None:
        """Attach the drive joint of agent ``a``'s worlds in ``want`` [E]; park the others' robots."""
        cur = self.joined[a]  # [E]
        space, objs, arr = self.spaces[a], self._objs[a], self._arr[a]
        leave = np.flatnonzero(cur & ~want)  # [n]
        for i in leave:
            space.remove(objs[i][3])
        if leave.shape[0]:
            arr[self._rob_rows[a][leave]] = self._park[leave]
            arr[self._ctrl_rows[a][leave]] = self._park[leave]
        for i in np.flatnonzero(want & ~cur):
            space.add(objs[i][3])
        self.joined[a] = want

    def flush_bias(self, mask: np.ndarray) -> None:
        """Drop the pending overlap correction (pymunk's ``v_bias``) of the robots in ``mask`` [A, E].

        pymunk applies the position correction solved for an overlap during the next step's integration.
        That is state the env's pose does not carry, and it survives removal from the Space and auto-reset
        teleports (a robot reset out of a contact would jump on its next simulated step). Only robots that end
        a step overlapping can carry it; the env calls this for those. ``cpBodyUpdatePosition(body, 0)``
        zeroes ``v_bias`` without moving the body.
        """
        for a, e in zip(*np.nonzero(mask & self.joined), strict=True):
            _update_position(self._ptrs[a][e], 0.0)  # p += (v + v_bias) * 0, then v_bias = 0

    def step(
        self, pose: np.ndarray, actions: np.ndarray, active: np.ndarray | None = None, cos_sin: tuple | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance every world one env step from ``pose`` [A, E, 3] (local) under ``actions`` [A, E].

        ``active`` [A, E] bool selects the worlds simulated by pymunk (default all); the others move by the
        exact kinematics. A simulated robot whose result agrees with the kinematics to ``SNAP`` (it touched
        nothing: pymunk then only adds rounding) is snapped to the kinematic pose. Returns the new poses
        [A, E, 3] (heading wrapped) and ``kinematic`` [A, E] bool: the pose is exactly the kinematic one.
        ``cos_sin`` [A, E] each (optional): numpy's cos and sin of ``pose[..., 2]`` (C-contiguous float64 ``pose``),
        already computed by the caller.
        """
        p = self.params
        n = p.physics_substeps
        dt = p.step_duration / n
        pose = np.ascontiguousarray(pose, dtype=np.float64)  # [A, E, 3]
        act = np.ascontiguousarray(actions, dtype=np.int64)  # [A, E]
        if cos_sin is None:
            c_all, s_all = np.cos(pose[..., 2]), np.sin(pose[..., 2])  # [A, E] each (numpy's, as everywhere)
        else:
            c_all, s_all = cos_sin  # [A, E] each: the caller's numpy cos/sin of these headings
        out = action_poses(pose, self.deltas, act, (c_all, s_all))  # [A, E, 3] kinematic successor of every world
        kinematic = np.ones(actions.shape, dtype=bool)  # [A, E]
        if active is None:
            active = np.ones(actions.shape, dtype=bool)  # [A, E]
        v_act, w_act = self._twist  # [K], [K]
        for a, space in enumerate(self.spaces):
            self._sync_joints(a, active[a])
            worlds = np.flatnonzero(active[a])  # [Ea]
            if worlds.shape[0] == 0:
                continue  # nothing to simulate: the parked robots need no step
            arr, sbuf = self._arr[a], self._buf[a]
            arcs = False
            if self._arcs:
                pw = pose[a, worlds]  # [Ea, 3]
                v = v_act[act[a, worlds]]  # [Ea]
                w = w_act[act[a, worlds]]  # [Ea]
                arcs = bool(np.any((v != 0.0) & (w != 0.0)))
            if arcs:  # chord velocities of the exact arc, per substep
                path = np.stack([kinematic_pose(pw, v, w, i * dt) for i in range(n + 1)])  # [n+1, Ea, 3]
                chord = (path[1:, :, :2] - path[:-1, :, :2]) / dt  # [n, Ea, 2]
                cr = self._ctrl_rows[a][worlds]  # [Ea]
            # robot and control body at the world's centre (the robot's angle stays 0 in pymunk: the heading is
            # kinematic), velocities 0 but the control body's first chord (v cos, v sin of the heading without arcs)
            _kernels.drive_rows(
                pose[a], c_all[a], s_all[a], act[a], v_act, worlds, self.offsets, self._rob_rows[a],
                self._ctrl_rows[a], np.ascontiguousarray(chord[0]) if arcs else _NO_CHORD, arr,
            )  # fmt: skip
            pb.set_space_bodies(space, _FIELDS, sbuf)
            space.step(dt)  # priming: the robot (velocity 0) stays put; joints + contacts are solved
            for i in range(n):
                if arcs and i + 1 < n:
                    # the velocity solved in this call moves the robot in the next one: give the control body
                    # the next chord; the robots' current velocities are read and written back unchanged
                    self._get_buf.clear()
                    pb.get_space_bodies(space, _VEL_FIELDS, self._get_buf)
                    vel = np.frombuffer(self._get_buf.float_buf(), dtype=np.float64)  # [NB*3]
                    vel = vel.reshape(-1, 3).copy()  # [NB, 3]
                    vel[cr, 0], vel[cr, 1] = chord[i + 1, :, 0], chord[i + 1, :, 1]
                    vbuf = pb.Buffer()
                    vbuf.set_float_buf(vel.reshape(-1))
                    pb.set_space_bodies(space, _VEL_FIELDS, vbuf)
                space.step(dt)
            self._get_buf.clear()
            pb.get_space_bodies(space, pb.BodyFields.POSITION, self._get_buf)
            res = np.frombuffer(self._get_buf.float_buf(), dtype=np.float64).reshape(-1, 2)  # [NB, 2]
            # a robot the physics moved off the kinematic pose (beyond SNAP) takes pymunk's centre; the heading
            # stays the exact kinematic one
            _kernels.take_moved(res, worlds, self.offsets, self._rob_rows[a], SNAP, out[a], kinematic[a])
        return out, kinematic  # [A, E, 3], [A, E]

    def reference_ray_hits(self, agent: int, world: int, pose: np.ndarray, rays) -> np.ndarray:
        """Reference sensor rays: pymunk ``Space.segment_query_first`` one ray at a time.

        ``pose`` [Q, 3] local poses in world ``world`` of agent ``agent``'s Space; ``rays`` the
        ``SensorRays``. Returns distances along each ray from its start [Q, K, J] (inf = nothing in range).
        Robot shapes are excluded by the query's shape filter.
        """
        space = self.spaces[agent]
        ox, oy = self.offsets[world]
        q = pose.shape[0]
        kk, jj = rays.t_rim.shape
        out = np.full((q, kk, jj), np.inf)  # [Q, K, J]
        flt = self.query_filter
        for i in range(q):
            x, y, th = (float(v) for v in pose[i])
            c, s = math.cos(th), math.sin(th)
            for k in range(kk):
                for j in range(jj):
                    bx, by = rays.origin[k, j]
                    dx, dy = rays.direction[k, j]
                    length = float(rays.length[k, j])
                    sx = ox + x + c * bx - s * by
                    sy = oy + y + s * bx + c * by
                    ux, uy = c * dx - s * dy, s * dx + c * dy
                    hit = space.segment_query_first((sx, sy), (sx + length * ux, sy + length * uy), 0.0, flt)
                    if hit is not None:
                        out[i, k, j] = hit.alpha * length
        return out  # [Q, K, J]
