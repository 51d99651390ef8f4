"""The fused CPU epsilon-greedy (``td0._explore_kernel``) makes the torch ops' decisions from the same bits."""

import numpy as np
import pytest
import torch

from somtd import rng
from somtd.learners import td0


def _torch_path(*args, **kwargs) -> torch.Tensor:
    """``epsilon_greedy`` with the fused kernel switched off: the torch ops."""
    old, td0._FUSED_EXPLORE = td0._FUSED_EXPLORE, False
    try:
        return td0.epsilon_greedy(*args, **kwargs)
    finally:
        td0._FUSED_EXPLORE = old


def _inputs(gen: torch.Generator, a: int, e: int, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Scores [A, E, K] from a few levels (many exact ties) with -inf, +inf and NaN, and a valid mask [A, E, K]."""
    q = torch.randint(0, 3, (a, e, k), generator=gen).to(torch.float32)  # [A, E, K]
    pick = torch.rand(a, e, k, generator=gen)  # [A, E, K]
    q[pick < 0.05] = -torch.inf
    q[(pick >= 0.05) & (pick < 0.08)] = torch.inf
    q[(pick >= 0.08) & (pick < 0.1)] = torch.nan
    valid = torch.rand(a, e, k, generator=gen) < 0.8  # [A, E, K]
    valid[:, 0] = False  # an env without a valid action
    return q, valid


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_fused_equals_torch_ops_training(k):
    gen = torch.Generator().manual_seed(k)
    a, e = 4, 300
    seeds = torch.tensor([0, 7, -3, 2**40 + 1])  # [A]: a negative seed wraps like the int64 torch hash
    for step in (0, 1, 12345, 2**50 + 3):
        q, valid = _inputs(gen, a, e, k)
        for eps in ([0.0] * a, [1.0] * a, [0.0, 0.3, 0.7, 1.0]):
            for dtype in (torch.float32, torch.float64):
                epsilon = torch.tensor(eps, dtype=dtype)  # [A]
                fused = td0.epsilon_greedy(q, valid, epsilon, seeds, step, False)  # [A, E]
                assert fused.dtype == torch.int64 and fused.shape == (a, e)
                assert torch.equal(fused, _torch_path(q, valid, epsilon, seeds, step, False))


@pytest.mark.parametrize("ties", ["first", "random"])
def test_fused_equals_torch_ops_greedy(ties):
    gen = torch.Generator().manual_seed(3)
    seeds = torch.tensor([5, 6])  # [A]
    for k in (1, 2, 4):
        q, valid = _inputs(gen, 2, 400, k)
        for step in (0, 99):
            fused = td0.epsilon_greedy(q, valid, torch.zeros(2), seeds, step, True, ties)  # [A, E]
            assert torch.equal(fused, _torch_path(q, valid, torch.zeros(2), seeds, step, True, ties))


def test_fused_path_runs_and_sees_ties_and_exploration():
    """The inputs above exercise every branch: ties broken both ways, exploration taking non-greedy actions."""
    q = torch.zeros(1, 2000, 2)  # [A, E, K]: every env a tie
    valid = torch.ones(1, 2000, 2, dtype=torch.bool)  # [A, E, K]
    seeds = torch.tensor([1])  # [A]
    assert td0._fused_explore(q, valid, torch.tensor([0.0]), seeds, 0, False, "first") is not None
    tie = td0.epsilon_greedy(q, valid, torch.tensor([0.0]), seeds, 0, False)  # [A, E]
    assert 0.4 < tie.float().mean().item() < 0.6  # ties go either way
    q[..., 0] = 1.0  # action 0 is best
    greedy = td0.epsilon_greedy(q, valid, torch.tensor([0.0]), seeds, 0, False)  # [A, E]
    assert bool((greedy == 0).all())
    explore = td0.epsilon_greedy(q, valid, torch.tensor([1.0]), seeds, 0, False)  # [A, E]
    assert 0.4 < explore.float().mean().item() < 0.6  # uniform over both actions


def test_numba_uniform_equals_torch_uniform():
    seeds = torch.tensor([0, 11, -5])  # [A]
    for stream, counter in ((rng.STREAM_EXPLORE, 0), (rng.STREAM_EVAL_TIES, 2**63 + 7)):
        want = rng.uniform(seeds, stream, counter, (37,))  # [A, 37]
        key = np.uint64(rng.draw_key(stream, counter))
        got = np.array(
            [[_uniform_at(int(s), key, i) for i in range(37)] for s in seeds.tolist()], dtype=np.float32
        )  # [A, 37]
        assert torch.equal(torch.from_numpy(got), want)


def _uniform_at(seed: int, key: np.uint64, i: int) -> np.float32:
    """``rng.uniform_u64`` through a tiny jitted wrapper (the helpers are inlined into kernels)."""
    return _uniform_kernel(np.int64(seed), key, np.int64(i))


@td0.njit(cache=False)
def _uniform_kernel(seed, key, i):
    return rng.uniform_u64(rng.agent_state_u64(seed, key), i)


@pytest.mark.parametrize("epsilon", ["0.01", "0.5"])
def test_fused_act_trains_like_the_torch_ops(epsilon):
    # TD0Model's fused training act (q_from, epsilon-greedy and the chosen successors in one numba pass) against
    # the torch ops (the switch off), on CartPole with the feature reuse: the same episodes, weights and TD sums
    from somtd.config import load_config
    from somtd.population import build_population, solo_configs
    from somtd.run.loop import initial_loop_state, train_steps

    sets = ["agents=2", "env.num_envs=16", "steps=3200", "pretrain.sample=400", "pretrain.epochs=5"]
    runs = []
    for fused in (True, False):
        old, td0._FUSED_EXPLORE = td0._FUSED_EXPLORE, fused
        try:
            cfg = load_config("cartpole_td0.yaml", [*sets, f"agent.epsilon={epsilon}", "logging.tensorboard=false"])
            pop = build_population(solo_configs(cfg), device="cpu")
            if fused:
                v_next = torch.zeros(2, 16, 2)  # [A, E, K]
                pred = pop.env.model(initial_loop_state(pop).env_state)
                assert pop.learner._fused_act(pred, v_next, 0) is not None  # the fused path applies here
            runs.append((pop, train_steps(pop, initial_loop_state(pop))))
        finally:
            td0._FUSED_EXPLORE = old
    (pop_a, a), (pop_b, b) = runs
    assert a.rows and a.rows == b.rows and a.row_steps == b.row_steps
    assert torch.equal(pop_a.value.v, pop_b.value.v) and torch.equal(a.td_abs_sum, b.td_abs_sum)
