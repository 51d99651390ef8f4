"""The Khepera I robot: sensor layout, response curve and differential-drive kinematics.

The parameters (``KheperaParams``) live in ``somtd.envs.khepera.params``, free of pymunk; this module re-exports
them.

Body frame: x forward, y to the robot's left, angles counter-clockwise from forward. World frame: the arena's
(x right, y up); a pose is (x, y, theta) with theta the heading, wrapped to [-pi, pi).

Sensor layout (positions and pointing directions) is taken from Cyberbotics Webots' model of the Khepera I,
``projects/robots/k-team/khepera1/protos/Khepera1.proto`` (DistanceSensor ds0..ds7, translated from Webots'
y-up frame, where the robot faces -z and its left wheel is at -x). It matches the Khepera user manual's
numbering: 0 left side, 1 left 45 degrees, 2 and 3 front, 4 right 45 degrees, 5 right side, 6 back right, 7
back left (the KiKS Matlab simulator uses the same placement, with its front pair toed out by 10 degrees). The
same file's ``lookupTable [0 1023 0, 0.05 0 0.01]`` gives the response: 1023 at contact, falling linearly to 0
at 5 cm, which is ``sensor_exponent = 1`` here (larger exponents give the steeper, more realistic near-field
fall-off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from somtd.envs.khepera import _kernels
from somtd.envs.khepera.params import KheperaParams

NUM_SENSORS = 8
NUM_ACTIONS = 3
ACTION_LEFT, ACTION_RIGHT, ACTION_FORWARD = 0, 1, 2
SENSOR_MAX = 1023.0

# Webots Khepera1.proto ds0..ds7: (forward, left) position in metres and pointing direction in degrees.
SENSOR_POSITIONS_WEBOTS = (
    (0.012, 0.0245),
    (0.021, 0.0185),
    (0.027, 0.0075),
    (0.027, -0.0075),
    (0.021, -0.0185),
    (0.012, -0.0245),
    (-0.026, -0.009),
    (-0.026, 0.009),
)
SENSOR_DIRECTIONS_DEG = (85.0, 45.0, 0.0, 0.0, -45.0, -85.0, 180.0, 180.0)


ACTIVE_MARGIN = 0.005
"""Clearance margin (metres) beyond one step's travel + contact tolerance for simulating a world."""


def active_reach(params: KheperaParams) -> float:
    """Clearance below which a world must be simulated by pymunk this step: the robot could touch something.

    Any point of the robot moves at most |v| * step_duration (arc length >= chord) in a step, so a robot whose
    clearance exceeds that plus the contact tolerance (plus a margin) cannot touch anything during the step,
    and pymunk would move it exactly along the kinematic path.
    """
    v, _ = params.action_twist()  # [K]
    return float(np.abs(v).max()) * params.step_duration + params.contact_tolerance + ACTIVE_MARGIN


def wrap_angle(theta: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return np.remainder(theta + math.pi, 2.0 * math.pi) - math.pi  # [...]


def kinematic_pose(pose: np.ndarray, v: np.ndarray, w: np.ndarray, duration: float) -> np.ndarray:
    """Exact differential-drive pose after ``duration`` at constant (v, w).

    ``pose`` [..., 3]; ``v``, ``w`` broadcast against ``pose[..., 0]`` (e.g. pose [A, E, 1, 3] with v, w [K]
    gives [A, E, K, 3]). Returns the broadcast shape + [3], heading wrapped.
    Straight motion (w == 0) and turning on the spot (v == 0) are the exact special cases of the arc formula.
    """
    x, y, th, v, w = np.broadcast_arrays(pose[..., 0], pose[..., 1], pose[..., 2], v, w)  # [...] each
    dth = w * duration  # [...]
    straight = np.abs(dth) < 1e-12  # [...]
    c0, s0 = np.cos(th), np.sin(th)  # [...]
    th1 = th + dth  # [...]
    safe_w = np.where(straight, 1.0, w)  # [...]
    # arc: x += v/w (sin th1 - sin th), y -= v/w (cos th1 - cos th)
    dx_arc = v / safe_w * (np.sin(th1) - s0)  # [...]
    dy_arc = -v / safe_w * (np.cos(th1) - c0)  # [...]
    dx = np.where(straight, v * duration * c0, dx_arc)  # [...]
    dy = np.where(straight, v * duration * s0, dy_arc)  # [...]
    return np.stack([x + dx, y + dy, wrap_angle(th1)], axis=-1)  # [..., 3]


def action_deltas(params: KheperaParams) -> np.ndarray:
    """Body-frame pose change of each action over one step, [K, 3]: (forward, left, heading change).

    Constant (v, w) per action, so the exact arc is a fixed body-frame displacement: (v/w sin wT, v/w (1 - cos
    wT)) for w != 0, (vT, 0) for w == 0.
    """
    v, w = params.action_twist()  # [K], [K]
    dur = params.step_duration
    dth = w * dur  # [K]
    straight = np.abs(dth) < 1e-12  # [K]
    safe = np.where(straight, 1.0, w)  # [K]
    fwd = np.where(straight, v * dur, v / safe * np.sin(dth))  # [K]
    left = np.where(straight, 0.0, v / safe * (1.0 - np.cos(dth)))  # [K]
    return np.stack([fwd, left, dth], axis=1)  # [K, 3]


def apply_deltas(pose: np.ndarray, deltas: np.ndarray) -> np.ndarray:
    """Poses after body-frame moves: pose [..., 3] and deltas broadcastable [..., 3] -> [..., 3] (wrapped)."""
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])  # [...]
    f, l_, d = deltas[..., 0], deltas[..., 1], deltas[..., 2]  # [...]
    out = np.empty(np.broadcast_shapes(pose.shape, deltas.shape))  # [..., 3]
    out[..., 0] = pose[..., 0] + c * f - s * l_
    out[..., 1] = pose[..., 1] + s * f + c * l_
    out[..., 2] = wrap_angle(pose[..., 2] + d)
    return out  # [..., 3]


def action_poses(
    pose: np.ndarray,
    deltas: np.ndarray,
    actions: np.ndarray | None = None,
    cos_sin: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Kinematic successors of poses [..., 3] under the body-frame moves ``deltas`` [K, 3], in one numba pass.

    Without ``actions``: every action, [..., K, 3] (``apply_deltas(pose[..., None, :], deltas)``); with
    ``actions`` [...] (ints): the chosen one, [..., 3] (``apply_deltas(pose, deltas[actions])``). The same
    floats as ``apply_deltas`` (``_kernels.pose_table`` / ``pose_actions``; cos/sin still by numpy, or
    ``cos_sin`` [...] each: numpy's cos and sin of ``pose[..., 2]`` already computed).
    """
    flat = pose.reshape(-1, 3)  # [M, 3]
    if cos_sin is None:
        c, s = np.cos(flat[:, 2]), np.sin(flat[:, 2])  # [M] each
    else:
        c, s = (np.ascontiguousarray(v, dtype=np.float64).reshape(-1) for v in cos_sin)  # [M] each
    flat = np.ascontiguousarray(flat, dtype=np.float64)  # [M, 3]
    d = np.ascontiguousarray(deltas, dtype=np.float64)  # [K, 3]
    if actions is None:
        out = np.empty((flat.shape[0], d.shape[0], 3))  # [M, K, 3]
        _kernels.pose_table(flat, c, s, d, out)
        return out.reshape(*pose.shape[:-1], d.shape[0], 3)  # [..., K, 3]
    out = np.empty_like(flat)  # [M, 3]
    _kernels.pose_actions(flat, c, s, d, np.ascontiguousarray(actions, dtype=np.int64).reshape(-1), out)
    return out.reshape(pose.shape)  # [..., 3]


@dataclass(frozen=True)
class SensorRays:
    """Body-frame ray geometry of the 8 sensors x J rays, derived from the parameters."""

    origin: np.ndarray  # [K, J, 2] ray start (body frame), inset from the rim
    direction: np.ndarray  # [K, J, 2] unit direction (body frame)
    t_rim: np.ndarray  # [K, J] distance along the ray from its start to the body rim
    length: np.ndarray  # [K, J] cast length: t_rim + sensor_range


def sensor_rays(params: KheperaParams) -> SensorRays:
    """Ray fans at the Webots Khepera1.proto positions, moved onto the rim (radius body_radius - inset)."""
    pos = np.asarray(SENSOR_POSITIONS_WEBOTS, dtype=np.float64)  # [K, 2]
    ang_pos = np.arctan2(pos[:, 1], pos[:, 0])  # [K]
    r0 = params.body_radius - params.ray_inset
    base = np.stack([r0 * np.cos(ang_pos), r0 * np.sin(ang_pos)], axis=1)  # [K, 2]
    j = params.sensor_rays
    half = math.radians(params.sensor_aperture) / 2.0
    offs = np.linspace(-half, half, j) if j > 1 else np.zeros(1)  # [J]
    phi = np.radians(np.asarray(SENSOR_DIRECTIONS_DEG))[:, None] + offs[None, :]  # [K, J]
    direction = np.stack([np.cos(phi), np.sin(phi)], axis=-1)  # [K, J, 2]
    origin = np.broadcast_to(base[:, None, :], direction.shape).copy()  # [K, J, 2]
    ou = (origin * direction).sum(-1)  # [K, J]
    oo = (origin * origin).sum(-1)  # [K, J]
    t_rim = -ou + np.sqrt(ou * ou - (oo - params.body_radius**2))  # [K, J]
    return SensorRays(origin=origin, direction=direction, t_rim=t_rim, length=t_rim + params.sensor_range)


def response(distance: np.ndarray, params: KheperaParams) -> np.ndarray:
    """IR value in [0, 1023] of a surface at ``distance`` metres from the rim (inf = nothing in range)."""
    frac = np.clip(1.0 - np.maximum(distance, 0.0) / params.sensor_range, 0.0, 1.0)  # [...]
    if params.sensor_exponent == 1.0:
        return SENSOR_MAX * frac  # [...]
    return SENSOR_MAX * frac**params.sensor_exponent  # [...]
