"""``env.khepera.arena: random`` (issue 16): seeded layouts, population = solo, free start poses, one-line errors."""

import dataclasses

import numpy as np
import pytest
import torch

from somtd.config import ConfigError, load_config
from somtd.envs.khepera.arena import ArenaError, builtin_arenas, clearance_np, load_arena, random_arena
from somtd.envs.khepera.env import KheperaEnv
from somtd.envs.khepera.params import KheperaParams, RandomArenaParams
from somtd.population import build_env

SMALL = RandomArenaParams(obstacles=4, size=(0.4, 0.4), layouts=4, seed=3)
"""Four 40 x 40 cm desks: cheap to build, enough to see the layouts change."""


def _run(seeds: list[int], steps: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses [A, T, 3], observations [A, T, 8] and collisions [A, T] of a random-action walk (seeded per agent)."""
    env = KheperaEnv(load_arena("random", SMALL), num_agents=len(seeds), max_steps=20, seeds=torch.tensor(seeds))
    state, obs = env.reset()
    table = torch.tensor(np.stack([np.random.default_rng(s).integers(0, 3, steps) for s in seeds]))  # [A, T]
    poses, obss, cols = [], [], []
    for t in range(steps):
        act = table[:, t : t + 1]  # [A, 1] agent k's actions depend on its seed only
        env.model(state)
        res = env.step(state, act)
        poses.append(res.info["pose"][:, 0].numpy())  # [A, 3]
        obss.append(res.obs[:, 0].numpy())  # [A, 8]
        cols.append(res.info["collision"][:, 0].numpy())  # [A]
        state = res.state
    return np.stack(poses, 1), np.stack(obss, 1), np.stack(cols, 1)  # [A, T, 3], [A, T, 8], [A, T]


def test_layouts_are_seeded_and_inside_their_desks():
    a, b = random_arena(SMALL), random_arena(dataclasses.replace(SMALL))
    assert a == b and "random" in builtin_arenas()
    other = random_arena(dataclasses.replace(SMALL, seed=4))
    assert other.boxes != a.boxes or other.circles != a.circles
    assert len(a.tiles) == 4
    for i in range(4):
        desk, (x0, y0) = a.tile_arena(i)
        assert desk.size == pytest.approx((0.4, 0.4))
        assert len(desk.boxes) + len(desk.circles) == SMALL.obstacles  # walls between desks are not in a desk
        for box in desk.boxes:
            c = box.corners()  # [4, 2]
            assert c.min() >= -1e-9 and c.max() <= 0.4 + 1e-9
        for circ in desk.circles:
            assert SMALL.min_size / 2 <= circ.radius <= SMALL.max_size / 2
    # the four layouts differ from each other
    descs = {tuple(sorted((round(b.center[0] - x0, 6), round(b.center[1] - y0, 6)) for b in d.boxes))
             for d, (x0, y0) in (a.tile_arena(i) for i in range(4))}  # fmt: skip
    assert len(descs) == 4


def test_same_seed_same_run_and_agent_k_equals_solo():
    seeds = [11, 12, 13]
    pose, obs, col = _run(seeds)
    pose2, obs2, col2 = _run(seeds)
    assert np.array_equal(pose, pose2) and np.array_equal(obs, obs2) and np.array_equal(col, col2)
    for k, s in enumerate(seeds):
        p1, o1, c1 = _run([s])
        assert np.array_equal(p1[0], pose[k]) and np.array_equal(o1[0], obs[k]) and np.array_equal(c1[0], col[k])
    assert not np.array_equal(pose[0], pose[1])


def test_start_poses_are_free_and_episodes_see_different_layouts_and_stay_in_their_desk():
    arena = load_arena("random", SMALL)
    params = KheperaParams()
    env = KheperaEnv(arena, params, num_agents=2, num_envs=8, max_steps=15, seeds=torch.tensor([5, 6]))
    state, _ = env.reset()
    tiles_seen = set()
    for episode in range(6):
        start = state.pose.numpy().reshape(-1, 3)  # [A*E, 3]
        gap = clearance_np(arena, start[:, :2]) - params.body_radius  # [A*E]
        assert gap.min() >= params.start_clearance - 1e-12  # no obstacle overlaps (or touches) a start pose
        tiles = [arena.tile_of(x, y) for x, y in start[:, :2]]
        assert min(tiles) >= 0
        tiles_seen |= set(tiles)
        gen = torch.Generator().manual_seed(episode)
        for _ in range(15):
            res = env.step(state, torch.randint(0, 3, (2, 8), generator=gen))  # [A, E]
            now = res.info["pose"].numpy().reshape(-1, 3)  # [A*E, 3]
            assert [arena.tile_of(x, y) for x, y in now[:, :2]] == tiles  # the walls keep the robot in its desk
            state = res.state
        assert bool(res.truncated.all())
    assert tiles_seen == {0, 1, 2, 3}


@pytest.mark.parametrize(
    "override, key",
    [
        ("env.khepera.random.obstacles=-1", "env.khepera.random.obstacles"),
        ("env.khepera.random.obstacles=60", "env.khepera.random.obstacles"),
        ("env.khepera.random.min_size=0", "env.khepera.random.min_size"),
        ("env.khepera.random.max_size=0.01", "env.khepera.random.max_size"),
        ("env.khepera.random.max_size=0.5", "env.khepera.random.max_size"),
        ("env.khepera.random.layouts=0", "env.khepera.random.layouts"),
        ("env.khepera.random.size=[0.1, 0.6]", "env.khepera.random.size"),
        ("env.khepera.random.colour=red", "env.khepera.random.colour"),
    ],
)
def test_bad_random_settings_are_one_line_config_errors(override, key):
    with pytest.raises(ConfigError) as e:
        load_config("khepera.yaml", ["env.khepera.arena=random", override])
    msg = str(e.value)
    assert msg.startswith(key + ":") and "\n" not in msg


def test_config_builds_the_configured_layouts():
    cfg = load_config("khepera.yaml", ["env.khepera.arena=random", "env.khepera.random.layouts=4",
                                       "env.khepera.random.size=[0.4, 0.4]", "env.khepera.random.obstacles=4",
                                       "env.khepera.random.seed=3"])  # fmt: skip
    env = build_env(cfg, 1, torch.tensor([0]), torch.device("cpu"))
    assert env.arena == random_arena(SMALL)
    with pytest.raises(ArenaError, match="random: obstacles"):
        random_arena(RandomArenaParams(obstacles=-2))
