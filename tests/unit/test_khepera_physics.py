"""pymunk physics of the Khepera worlds: no tunnelling, bounded overlap, exact free motion.

Stated tolerance: a robot overlaps a wall or block by at most one physics substep's travel plus pymunk's
collision slop (2.5 mm + 0.1 mm with the defaults), and its centre never enters an obstacle or leaves the
desk. The overlap is measured with ``clearance_np``, an oracle independent of the env's culled geometry code.
"""

import math

import numpy as np
import pytest
import torch

from somtd.envs.khepera import KheperaEnv, KheperaParams
from somtd.envs.khepera.arena import clearance_np, parse_arena
from somtd.envs.khepera.physics import PhysicsWorlds
from somtd.envs.khepera.robot import action_deltas, active_reach, apply_deltas, kinematic_pose

SCENES = {
    # name: (arena yaml, target point the robots drive at)
    "wall": ("size: [0.4, 0.3]\n", (0.4, 0.15)),
    "box_at_angle": (
        "size: [0.6, 0.6]\nobstacles:\n  - {type: box, center: [0.3, 0.3], size: [0.12, 0.06], angle: 30}\n",
        (0.3, 0.3),
    ),
    "circle": ("size: [0.6, 0.6]\nobstacles:\n  - {type: circle, center: [0.3, 0.3], radius: 0.04}\n", (0.3, 0.3)),
    "thin_box": (
        "size: [0.6, 0.6]\nobstacles:\n  - {type: box, center: [0.3, 0.3], size: [0.005, 0.3], angle: 10}\n",
        (0.3, 0.3),
    ),
}


def _drive_forward(arena, params, target, steps, worlds=4):
    """Robots start around ``target`` (or before a wall target) facing it, then only drive forward."""
    env = KheperaEnv(arena, params, num_agents=1, num_envs=worlds, max_steps=10 * steps, seeds=torch.tensor([0]))
    state, _ = env.reset()
    tx, ty = target
    w, h = arena.size
    pose = np.zeros((1, worlds, 3))  # [1, E, 3]
    for e in range(worlds):
        if tx >= w:  # the wall: start at various heights, aimed at the wall at various angles
            y0 = 0.06 + (h - 0.12) * e / max(worlds - 1, 1)
            ang = math.radians(-50 + 100 * e / max(worlds - 1, 1))
            pose[0, e] = (w - 0.1, y0, ang)
        else:
            phi = 2 * math.pi * e / worlds + 0.3
            x0, y0 = tx + 0.17 * math.cos(phi), ty + 0.17 * math.sin(phi)
            pose[0, e] = (x0, y0, math.atan2(ty - y0, tx - x0) + 0.05 * (e % 3 - 1))
    state = env.set_state({**env.get_state(state), "pose": torch.from_numpy(pose)})
    fwd = torch.full((1, worlds), 2, dtype=torch.int64)  # [1, E]
    worst = np.inf
    contacts = 0
    for _ in range(steps):
        res = env.step(state, fwd)
        state = res.state
        p = res.info["pose"][0].numpy()  # [E, 3]
        assert np.all((p[:, 0] > 0) & (p[:, 0] < w) & (p[:, 1] > 0) & (p[:, 1] < h)), "robot left the desk"
        gap = clearance_np(arena, p[:, :2]) - params.body_radius  # [E] (< -radius: centre inside)
        worst = min(worst, float(gap.min()))
        contacts += int(res.info["collision"].sum())
    return worst, contacts


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_no_tunnelling_driving_into_obstacles(scene):
    text, target = SCENES[scene]
    params = KheperaParams()
    if scene == "thin_box":  # 5 mm thick block at 5x the default speed: 6.25 mm per substep
        params = KheperaParams(forward_speed=0.5, physics_substeps=8)
    v = max(abs(params.forward_speed), abs(params.turn_speed))
    tolerance = v * params.step_duration / params.physics_substeps + params.collision_slop + 1e-4
    worst, contacts = _drive_forward(parse_arena(text, source=scene), params, target, steps=2000)
    assert contacts > 1000, "the robots should be pressing against the obstacle most of the time"
    assert worst > -tolerance, f"{scene}: overlap {-1000 * worst:.2f} mm > {1000 * tolerance:.2f} mm"


def test_overlap_bounded_random_policy_cluttered():
    params = KheperaParams()
    env = KheperaEnv("cluttered", params, num_agents=1, num_envs=32, max_steps=200, seeds=torch.tensor([4]))
    state, _ = env.reset()
    gen = torch.Generator().manual_seed(0)
    worst = np.inf
    for _ in range(400):
        turn = torch.randint(0, 2, (1, 32), generator=gen)  # [1, E]
        act = torch.where(torch.rand(1, 32, generator=gen) < 0.7, 2, turn)  # [1, E]
        res = env.step(state, act)
        state = res.state
        p = res.info["pose"][0].numpy()  # [E, 3]
        worst = min(worst, float((clearance_np(env.arena, p[:, :2]) - params.body_radius).min()))
    assert worst > -(0.0025 + params.collision_slop + 1e-4)


@pytest.mark.parametrize("turn_forward", [0.0, 0.03])
def test_free_motion_is_exact_kinematics(turn_forward):
    params = KheperaParams(turn_forward_speed=turn_forward)
    arena = parse_arena("size: [2.0, 2.0]\n")
    phys = PhysicsWorlds(arena, params, num_agents=2, num_envs=5)
    rng = np.random.default_rng(0)
    pose = np.concatenate([rng.uniform(0.8, 1.2, (2, 5, 2)), rng.uniform(-3, 3, (2, 5, 1))], -1)  # [A, E, 3]
    v, w = params.action_twist()  # [K], [K]
    for _ in range(20):
        act = rng.integers(0, 3, (2, 5))  # [A, E]
        new, kinematic = phys.step(pose, act)  # [A, E, 3], [A, E]
        assert kinematic.all()  # nothing touched: snapped to the kinematic pose
        exact = kinematic_pose(pose, v[act], w[act], params.step_duration)  # [A, E, 3]
        fast = apply_deltas(pose, action_deltas(params)[act])  # [A, E, 3]
        assert np.abs(new - exact).max() < 1e-12
        assert np.abs(fast - exact).max() < 1e-12
        pose = new


def test_params_reject_tunnelling_speeds():
    with pytest.raises(ValueError, match="physics_substeps"):
        KheperaParams(forward_speed=0.5)
    with pytest.raises(ValueError, match="max_wheel_speed"):
        KheperaParams(forward_speed=1.5, physics_substeps=40)


def test_kinematic_shortcut_equals_full_simulation():
    """Robots far from everything move kinematically; simulating every robot gives the same poses."""
    params = KheperaParams()
    env = KheperaEnv("office", params, num_agents=1, num_envs=32, seeds=torch.tensor([1]))
    state, _ = env.reset()
    full = PhysicsWorlds(env.arena, params, 1, 32)
    hybrid = PhysicsWorlds(env.arena, params, 1, 32)
    pa = pb = state.pose.numpy().copy()  # [1, E, 3]
    reach = active_reach(params)
    rng = np.random.default_rng(0)
    simulated = 0.0
    for _ in range(150):
        act = np.where(rng.random((1, 32)) < 0.7, 2, rng.integers(0, 2, (1, 32)))  # [1, E]
        pa, _ = full.step(pa, act)
        active = env.geometry.clearance(pb[0, :, :2])[None] < reach  # [1, E]
        simulated += active.mean()
        pb, _ = hybrid.step(pb, act, active)
        assert np.abs(pa - pb).max() < 1e-9
    assert 0.1 < simulated / 150 < 0.9
