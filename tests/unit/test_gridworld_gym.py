"""Gymnasium front-ends: env checker, registration, determinism, rendering, the native vector env."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import somtd.envs  # noqa: F401  (registers the ids)
from somtd.envs.gridworld_gym import GridWorldEnv, GridWorldVectorEnv
from somtd.envs.registration import GRIDWORLD_ID, register_envs


@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
def test_check_env_passes(render_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gymnasium.make(GRIDWORLD_ID, render_mode=render_mode).unwrapped)


def test_register_is_idempotent():
    spec = gymnasium.spec(GRIDWORLD_ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_envs()
        register_envs()
    assert gymnasium.spec(GRIDWORLD_ID) is spec
    assert spec.entry_point == "somtd.envs.gridworld_gym:GridWorldEnv"
    assert spec.vector_entry_point == "somtd.envs.gridworld_gym:GridWorldVectorEnv"


def test_spaces_mask_and_blocked_move():
    env = gymnasium.make(GRIDWORLD_ID, map_name="tiny5").unwrapped
    assert env.observation_space == gymnasium.spaces.Box(0.0, 1.0, (2,), np.float32)
    assert env.action_space == gymnasium.spaces.Discrete(4)
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.tolist() == [0.0, 0.0]
    assert info["action_mask"].dtype == np.int8 and info["action_mask"].tolist() == [0, 1, 0, 0]
    obs2, reward, term, trunc, info = env.step(2)  # down into a wall: stays, pays
    assert obs2.tolist() == [0.0, 0.0] and reward == -1.0 and not term and not trunc and info["blocked"]
    obs3, _, _, _, info = env.step(1)
    assert obs3.tolist() == [0.0, 0.25] and not info["blocked"] and info["t"] == 2
    with pytest.raises(ValueError):
        env.step(4)


def test_shortest_path_return_and_truncation():
    env = GridWorldEnv("tiny5", max_episode_steps=14)
    env.reset()
    ret = 0.0
    for k in [1, 1, 1, 2, 2, 3, 3, 3, 2, 2, 1, 1, 1, 1]:
        _, r, term, trunc, _ = env.step(k)
        ret += r
    assert term and not trunc and ret == -14.0
    env = GridWorldEnv("tiny5", max_episode_steps=3)
    env.reset()
    flags = [env.step(0)[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    wrapped = gymnasium.make(GRIDWORLD_ID, max_episode_steps=2)  # TimeLimit on top also works
    wrapped.reset()
    assert [wrapped.step(0)[3] for _ in range(2)] == [False, True]


def rollout(seed, steps=120):
    env = gymnasium.make(GRIDWORLD_ID, map_name="rooms17", max_episode_steps=50)
    out = [env.reset(seed=seed)]
    env.action_space.seed(seed)
    for _ in range(steps):
        step = env.step(env.action_space.sample())
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


def test_same_seed_same_trajectory():
    assert data_equivalence(rollout(123), rollout(123), exact=True)
    assert not data_equivalence(rollout(123), rollout(124), exact=True)  # actions differ


def test_render_modes():
    env = GridWorldEnv("tiny5", render_mode="ansi")
    env.reset()
    env.step(1)
    text = env.render()
    assert text.splitlines() == ["SA...", "###.#", "....#", ".####", "....G"]
    env = GridWorldEnv("paper17", render_mode="rgb_array", cell_pixels=8)
    env.reset()
    img = env.render()
    assert img.shape == (136, 136, 3) and img.dtype == np.uint8
    assert img[4, 4].tolist() == [40, 90, 210]  # the agent on the start cell
    assert img[4, 4 * 8 + 4].tolist() == [133, 94, 66]  # (0, 4) is a wall block
    assert GridWorldEnv("tiny5").render() is None


def test_make_vec_vector_entry_point():
    envs = gymnasium.make_vec(GRIDWORLD_ID, num_envs=8, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, GridWorldVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, info = envs.reset(seed=0)
    assert obs.shape == (8, 2) and obs.dtype == np.float32
    assert info["action_mask"].shape == (8, 4)
    envs.action_space.seed(0)
    obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert obs.shape == (8, 2) and rew.shape == term.shape == trunc.shape == (8,)
    assert envs.observation_space.contains(obs)
    envs.close()


def test_vector_env_equals_sync_vector_env():
    """The native vector env and SyncVectorEnv (SAME_STEP) over GridWorldEnv give identical obs, rewards,
    flags and infos (final_obs / final_info included) for random actions with frequent episode ends.
    """
    n, kwargs = 6, {"map_name": "tiny5", "max_episode_steps": 20}
    native = GridWorldVectorEnv(n, **kwargs)
    sync = SyncVectorEnv([lambda: GridWorldEnv(**kwargs) for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP)
    a, b = native.reset(seed=5), sync.reset(seed=5)
    assert data_equivalence(a, b, exact=True)
    dist = native.grid_map.distances_to_goal()
    rng = np.random.default_rng(0)
    counts = np.zeros(3, dtype=int)
    for _ in range(200):
        actions = rng.integers(0, 4, size=n)  # any action, blocked ones included
        for i, (r, c) in enumerate(np.rint(a[0] * 4).astype(int)):  # mostly greedy, so episodes end both ways
            moves = [(r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)]
            good = [k for k, (y, x) in enumerate(moves) if 0 <= y < 5 and 0 <= x < 5 and dist[y][x] == dist[r][c] - 1]
            if rng.random() < 0.85:
                actions[i] = good[0]
        a, b = native.step(actions), sync.step(actions)
        assert data_equivalence(a, b, exact=True), (a, b)
        counts += [a[2].sum(), a[3].sum(), a[4].get("blocked", np.zeros(n)).sum()]
    assert (counts > 0).all(), counts
    # an all-finished step (every env truncates at once) has no top-level "blocked" key, like SyncVectorEnv
    native.reset(seed=0)
    sync.reset(seed=0)
    for _ in range(20):
        a, b = native.step(np.zeros(n, dtype=np.int64)), sync.step(np.zeros(n, dtype=np.int64))
        assert data_equivalence(a, b, exact=True), (a, b)
    assert a[3].all() and "blocked" not in a[4]


def test_vector_env_partial_reset():
    envs = GridWorldVectorEnv(3, map_name="tiny5")
    envs.reset()
    envs.step(np.array([1, 1, 1]))
    obs, info = envs.reset(options={"reset_mask": np.array([True, False, True])})
    assert obs.tolist() == [[0.0, 0.0], [0.0, 0.25], [0.0, 0.0]]
    assert info["t"].tolist() == [0, 1, 0]
    with pytest.raises(ValueError):
        envs.step(np.array([1, 1, 4]))


def test_importing_somtd_envs_registers_khepera_too():  # somtd.envs is imported at the top of this module
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("somtd/Khepera-v0", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    obs, info = env.reset(seed=3)
    assert obs.shape == (8,) and env.render().ndim == 3
