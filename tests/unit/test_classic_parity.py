"""Parity of the native classic-control envs with the installed Gymnasium (same start states, same actions)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch

from somtd.envs.classic import Acrobot, CartPole, MountainCar


def _policy(name: str, rng: np.random.Generator, s: np.ndarray) -> int:
    if name == "acrobot":  # energy pumping: torque along the first link's velocity (episodes of ~100 steps)
        return 2 if s[2] > 0 else 0
    if name == "mountaincar":  # mostly pushing along the velocity, so episodes terminate as well as truncate
        return int(rng.integers(0, 3)) if rng.random() < 0.3 else (2 if s[1] >= 0 else 0)
    return int(rng.integers(0, 2))


def _drive(cls, episodes: int, seed: int, compare_steps: int | None):
    """Run native and Gymnasium side by side; returns (max state error, episode lengths native, gym)."""
    name = cls.kind
    env = cls(1, 1, None, torch.tensor([seed]))
    g = gymnasium.make(cls.gym_id)
    state, obs = env.reset()
    g.reset(seed=seed)
    g.unwrapped.state = state.s[0, 0].numpy().copy()
    rng = np.random.default_rng(seed)
    worst, t, lens_n = 0.0, 0, []
    while len(lens_n) < episodes:
        s_now = state.s[0, 0].numpy()
        a = _policy(name, rng, s_now)
        res = env.step(state, torch.tensor([[a]]))
        go, gr, gterm, gtrunc, _ = g.step(a)
        t += 1
        finished = bool(res.terminated[0, 0] or res.truncated[0, 0])
        succ = (env.successor(state.s, torch.tensor([[a]])) if finished else res.state.s)[0, 0].numpy()
        gs = np.asarray(g.unwrapped.state, dtype=np.float64)
        if compare_steps is None or t <= compare_steps:
            err = float(np.abs(succ - gs).max())
            worst = max(worst, err)
            assert err < 1e-6, (name, len(lens_n), t, err)
            raw = env.raw_obs(env.state_at(torch.from_numpy(succ).view(1, 1, -1)))[0, 0].numpy()
            np.testing.assert_allclose(raw, go, atol=1e-6, rtol=0)
            assert float(res.reward[0, 0]) == gr
            assert bool(res.terminated[0, 0]) == gterm
            assert bool(res.truncated[0, 0]) == (gtrunc and not gterm)
        if finished or (compare_steps is not None and t == compare_steps):
            lens_n.append(t)
            if not finished:  # a fresh episode from a new start state (the native env's next one)
                nxt = env.start_states(torch.tensor([0]), torch.tensor([0]), torch.tensor([len(lens_n)]))
                res.state = env.state_at(nxt.view(1, 1, -1))
            t = 0
            g.reset()
            g.unwrapped.state = res.state.s[0, 0].numpy().copy()
        state = res.state
    return worst, lens_n


@pytest.mark.parametrize("cls", [MountainCar, CartPole])
def test_whole_episodes_match_gymnasium(cls):
    worst, lens = _drive(cls, episodes=20 if cls is CartPole else 4, seed=3, compare_steps=None)
    assert worst < 1e-6
    assert len(lens) >= 4


def test_acrobot_first_100_steps_match_gymnasium():
    worst, lens = _drive(Acrobot, episodes=5, seed=4, compare_steps=100)
    assert worst < 1e-6


def test_raw_obs_is_gymnasiums_observation():
    env = CartPole(1, 1, None, torch.tensor([0]))
    g = gymnasium.make("CartPole-v1")
    state, _ = env.reset()
    g.reset(seed=0)
    g.unwrapped.state = state.s[0, 0].numpy().copy()
    go, *_ = g.step(1)
    res = env.step(state, torch.tensor([[1]]))
    np.testing.assert_array_equal(env.raw_obs(res.state)[0, 0].numpy(), go)


def _gym_acrobot_lengths(starts: np.ndarray) -> list[int]:
    g = gymnasium.make("Acrobot-v1")
    g.reset(seed=0)
    lens = []
    for s0 in starts:
        g.reset()
        g.unwrapped.state = s0.copy()
        t, done = 0, False
        while not done:
            s = g.unwrapped.state
            _, _, term, trunc, _ = g.step(2 if s[2] > 0 else 0)
            t += 1
            done = term or trunc
        lens.append(t)
    return lens


@pytest.mark.slow
def test_acrobot_episode_length_distribution():
    """100 episodes under a fixed policy: the same start states give the same length distribution (KS test)."""
    from scipy.stats import ks_2samp

    env = Acrobot(1, 100, None, torch.tensor([11]))
    state, _ = env.reset()
    starts = state.s[0].numpy().copy()
    lens = torch.zeros(100, dtype=torch.long)
    active = torch.ones(100, dtype=torch.bool)
    while active.any():
        a = torch.where(state.s[..., 2] > 0, 2, 0)
        res = env.step(state, a)
        fin = (res.terminated | res.truncated)[0] & active
        lens[fin] = res.info["t"][0][fin]
        active &= ~fin
        state = res.state
    native = lens.tolist()
    gym_lens = _gym_acrobot_lengths(starts)
    assert abs(np.mean(native) - np.mean(gym_lens)) < 0.1 * np.mean(gym_lens)
    assert ks_2samp(native, gym_lens).pvalue > 0.01
