"""The gym:<ID> adapter: population = solo with E > 1, autoreset (final observations), scaling, bad spaces."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch

from somtd.envs.base import EnvProtocolError
from somtd.envs.gym_adapter import GymEnv, env_seed
from somtd.envs.registry import build


def _acts(t: int, a: int, e: int) -> torch.Tensor:
    return torch.randint(0, 2, (a, e), generator=torch.Generator().manual_seed(t))  # [A, E]


def test_population_member_equals_solo_run():
    kw = {"num_envs": 4, "max_steps": None, "options": {}}
    pop = build("gym:CartPole-v1", num_agents=3, seeds=torch.tensor([10, 11, 12]), **kw)
    solo = build("gym:CartPole-v1", num_agents=1, seeds=torch.tensor([11]), **kw)
    sp, op = pop.reset()
    ss, os_ = solo.reset()
    assert torch.equal(op[1:2], os_)
    dones = 0
    for t in range(120):
        acts = _acts(t, 3, 4)
        rp, rs = pop.step(sp, acts), solo.step(ss, acts[1:2])
        for f in ("obs", "next_obs", "reward", "terminated", "truncated"):
            assert torch.equal(getattr(rp, f)[1:2], getattr(rs, f)), (t, f)
        dones += int(rs.terminated.sum())
        sp, ss = rp.state, rs.state
    assert dones > 5
    assert not torch.equal(rp.obs[0], rp.obs[1])


def test_final_observation_is_next_obs_and_reset_obs_is_obs():
    """Against a hand-driven single env with the same seed: no phantom transition around a reset."""
    env = GymEnv("CartPole-v1", 1, 1, None, torch.tensor([3]), kwargs={})
    ref = gymnasium.make("CartPole-v1")
    state, obs = env.reset()
    ref_obs, _ = ref.reset(seed=env_seed(3, 0))
    scale = env._scale
    assert torch.equal(obs, scale(np.asarray(ref_obs, dtype=np.float64)[None, None]))
    episodes = 0
    for _ in range(200):
        res = env.step(state, torch.tensor([[1]]))
        r_obs, r_rew, r_term, r_trunc, _ = ref.step(1)
        r_next = np.asarray(r_obs, dtype=np.float64)[None, None]
        assert bool(res.terminated) == r_term and float(res.reward) == r_rew
        if r_term or r_trunc:
            episodes += 1
            after, _ = ref.reset()
            assert torch.allclose(res.next_obs, scale(r_next), atol=1e-6)  # the final observation
            assert torch.allclose(res.obs, scale(np.asarray(after, dtype=np.float64)[None, None]), atol=1e-6)
            assert int(res.state.t) == 0 and int(res.info["t"]) > 1
        else:
            assert torch.allclose(res.next_obs, res.obs)
        state = res.state
    assert episodes >= 5


def test_box_scaling_and_running_statistics():
    env = GymEnv("MountainCar-v0", 1, 2, None, torch.tensor([0]))
    assert env._bounded.all()
    _, obs = env.reset()
    assert float(obs.min()) >= 0.0 and float(obs.max()) <= 1.0
    cp = GymEnv("CartPole-v1", 2, 2, 50, torch.tensor([0, 1]))
    assert cp.max_steps == 50 and cp._bounded.tolist() == [True, False, True, False]
    x = cp.representative_states(60)
    assert x.shape == (2, 60, 4) and float(x.min()) >= 0.0 and float(x.max()) <= 1.0
    assert cp._stats.count.min() > 0  # the rollouts seeded the statistics of the unbounded velocities


def test_discrete_observations_one_hot_and_table_index():
    env = build(
        "gym:FrozenLake-v1",
        num_agents=2,
        num_envs=3,
        max_steps=None,
        seeds=torch.tensor([0, 1]),
        options={"kwargs": {"is_slippery": False}},
    )
    state, obs = env.reset()
    assert env.num_states == 16 and obs.shape == (2, 3, 16) and torch.equal(obs.sum(-1), torch.ones(2, 3))
    assert torch.equal(env.state_index(obs), torch.zeros(2, 3, dtype=torch.long))
    res = env.step(state, torch.full((2, 3), 2))  # right
    assert torch.equal(env.state_index(res.next_obs), torch.ones(2, 3, dtype=torch.long))
    assert env.representative_states(5).shape == (2, 16, 16)
    assert not env.supports("model")


@pytest.mark.parametrize(
    ("env_id", "message"),
    [
        ("MountainCarContinuous-v0", "continuous \\(Box\\) actions are not supported"),
        ("Blackjack-v1", "Tuple observations are not supported"),
    ],
)
def test_unsupported_spaces_are_one_line_errors(env_id, message):
    with pytest.raises(EnvProtocolError, match=message) as info:
        GymEnv(env_id, 1, 1, 100, torch.tensor([0]))
    assert "\n" not in str(info.value)


def test_next_step_vector_entry_point_is_refused_and_unknown_id():
    with pytest.raises(EnvProtocolError, match="use vectorization: sync"):
        GymEnv("CartPole-v1", 1, 2, None, torch.tensor([0]), vectorization="vector_entry_point")
    with pytest.raises(EnvProtocolError, match="gym:NoSuchEnv-v0"):
        GymEnv("NoSuchEnv-v0", 1, 1, None, torch.tensor([0]))
    with pytest.raises(ValueError, match="unknown option 'kwarg'"):
        build(
            "gym:CartPole-v1", num_agents=1, num_envs=1, max_steps=None, seeds=torch.tensor([0]), options={"kwarg": {}}
        )
