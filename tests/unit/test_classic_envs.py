"""Protocol behaviour of the native classic-control envs: model = step, population = solo, auto-reset, samples."""

from __future__ import annotations

import pytest
import torch

from somtd.envs.base import check_env
from somtd.envs.classic import CLASSIC_ENVS, Acrobot, CartPole, MountainCar
from somtd.envs.registry import build, default_max_steps, is_known, reward_threshold

CLASSES = [MountainCar, CartPole, Acrobot]


def _actions(cls, a: int, e: int, t: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(1000 + t)
    return torch.randint(0, cls.num_actions, (a, e), generator=g)  # [A, E]


@pytest.mark.parametrize("cls", CLASSES)
def test_protocol_and_attributes(cls):
    env = check_env(cls(2, 3, None, torch.tensor([0, 1])))
    assert env.max_steps == cls.default_max_steps
    assert env.supports("model") and env.supports("observe") and env.supports("state_from_obs")
    assert len(env.action_names) == env.num_actions
    state, obs = env.reset()
    assert obs.shape == (2, 3, env.obs_dim) and obs.dtype == torch.float32 and obs.is_contiguous()
    assert state.s.dtype == torch.float64 and state.s.shape == (2, 3, cls.state_dim)
    assert float(obs.min()) >= 0.0 and float(obs.max()) <= 1.0
    assert (cls.default_max_steps, cls.reward_threshold) in ((200, -110.0), (500, 475.0), (500, -100.0))


@pytest.mark.parametrize("cls", CLASSES)
def test_model_predicts_step_exactly(cls):
    env = cls(2, 16, None, torch.tensor([3, 4]))
    state, _ = env.reset()
    for t in range(60):
        pred = env.model(state)
        acts = _actions(cls, 2, 16, t)
        res = env.step(state, acts)
        pick = acts.unsqueeze(-1)  # [A, E, 1]
        got = pred.next_obs.gather(2, pick.unsqueeze(-1).expand(-1, -1, 1, env.obs_dim)).squeeze(2)
        assert torch.equal(got, res.next_obs)
        assert torch.equal(pred.reward.gather(2, pick).squeeze(2), res.reward)
        assert torch.equal(pred.terminated.gather(2, pick).squeeze(2), res.terminated)
        assert pred.valid.all()
        state = res.state


@pytest.mark.parametrize("cls", CLASSES)
def test_population_member_equals_solo_run(cls):
    seeds = torch.tensor([7, 8, 9])
    pop, solo = cls(3, 4, 30, seeds), cls(1, 4, 30, seeds[1:2])
    sp, _ = pop.reset()
    ss, _ = solo.reset()
    for t in range(80):
        acts = _actions(cls, 3, 4, t)
        rp, rs = pop.step(sp, acts), solo.step(ss, acts[1:2])
        assert torch.equal(rp.obs[1:2], rs.obs) and torch.equal(rp.next_obs[1:2], rs.next_obs)
        assert torch.equal(rp.terminated[1:2], rs.terminated) and torch.equal(rp.truncated[1:2], rs.truncated)
        sp, ss = rp.state, rs.state
    assert torch.equal(pop.representative_states(50)[1:2], solo.representative_states(50))


def test_start_states_do_not_depend_on_num_envs():
    small, big = CartPole(1, 2, None, torch.tensor([5])), CartPole(1, 8, None, torch.tensor([5]))
    assert torch.equal(small.reset()[0].s, big.reset()[0].s[:, :2])


def test_start_state_ranges():
    for cls, lo, hi in ((MountainCar, (-0.6, 0.0), (-0.4, 0.0)), (CartPole, (-0.05,) * 4, (0.05,) * 4)):
        s = cls(2, 500, None, torch.tensor([1, 2])).reset()[0].s
        assert (s >= torch.tensor(lo, dtype=torch.float64)).all() and (s <= torch.tensor(hi, dtype=torch.float64)).all()
    s = Acrobot(1, 500, None, torch.tensor([1])).reset()[0].s
    assert s.abs().max() <= 0.1 and torch.equal(s, s.float().double())  # float32-rounded, as in Gymnasium
    assert len({round(v, 12) for v in s[..., 0].reshape(-1).tolist()}) == 500


def test_auto_reset_next_obs_before_obs_after():
    env = CartPole(1, 64, None, torch.tensor([0]))
    state, _ = env.reset()
    seen_done = False
    for _ in range(60):
        acts = torch.ones(1, 64, dtype=torch.long)  # push right: the pole falls in ~10 steps
        res = env.step(state, acts)
        done = res.terminated | res.truncated
        if done.any():
            seen_done = True
            assert (res.state.t[done] == 0).all() and (res.state.episode[done] == state.episode[done] + 1).all()
            start = res.state.s[done]
            assert start.abs().max() <= 0.05  # a fresh start state ...
            assert not torch.equal(res.obs[done], res.next_obs[done])  # ... and next_obs is the terminal one
            assert torch.equal(res.obs[~done], res.next_obs[~done])
        assert torch.equal(res.reward, torch.ones(1, 64))
        state = res.state
    assert seen_done


def test_truncation_at_max_steps():
    env = MountainCar(1, 2, None, torch.tensor([0]))
    state, _ = env.reset()
    for t in range(200):
        res = env.step(state, torch.ones(1, 2, dtype=torch.long))  # do nothing: never reaches the goal
        state = res.state
        assert bool(res.truncated.all()) == (t == 199) and not res.terminated.any()
    assert (res.info["t"] == 200).all() and (state.t == 0).all()


def test_mountaincar_reaches_goal_terminal_reward():
    env = MountainCar(1, 1, None, torch.tensor([0]))
    state = env.state_at(torch.tensor([[[0.49, 0.05]]], dtype=torch.float64))
    res = env.step(state, torch.tensor([[2]]))
    assert res.terminated.all() and float(res.reward) == -1.0
    ac = Acrobot(1, 1, None, torch.tensor([0]))
    up = ac.state_at(torch.tensor([[[3.1, 0.0, 0.0, 0.0]]], dtype=torch.float64))
    res = ac.step(up, torch.tensor([[1]]))
    assert res.terminated.all() and float(res.reward) == 0.0


@pytest.mark.parametrize("cls", CLASSES)
def test_state_from_obs_round_trip(cls):
    env = cls(2, 1, None, torch.tensor([0, 1]))
    state, obs = env.reset()
    back = env.state_from_obs(obs[0, 0])
    assert back.s.shape == (2, 1, cls.state_dim)
    assert torch.allclose(back.s[0, 0], state.s[0, 0], atol=1e-5)


@pytest.mark.parametrize("cls", CLASSES)
def test_representative_states_mix(cls):
    env = cls(2, 1, 60, torch.tensor([0, 1]), uniform_fraction=0.25)  # rollouts run max_steps steps
    x = env.representative_states(400)
    assert x.shape == (2, 400, env.obs_dim) and x.dtype == torch.float32
    assert float(x.min()) >= 0.0 and float(x.max()) <= 1.0
    assert not torch.equal(x[0], x[1])
    only_uniform = cls(1, 1, 60, torch.tensor([0]), uniform_fraction=1.0).representative_states(400)
    only_rollout = cls(1, 1, 60, torch.tensor([0]), uniform_fraction=0.0).representative_states(400)
    # uniform samples spread over the bounds more than where a random policy goes
    assert float(only_uniform.std(dim=1).mean()) > float(only_rollout.std(dim=1).mean())


def test_registry_builds_and_refuses():
    for name in CLASSIC_ENVS:
        env = build(name, num_agents=1, num_envs=2, max_steps=None, seeds=torch.tensor([0]), options={})
        assert env.kind == name and env.max_steps == default_max_steps(name)
        assert reward_threshold(name) == env.reward_threshold
    env = build(
        "cartpole", num_agents=1, num_envs=1, max_steps=7, seeds=torch.tensor([0]), options={"uniform_fraction": 0.1}
    )
    assert env.max_steps == 7 and env.uniform_fraction == 0.1
    assert is_known("gym:CartPole-v1") and not is_known("gym:") and not is_known("pendulum")
    with pytest.raises(ValueError, match="unknown option 'bogus'"):
        build("acrobot", num_agents=1, num_envs=1, max_steps=None, seeds=torch.tensor([0]), options={"bogus": 1})
    with pytest.raises(ValueError, match="unknown env 'pendulum'"):
        build("pendulum", num_agents=1, num_envs=1, max_steps=None, seeds=torch.tensor([0]), options={})


@pytest.mark.parametrize(("agents", "envs", "max_steps"), [(1, 257, None), (3, 7, 9)])
def test_cartpole_fused_step_equals_torch_step(agents, envs, max_steps):
    """The CPU fused step and model (kernels) give the torch path's floats bit for bit, resets included."""
    from somtd.envs.classic.common import ClassicControlEnv

    env = CartPole(agents, envs, max_steps, torch.arange(3, 3 + agents))
    gen = torch.Generator().manual_seed(agents)
    fast, slow = env.reset()[0], env.reset()[0]
    resets = truncations = 0
    for _ in range(120):
        acts = torch.randint(0, 2, (agents, envs), generator=gen)  # [A, E]
        mf, ms = env.model(fast), ClassicControlEnv.model(env, slow)
        for name in ("next_obs", "reward", "terminated", "valid"):
            assert torch.equal(getattr(mf, name), getattr(ms, name)), name
        rf, rs = env.step(fast, acts), ClassicControlEnv.step(env, slow, acts)
        for name in ("obs", "next_obs", "reward", "terminated", "truncated"):
            assert torch.equal(getattr(rf, name), getattr(rs, name)), name
        assert torch.equal(rf.info["t"], rs.info["t"])
        assert torch.equal(rf.state.s.view(torch.int64), rs.state.s.view(torch.int64))  # bits, -0.0 included
        assert torch.equal(rf.state.t, rs.state.t) and torch.equal(rf.state.episode, rs.state.episode)
        resets += int((rf.terminated | rf.truncated).sum())
        truncations += int(rf.truncated.sum())
        fast, slow = rf.state, rs.state
    assert resets > envs  # every env restarted at least once on average
    assert (truncations > 0) == (max_steps is not None)


def test_benchmarks_md_quotes_the_tables_of_the_committed_bench_classic_json():
    # BENCHMARKS.md's classic-control tables are what scripts/bench_classic.py --table makes of the raw JSON
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    spec = importlib.util.spec_from_file_location("bench_classic", root / "scripts" / "bench_classic.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    raw = json.loads((root / "docs" / "benchmarks" / "bench_classic.json").read_text())
    assert raw["loop"] and raw["env"]["candidates"]
    assert mod.tables(raw) in (root / "BENCHMARKS.md").read_text()
