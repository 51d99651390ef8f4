"""The numba geometry kernels (``somtd.envs.khepera._kernels``) give the numpy reference path's floats exactly.

Every case runs the same query twice on one ``ArenaGeometry``, with ``use_kernels`` off (numpy) and on, and asserts
equality bit for bit (``assert_array_equal``: a zero distance may differ in sign only, which no reading sees).
Poses cover the whole desk and beyond its edges, headings far outside [-pi, pi) and on heading-bin edges, robots
inside blocks, several arenas (blocks, circles, none) and parameter sets (ray count, response exponent).
"""

import math

import numpy as np
import pytest
import torch

from somtd.envs.khepera import KheperaEnv, KheperaParams
from somtd.envs.khepera.arena import parse_arena
from somtd.envs.khepera.robot import action_deltas, action_poses, apply_deltas

CIRCLES = parse_arena(
    "size: [0.5, 0.4]\nobstacles:\n  - {type: box, center: [0.2, 0.2], size: [0.06, 0.03], angle: 30}\n"
    "  - {type: circle, center: [0.35, 0.12], radius: 0.03}\n  - {type: circle, center: [0.1, 0.3], radius: 0.015}\n",
    source="circles-test",
)


def _geometry(arena, params=None):
    return KheperaEnv(arena, params, num_agents=1, num_envs=1, seeds=torch.tensor([0])).geometry


def _poses(geom, n, seed):
    """[n, 3] poses: uniform over the desk and 2 cm beyond, headings in [-20, 20], some on heading-bin edges."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.02, geom.width + 0.02, n)  # [n]
    y = rng.uniform(-0.02, geom.height + 0.02, n)  # [n]
    th = rng.uniform(-20.0, 20.0, n)  # [n]
    edges = 2.0 * math.pi * rng.integers(-40, 40, n // 4) / geom.params.heading_bins  # [n/4] bin edges
    th[: edges.shape[0]] = edges
    return np.stack([x, y, th], axis=1)  # [n, 3]


def _both(geom, fn):
    """``fn(geom)`` with the numpy path and with the kernels (the class default restored after)."""
    out = []
    for use in (False, True):
        geom.use_kernels = use
        try:
            out.append(fn(geom))
        finally:
            del geom.use_kernels
    return out


@pytest.mark.parametrize("arena", ["office", "cluttered", "empty", CIRCLES])
@pytest.mark.parametrize("params", [None, KheperaParams(sensor_rays=1), KheperaParams(sensor_exponent=2.0)])
def test_ray_casting_equals_numpy(arena, params):
    geom = _geometry(arena, params)
    pose = _poses(geom, 3000, seed=1)  # [Q, 3]
    hits_np, hits_k = _both(geom, lambda g: g._first_hits(pose))  # [J, Q*K] each
    assert np.isfinite(hits_np).any()  # something is in reach of some ray
    np.testing.assert_array_equal(hits_k, hits_np)
    vals_np, vals_k = _both(geom, lambda g: g.sensor_values(pose))  # [Q, K] each
    assert (vals_np > 0).mean() > 0.05
    np.testing.assert_array_equal(vals_k, vals_np)
    ray_np, ray_k = _both(geom, lambda g: g.ray_hits(pose))  # [Q, K, J] each
    np.testing.assert_array_equal(ray_k, ray_np)


def test_ray_casting_strided_and_empty_queries():
    geom = _geometry("office")
    pose = _poses(geom, 400, seed=2)[::2]  # [200, 3] a strided view
    a, b = _both(geom, lambda g: g.sensor_values(pose))  # [200, K] each
    np.testing.assert_array_equal(b, a)
    a, b = _both(geom, lambda g: g.sensor_values(np.zeros((0, 3))))  # [0, K] each
    assert a.shape == b.shape == (0, 8)


@pytest.mark.parametrize("arena", ["office", "cluttered", "empty", CIRCLES])
def test_clearance_equals_numpy(arena):
    geom = _geometry(arena)
    xy = _poses(geom, 5000, seed=3)[:, :2]  # [Q, 2]
    a, b = _both(geom, lambda g: g.clearance(xy))  # [Q] each
    assert (a < 0).any() and (a < geom.near_margin).any()  # overlaps and exact near clearances are covered
    np.testing.assert_array_equal(b, a)
    a, b = _both(geom, lambda g: g.clearance(xy[::3]))  # strided
    np.testing.assert_array_equal(b, a)


@pytest.mark.parametrize("arena", ["office", "cluttered", CIRCLES])
@pytest.mark.parametrize("iterations", [1, 3])
def test_push_out_equals_numpy(arena, iterations):
    geom = _geometry(arena)
    xy = _poses(geom, 4000, seed=4)[:, :2]  # [Q, 2] many overlap a wall, block or circle
    assert (geom.clearance(xy) < 0).mean() > 0.02
    a, b = _both(geom, lambda g: g.push_out(xy, iterations))  # [Q, 2] each
    assert not np.array_equal(a, xy)
    np.testing.assert_array_equal(b, a)
    np.testing.assert_array_equal(b[::2], _both(geom, lambda g: g.push_out(xy[::2], iterations))[1])  # strided


def test_action_poses_equal_apply_deltas():
    params = KheperaParams(turn_forward_speed=0.02)  # arcs: every action moves and turns
    deltas = action_deltas(params)  # [K, 3]
    rng = np.random.default_rng(5)
    pose = np.stack([rng.uniform(0, 1, (2, 300)), rng.uniform(0, 1, (2, 300)), rng.uniform(-20, 20, (2, 300))], -1)
    pose[0, :40, 2] = math.pi * rng.integers(-6, 6, 40)  # [40] headings on multiples of pi (wrap edges)
    np.testing.assert_array_equal(action_poses(pose, deltas), apply_deltas(pose[..., None, :], deltas))  # [2,300,K,3]
    act = rng.integers(0, deltas.shape[0], (2, 300))  # [2, 300]
    np.testing.assert_array_equal(action_poses(pose, deltas, act), apply_deltas(pose, deltas[act]))  # [2, 300, 3]


@pytest.mark.parametrize("arena", ["office", CIRCLES])
@pytest.mark.parametrize("turn_forward", [0.0, 0.02])
def test_predict_equals_numpy(arena, turn_forward):
    geom = _geometry(arena, KheperaParams(turn_forward_speed=turn_forward))
    pose = _poses(geom, 3000, seed=6)  # [M, 3]
    deltas = action_deltas(geom.params) * 3.0  # [K, 3] longer moves: more of them end in an overlap
    clear = geom.clearance(pose[:, :2])  # [M]
    a, b = _both(geom, lambda g: g.predict(pose, deltas, clear))  # ([M, K, 3], [M, K], [M, K]) each
    assert a[2].any() and not a[2].all()  # some predictions were pushed out, not all
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(y, x)


def _trajectory(params, kernels, steps=40, model_every=1):
    """Every output of ``step`` and ``model`` (and the states) of 2 agents x 24 worlds under fixed random actions.

    ``kernels`` selects the fused step / model kernels or the numpy reference (``use_kernels`` on the shared
    geometry, restored after). Steps not divisible by ``model_every`` run without a look-ahead of their state.
    """
    env = KheperaEnv("cluttered", params, num_agents=2, num_envs=24, max_steps=7, seeds=torch.tensor([3, 11]))
    rng = np.random.default_rng(7)
    out = []
    env.geometry.use_kernels = kernels
    try:
        state, obs = env.reset()  # _, [A, E, 8]
        for i in range(steps):
            if i % model_every == 0:
                m = env.model(state)
                out += [m.next_obs, m.reward, m.terminated, m.valid, m.collision, m.pose]
            act = torch.from_numpy(rng.integers(0, 3, (2, 24)))  # [A, E] random actions pile robots at walls
            r = env.step(state, act)
            out += [r.obs, r.next_obs, r.reward, r.terminated, r.truncated, *r.info.values()]
            state = r.state
            out += [state.pose, state.t, state.episode, state.clearance, state.prev_action, torch.tensor(state.clock)]
    finally:
        del env.geometry.use_kernels
    return out


@pytest.mark.parametrize(
    ("params", "model_every"),
    [
        (None, 1),
        (KheperaParams(forward_reward=50.0, turn_reversal_cost=0.3, collision_reward=-2.0), 1),
        (KheperaParams(noise_std=20.0, collision_ends_episode=True, forward_reward=10.0), 2),
        (KheperaParams(model_contact=False, turn_forward_speed=0.02), 3),
    ],
)
def test_fused_step_and_model_equal_numpy(params, model_every):
    ref = _trajectory(params, False, model_every=model_every)
    fused = _trajectory(params, True, model_every=model_every)
    assert len(ref) == len(fused)
    for a, b in zip(ref, fused, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape
        assert torch.equal(a, b)
    collided = torch.stack([x for x in ref if x.dtype == torch.bool and x.dim() == 2]).any()
    assert collided  # contacts (re-evaluated robots) and episode ends are covered


def test_step_after_a_numpy_look_ahead_equals_numpy():
    """A look-ahead computed on the numpy path, then ``step`` with the kernels: the all-numpy result."""
    params = KheperaParams(forward_reward=50.0, turn_reversal_cost=0.3)
    out = []
    for kernels in (False, True):
        env = KheperaEnv("office", params, num_agents=1, num_envs=32, seeds=torch.tensor([5]))
        state, _ = env.reset()  # _, [A, E, 8]
        act = torch.from_numpy(np.random.default_rng(8).integers(0, 3, (1, 32)))  # [A, E]
        env.geometry.use_kernels = False
        try:
            env.model(state)
        finally:
            del env.geometry.use_kernels
        env.geometry.use_kernels = kernels
        try:
            r = env.step(state, act)
        finally:
            del env.geometry.use_kernels
        out.append([r.obs, r.reward, r.state.pose, r.state.clearance, *r.info.values()])
    for a, b in zip(*out, strict=True):
        assert a.dtype == b.dtype and torch.equal(a, b)
