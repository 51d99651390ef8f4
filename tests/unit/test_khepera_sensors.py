"""IR sensors: the documented response curve at known wall distances, and batched casting == pymunk reference.

Agreement tolerance between the batched numpy ray casting and pymunk's ``segment_query_first`` (one ray at a
time): 1e-6 raw units (of 0..1023) per sensor; the two differ only by float rounding.
"""

import math

import numpy as np
import pytest
import torch

from somtd.envs.khepera import KheperaEnv, KheperaParams
from somtd.envs.khepera.arena import parse_arena
from somtd.envs.khepera.robot import SENSOR_DIRECTIONS_DEG, SENSOR_POSITIONS_WEBOTS

EMPTY = parse_arena("size: [0.6, 0.6]\n", source="empty-test")


def _env(params, arena=EMPTY, worlds=1):
    return KheperaEnv(arena, params, num_agents=1, num_envs=worlds, seeds=torch.tensor([0]))


def _expected(params, sensor, wall_gap, ray_offsets_deg):
    """Independent trig: a robot facing a flat wall (perpendicular to ``sensor``'s axis) at distance
    ``wall_gap`` from its centre; the reading is the mean over rays of 1023 (1 - d / range)^exponent, d the
    distance along the ray from where it leaves the body to the wall.
    """
    r, inset = params.body_radius, params.ray_inset
    fx, fy = SENSOR_POSITIONS_WEBOTS[sensor]
    psi = math.atan2(fy, fx)
    axis = math.radians(SENSOR_DIRECTIONS_DEG[sensor])
    ox, oy = (r - inset) * math.cos(psi), (r - inset) * math.sin(psi)
    vals = []
    for off in ray_offsets_deg:
        phi = axis + math.radians(off)
        ux, uy = math.cos(phi), math.sin(phi)
        # along the sensor axis the wall is at distance wall_gap from the centre
        along_axis = ox * math.cos(axis) + oy * math.sin(axis)
        t_wall = (wall_gap - along_axis) / (ux * math.cos(axis) + uy * math.sin(axis))
        b = ox * ux + oy * uy
        t_rim = -b + math.sqrt(b * b - (ox * ox + oy * oy - r * r))
        d = max(t_wall - t_rim, 0.0)
        vals.append(1023.0 * max(0.0, 1.0 - d / params.sensor_range) ** params.sensor_exponent)
    return float(np.mean(vals))


@pytest.mark.parametrize("exponent", [1.0, 2.0])
@pytest.mark.parametrize("rays", [1, 3])
def test_flat_wall_response_curve(exponent, rays):
    params = KheperaParams(sensor_rays=rays, sensor_exponent=exponent)
    env = _env(params)
    half = params.sensor_aperture / 2
    offsets = [0.0] if rays == 1 else list(np.linspace(-half, half, rays))
    w, h = EMPTY.size
    for sensor, heading in (
        (2, 0.0),
        (3, 0.0),
        (0, -math.radians(85)),
        (5, math.radians(85)),
        (6, math.pi),
        (7, math.pi),
    ):
        axis = heading + math.radians(SENSOR_DIRECTIONS_DEG[sensor])
        for gap in (0.028, 0.03, 0.04, 0.05, 0.06, 0.07, 0.09):  # centre to the wall along the axis
            # put the robot so that the wall the sensor faces (the +x wall) is ``gap`` away along its axis
            assert abs(math.cos(axis) - 1.0) < 1e-9
            pose = np.array([[w - gap, h / 2, heading]])  # [1, 3]
            got = env.geometry.sensor_values(pose)[0, sensor]
            want = _expected(params, sensor, gap, offsets)
            assert got == pytest.approx(want, abs=1e-9), (sensor, gap)


def test_curve_shape_and_range():
    params = KheperaParams(sensor_rays=1)
    env = _env(params)
    w, h = EMPTY.size
    gaps = np.linspace(0.0, 0.06, 25)  # [G] rim of the front sensors to the wall (approx.)
    poses = np.stack([w - params.body_radius - gaps, np.full_like(gaps, h / 2), np.zeros_like(gaps)], 1)  # [G,3]
    front = env.geometry.sensor_values(poses)[:, 2]  # [G]
    assert np.all(np.diff(front) <= 1e-9) and front[0] > 1000
    assert front[-1] == 0.0
    far = env.geometry.sensor_values(np.array([[w / 2, h / 2, 0.3]]))  # [1, 8]
    assert np.all(far == 0.0)


def _random_arena(rng):
    lines = ["size: [0.7, 0.5]", "obstacles:"]
    for _ in range(6):
        lines.append(
            f"  - {{type: box, center: [{rng.uniform(0.12, 0.58):.3f}, {rng.uniform(0.12, 0.38):.3f}], "
            f"size: [{rng.uniform(0.01, 0.12):.3f}, {rng.uniform(0.01, 0.12):.3f}], "
            f"angle: {rng.uniform(-90, 90):.1f}}}"
        )
    for _ in range(3):
        lines.append(
            f"  - {{type: circle, center: [{rng.uniform(0.1, 0.6):.3f}, {rng.uniform(0.1, 0.4):.3f}], "
            f"radius: {rng.uniform(0.01, 0.05):.3f}}}"
        )
    return parse_arena("\n".join(lines) + "\n", source="random")


@pytest.mark.parametrize("arena_name", ["office", "cluttered", "random0", "random1"])
def test_batched_equals_pymunk_reference(arena_name):
    rng = np.random.default_rng(sum(map(ord, arena_name)))
    arena = _random_arena(rng) if arena_name.startswith("random") else arena_name
    params = KheperaParams(sensor_rays=3)
    env = KheperaEnv(arena, params, num_agents=2, num_envs=3, seeds=torch.tensor([0, 1]))
    w, h = env.arena.size
    u = rng.random((400, 32, 3))  # [M, C, 3]
    # poses down to touching (and 1 mm into) the geometry, where the rays start right at the surfaces
    poses, ok = env.geometry.sample_free_poses(u, -0.001, (0.0, 0.0, w, h))  # [M, 3], [M]
    poses = poses[ok]  # [M', 3]
    batched = env.geometry.sensor_values(poses)  # [M', 8]
    ref = env.reference_sensor_values(poses, agent=1, world=2)  # [M', 8]
    assert (batched > 0).any(axis=1).mean() > 0.3, "the scene should exercise the sensors"
    np.testing.assert_allclose(batched, ref, rtol=0, atol=1e-6)
    hits = env.geometry.ray_hits(poses)  # [M', K, J]
    ref_hits = env.physics.reference_ray_hits(0, 0, poses, env.geometry.rays)  # [M', K, J]
    assert np.array_equal(np.isfinite(hits), np.isfinite(ref_hits))


def test_noise_is_seeded_and_clipped():
    params = KheperaParams(noise_std=30.0)
    a = KheperaEnv("office", params, num_agents=2, num_envs=8, seeds=torch.tensor([3, 4]))
    b = KheperaEnv("office", params, num_agents=1, num_envs=8, seeds=torch.tensor([4]))
    sa, oa = a.reset()
    sb, ob = b.reset()
    assert torch.equal(oa[1], ob[0])
    assert oa.min() >= 0.0 and oa.max() <= 1.0
    clean = a.observe(sa)  # [A, E, 8]
    assert not torch.equal(clean, oa) and (clean - oa).abs().max() < 6 * 30.0 / 1023
