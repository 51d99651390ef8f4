"""``env.khepera.turn_reversal_cost``: a turn that undoes the previous step's turn costs, in the step reward and
in the model's predicted reward; the previous action is env state (reset per world, checkpointed); off = old."""

import pytest
import torch

from somtd.config import ConfigError, load_config
from somtd.envs.khepera import KheperaEnv, KheperaParams

A, E = 2, 8
COST = 0.25


def _env(cost: float, seeds=(11, 12), num_envs: int = E, max_steps: int = 50) -> KheperaEnv:
    params = KheperaParams(forward_reward=5.0, turn_reversal_cost=cost)
    return KheperaEnv("office", params, len(seeds), num_envs, max_steps, seeds=torch.tensor(seeds))


def _actions(gen: torch.Generator, shape: tuple[int, int]) -> torch.Tensor:
    return torch.randint(0, 3, shape, generator=gen)  # [A, E] a third each: many reversals


def _undo(prev: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    """Where ``act`` [...] undoes turn ``prev`` [...] (-1 = no previous action)."""
    return (act < 2) & (prev >= 0) & (prev < 2) & (act != prev)  # [...]


def test_cost_in_step_and_model_reward_and_reset_by_episode():
    """The costly env's step and model rewards are the free env's minus the cost exactly where a turn undoes
    the previous turn; the previous action is -1 after every (auto-)reset, so an episode's first turn is free."""
    costly, free = _env(COST), _env(0.0)
    state, _ = costly.reset()
    assert (state.prev_action == -1).all()
    gen = torch.Generator().manual_seed(0)
    undone = firsts = calm_n = 0
    for step in range(120):
        prev = state.prev_action.clone()  # [A, E]
        m_c, m_f = costly.model(state), free.model(state)
        every = torch.arange(3).view(1, 1, 3)  # [1, 1, K]
        want = m_f.reward - COST * _undo(prev[..., None], every).float()  # [A, E, K]
        assert torch.allclose(m_c.reward, want, atol=1e-6)
        act = _actions(gen, (A, E))  # [A, E]
        r_c, r_f = costly.step(state, act), free.step(state, act)
        undo = _undo(prev, act)  # [A, E]
        assert torch.allclose(r_c.reward, r_f.reward - COST * undo.float(), atol=1e-6)
        assert torch.equal(r_c.info["pose"], r_f.info["pose"])  # the cost changes no motion
        # the step's reward is what the model predicted for the chosen action (robots far from everything)
        chosen = m_c.reward.gather(-1, act[..., None])[..., 0]  # [A, E]
        calm = ~r_c.info["simulated"]  # [A, E]
        assert torch.allclose(r_c.reward[calm], chosen[calm], atol=1e-5)
        calm_n += int(calm.sum())
        done = r_c.terminated | r_c.truncated  # [A, E]
        assert torch.equal(r_c.state.prev_action, torch.where(done, -1, act))
        undone += int(undo.sum())
        firsts += int((prev == -1).sum()) if step > 0 else 0
        state = r_c.state
    assert undone > 50 and firsts > 0 and calm_n > 500  # reversals happened, and episodes restarted (max_steps 50)


def test_reset_worlds_clears_only_the_masked_worlds():
    env = _env(COST)
    state, _ = env.reset()
    state = env.step(state, torch.ones(A, E, dtype=torch.int64)).state  # every world turned right
    mask = torch.zeros(A, E, dtype=torch.bool)  # [A, E]
    mask[0, 1] = mask[1, 5] = True
    new, _ = env.reset_worlds(state, mask)
    assert torch.equal(new.prev_action, torch.where(mask, -1, 1))
    res = env.step(new, torch.zeros(A, E, dtype=torch.int64))  # left after right: costs except where reset
    base = _env(0.0).step(new, torch.zeros(A, E, dtype=torch.int64))
    assert torch.allclose(res.reward, base.reward - COST * (~mask).float(), atol=1e-6)


def test_checkpoint_round_trip_keeps_the_previous_action():
    """A resumed env charges the same reversals as the running one (population = solo checked below)."""
    env = _env(COST, seeds=(4,), num_envs=E)
    state, _ = env.reset()
    gen = torch.Generator().manual_seed(2)
    for _ in range(13):
        state = env.step(state, _actions(gen, (1, E))).state
    ckpt = env.get_state(state)
    assert torch.equal(ckpt["prev_action"], state.prev_action)
    fresh = _env(COST, seeds=(4,), num_envs=E)
    s2 = fresh.set_state(ckpt)
    assert torch.equal(s2.prev_action, state.prev_action)
    act = torch.where(state.prev_action == 0, 1, 0)  # [1, E] undo wherever the last step turned
    r1, r2 = env.step(state, act), fresh.step(s2, act)
    assert torch.equal(r1.reward, r2.reward)
    assert torch.equal(env.model(state).reward, fresh.model(s2).reward)
    old = {k: v for k, v in ckpt.items() if k != "prev_action"}  # a checkpoint from before the key: none
    assert (fresh.set_state(old).prev_action is None) and fresh.step(fresh.set_state(old), act).reward.shape == (1, E)


def test_population_equals_solo():
    """Each agent's costs depend on its own worlds only: a 2-agent env's rewards equal two solo envs'."""
    pop = _env(COST, seeds=(11, 12))
    solos = [_env(COST, seeds=(s,)) for s in (11, 12)]
    sp, _ = pop.reset()
    ss = [s.reset()[0] for s in solos]
    gen = torch.Generator().manual_seed(9)
    for _ in range(30):
        act = _actions(gen, (A, E))  # [A, E]
        rp = pop.step(sp, act)
        rs = [s.step(st, act[i : i + 1]) for i, (s, st) in enumerate(zip(solos, ss, strict=True))]
        assert torch.equal(rp.reward, torch.cat([r.reward for r in rs]))
        sp, ss = rp.state, [r.state for r in rs]


def test_default_off_charges_nothing():
    """Cost 0 (the default): left-right-left is rewarded like any other turn sequence."""
    env = _env(0.0, seeds=(3,), num_envs=1)
    state, _ = env.reset()
    rewards = []
    for a in (0, 1, 0, 1):
        res = env.step(state, torch.tensor([[a]]))
        rewards.append(float(res.reward))
        state = res.state
    assert KheperaParams().turn_reversal_cost == 0.0
    assert rewards == [0.0] * 4  # turning on the spot earns no forward reward and, here, no cost


def test_bad_cost_is_a_config_error_naming_the_key():
    with pytest.raises(ConfigError, match="turn_reversal_cost"):
        load_config("khepera.yaml", ["env.khepera.turn_reversal_cost=-0.5"])
