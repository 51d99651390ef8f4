"""Batched gridworld: oracle against the plain-Python gym env, model()/step() agreement, masks, resets."""

import random

import pytest
import torch

from somtd.envs.base import BatchedEnv
from somtd.envs.gridworld import GridWorld, load_map, parse_map
from somtd.envs.gridworld_gym import GridWorldEnv

CUSTOM = parse_map("S..#....\n.#.#.##.\n.#...#..\n.####.#.\n......#G\n", name="custom")


def make(name_or_map, num_agents=1, num_envs=1, max_steps=100, seed=0):
    m = load_map(name_or_map) if isinstance(name_or_map, str) else name_or_map
    seeds = torch.arange(num_agents, dtype=torch.int64) + seed  # [A]
    return GridWorld(m, num_agents, num_envs, max_steps, seeds)


def greedy_action(grid_map, dist, pos):
    """A shortest-path move from ``pos`` (dist: BFS distances to the goal)."""
    for k, (dr, dc) in enumerate(((-1, 0), (0, 1), (1, 0), (0, -1))):
        r, c = pos[0] + dr, pos[1] + dc
        if 0 <= r < grid_map.height and 0 <= c < grid_map.width and dist[r][c] == dist[pos[0]][pos[1]] - 1:
            return k
    raise AssertionError("no greedy move")


def test_protocol_and_shapes():
    env = make("paper17", num_agents=2, num_envs=3)
    assert isinstance(env, BatchedEnv)
    assert (env.num_actions, env.obs_dim, env.num_states, env.max_steps) == (4, 2, 289, 100)
    state, obs = env.reset()
    assert obs.shape == (2, 3, 2) and obs.dtype == torch.float32
    assert torch.equal(obs, torch.zeros(2, 3, 2))
    res = env.step(state, torch.ones(2, 3, dtype=torch.int64))
    assert res.reward.dtype == torch.float32 and res.terminated.dtype == torch.bool
    assert res.info["t"].dtype == torch.int64 and res.info["blocked"].dtype == torch.bool
    pred = env.model(state)
    assert pred.next_obs.shape == (2, 3, 4, 2) and pred.reward.shape == (2, 3, 4)
    assert pred.terminated.shape == pred.valid.shape == (2, 3, 4)
    assert env.positions(res.state).tolist() == [[[0, 1]] * 3] * 2


@pytest.mark.parametrize("map_name, max_steps", [("tiny5", 16), ("paper17", 60), ("rooms17", 40), (CUSTOM, 18)])
def test_step_matches_plain_python_env(map_name, max_steps):
    """A=2 x E=3 envs: a greedy (terminates), a mostly greedy and a uniformly random (any action, invalid ones
    included; truncates) policy, each compared move by move with its own GridWorldEnv stepped in a loop.
    """
    env = make(map_name, num_agents=2, num_envs=3, max_steps=max_steps)
    gm = env.grid_map
    dist = gm.distances_to_goal()
    refs = [[GridWorldEnv(gm, max_episode_steps=max_steps) for _ in range(3)] for _ in range(2)]
    state, obs = env.reset()
    for a in range(2):
        for e in range(3):
            o, info = refs[a][e].reset(seed=0)
            assert obs[a, e].tolist() == o.tolist()
    rng = random.Random(1)
    p_greedy = (1.0, 0.7, 0.0)
    ends = {"terminated": 0, "truncated": 0, "blocked": 0}
    for _ in range(150):
        actions = [
            [
                greedy_action(gm, dist, refs[a][e].position) if rng.random() < p_greedy[e] else rng.randrange(4)
                for e in range(3)
            ]
            for a in range(2)
        ]
        res = env.step(state, torch.tensor(actions))
        valid = env.valid_actions(res.state)  # [A, E, K]
        for a in range(2):
            for e in range(3):
                o, r, term, trunc, info = refs[a][e].step(actions[a][e])
                assert res.next_obs[a, e].tolist() == o.tolist()
                assert res.reward[a, e].item() == r
                assert bool(res.terminated[a, e]) == term and bool(res.truncated[a, e]) == trunc
                assert res.info["t"][a, e].item() == info["t"]
                assert bool(res.info["blocked"][a, e]) == info["blocked"]
                ends["terminated"] += term
                ends["truncated"] += trunc
                ends["blocked"] += info["blocked"]
                if term or trunc:
                    o, info = refs[a][e].reset()
                assert res.obs[a, e].tolist() == o.tolist()
                assert res.state.t[a, e].item() == info["t"]
                assert valid[a, e].tolist() == [bool(x) for x in info["action_mask"]]
        state = res.state
    assert all(v > 0 for v in ends.values()), ends


@pytest.mark.parametrize("map_name", ["tiny5", "paper17", "rooms17"])
def test_model_equals_step_for_every_action(map_name):
    env = make(map_name, max_steps=1000)
    free = env.free_cell_indices()  # [M]
    cells = free[free != env.goal_index].unsqueeze(0)  # [1, M]
    env.num_envs = cells.shape[1]
    state = env.state_at(cells)
    pred = env.model(state)
    assert torch.equal(pred.valid, env.valid_actions(state))
    for k in range(4):
        res = env.step(state, torch.full_like(cells, k))  # [1, M]
        assert torch.equal(pred.next_obs[:, :, k], res.next_obs)
        assert torch.equal(pred.reward[:, :, k], res.reward)
        assert torch.equal(pred.terminated[:, :, k], res.terminated)
        assert torch.equal(pred.valid[:, :, k], ~res.info["blocked"])
    # a blocked move predicts (and does) staying in place
    stay = ~pred.valid  # [1, M, K]
    here = env.cell_obs(cells).unsqueeze(2).expand(-1, -1, 4, -1)  # [1, M, K, D]
    assert torch.equal(pred.next_obs[stay], here[stay])


def test_masks_hand_checked():
    env = make("tiny5", num_envs=1)
    state, _ = env.reset()
    assert env.valid_actions(state).tolist() == [[[False, True, False, False]]]  # start: only right
    # (2, 3) in tiny5: up (1,3) free, right (2,4) wall, down (3,3) wall, left (2,2) free
    assert env.valid_actions(env.state_at(torch.tensor([[2 * 5 + 3]]))).tolist() == [[[True, False, False, True]]]
    env = make("paper17")
    state, _ = env.reset()
    assert env.valid_actions(state).tolist() == [[[False, True, True, False]]]


def test_invalid_action_stays_in_place_at_cost():
    env = make("paper17")
    state, obs = env.reset()
    res = env.step(state, torch.tensor([[0]]))  # up, off the grid
    assert torch.equal(res.next_obs, obs) and torch.equal(res.obs, obs)
    assert res.reward.item() == -1.0 and res.info["blocked"].item() and not res.terminated.item()
    assert res.state.t.item() == 1


def test_auto_reset_by_mask():
    """Env 0 walks the shortest path of tiny5, env 1 bumps into the top wall; only env 0 restarts."""
    env = make("tiny5", num_envs=2, max_steps=100)
    path = [1, 1, 1, 2, 2, 3, 3, 3, 2, 2, 1, 1, 1, 1]
    state, start_obs = env.reset()
    for i, k in enumerate(path):
        res = env.step(state, torch.tensor([[k, 0]]))
        state = res.state
        assert res.terminated.tolist() == [[i == len(path) - 1, False]]
    assert res.next_obs[0, 0].tolist() == [1.0, 1.0]  # the goal, before the reset
    assert torch.equal(res.obs, start_obs)
    assert res.info["t"].tolist() == [[14, 14]]
    assert state.t.tolist() == [[0, 14]]
    assert env.positions(state).tolist() == [[[0, 0], [0, 0]]]


def test_truncation_at_max_steps():
    env = make("tiny5", num_envs=1, max_steps=5)
    state, start_obs = env.reset()
    for i in range(5):
        res = env.step(state, torch.tensor([[1]]))  # right x4, then blocked at (0, 4)
        state = res.state
        assert res.truncated.item() == (i == 4) and not res.terminated.item()
    assert res.next_obs[0, 0].tolist() == [0.0, 1.0]
    assert torch.equal(res.obs, start_obs) and res.info["t"].item() == 5 and state.t.item() == 0


def test_terminating_on_the_last_allowed_move_is_not_truncation():
    env = make("tiny5", max_steps=14)
    state, _ = env.reset()
    for k in [1, 1, 1, 2, 2, 3, 3, 3, 2, 2, 1, 1, 1, 1]:
        res = env.step(state, torch.tensor([[k]]))
        state = res.state
    assert res.terminated.item() and not res.truncated.item()


def test_agents_do_not_interact():
    """Agent k of a population (seeds 7, 8, 9) equals a solo env with seed 7 + k, bit for bit."""
    pop = make("paper17", num_agents=3, num_envs=4, max_steps=30, seed=7)
    solos = [make("paper17", num_agents=1, num_envs=4, max_steps=30, seed=7 + k) for k in range(3)]
    g = torch.Generator().manual_seed(0)
    actions = torch.randint(0, 4, (80, 3, 4), generator=g)  # [T, A, E]
    state, _ = pop.reset()
    solo_states = [s.reset()[0] for s in solos]
    for t in range(80):
        res = pop.step(state, actions[t])
        for k, solo in enumerate(solos):
            r = solo.step(solo_states[k], actions[t, k : k + 1])
            for name in ("obs", "next_obs", "reward", "terminated", "truncated"):
                assert torch.equal(getattr(res, name)[k], getattr(r, name)[0])
            assert torch.equal(res.state.cell[k], r.state.cell[0]) and torch.equal(res.state.t[k], r.state.t[0])
            solo_states[k] = r.state
        state = res.state


def test_state_index_and_representative_states():
    env = make("paper17", num_agents=2)
    every = torch.arange(env.num_states)  # [S]
    assert torch.equal(env.state_index(env.cell_obs(every)), every)
    reps = env.representative_states(10)  # [A, M, D]
    assert reps.shape == (2, 166, 2)
    assert torch.equal(reps[0], reps[1])
    idx = env.state_index(reps[0])  # [M]
    assert torch.equal(idx, env.free_cell_indices())
    walls = torch.tensor(env.grid_map.walls.tolist()).reshape(-1)  # [S]
    assert not walls[idx].any()
    # off-grid observations clamp to the nearest cell
    assert env.state_index(torch.tensor([[-0.3, 1.4]])).tolist() == [16]


def test_greedy_on_model_and_optimal_values_walks_the_shortest_path():
    env = make("paper17", num_envs=2, max_steps=200)
    v = env.optimal_values()  # [S]
    assert v[env.start_index].item() == -52 and v[env.goal_index].item() == 0
    state, _ = env.reset()
    total = torch.zeros(1, 2)  # [A, E]
    for _ in range(52):
        pred = env.model(state)
        nv = torch.where(pred.terminated, 0.0, v[env.state_index(pred.next_obs)])  # [A, E, K]
        q = torch.where(pred.valid, pred.reward + nv, float("-inf"))  # [A, E, K]
        res = env.step(state, q.argmax(-1))
        total += res.reward
        state = res.state
    assert res.terminated.all() and total.tolist() == [[-52.0, -52.0]]


def test_bad_arguments():
    m = load_map("tiny5")
    with pytest.raises(ValueError, match="seeds"):
        GridWorld(m, 2, 1, 10, torch.zeros(3, dtype=torch.int64))
    with pytest.raises(ValueError):
        GridWorld(m, 1, 1, 0, torch.zeros(1, dtype=torch.int64))
