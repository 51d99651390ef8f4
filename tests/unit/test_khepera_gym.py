"""Gymnasium front-ends: env_checker, registration (idempotent), the native vector env, rendering."""

import warnings

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

from somtd.envs.khepera.gym_env import ENV_ID, KheperaGymEnv, KheperaVectorEnv, register


def test_check_env_passes():
    env = KheperaGymEnv("office", render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no spec: cannot test other render modes"
        check_env(env, skip_render_check=False)
    env.close()


def test_register_is_idempotent_and_make_works():
    register()
    register()
    assert ENV_ID in gym.registry
    env = gym.make(ENV_ID, arena="cluttered", max_steps=5, render_mode="rgb_array")
    obs, info = env.reset(seed=3)
    assert obs.shape == (8,) and obs.dtype == np.float32 and "pose" in info
    for i in range(5):
        obs, reward, terminated, truncated, info = env.step(2)
        assert reward in (0.0, -1.0) and not terminated and truncated == (i == 4)
        assert {"collision", "distance", "pose"} <= set(info)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] > 100 and frame.shape[1] > 100 and frame.std() > 10
    env.close()


def test_vector_env_same_step_autoreset():
    register()
    venv = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", max_steps=6)
    assert isinstance(venv.unwrapped, KheperaVectorEnv) or isinstance(venv, KheperaVectorEnv)
    obs, _ = venv.reset(seed=1)
    assert obs.shape == (4, 8)
    again, _ = venv.reset(seed=1)
    assert np.array_equal(obs, again)
    for _ in range(6):
        obs, rew, term, trunc, info = venv.step(np.array([0, 1, 2, 2]))
        assert obs.shape == (4, 8) and rew.shape == (4,) and rew.dtype == np.float64
    assert trunc.all() and "final_obs" in info and info["_final_obs"].all()
    assert info["final_obs"].shape == (4, 8)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    venv.close()
