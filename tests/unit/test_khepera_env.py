"""KheperaEnv: the batched protocol, the look-ahead model against the real step, seeding, checkpoints.

Model tolerance: when a step neither starts nor ends in contact, the predicted pose equals the stepped pose
within 1e-9 m and the predicted observation equals the step's within 1e-6 (obs units, /1023).
"""

import pytest
import torch

from somtd.envs.base import BatchedEnv, ModelPrediction, StepResult
from somtd.envs.khepera import KheperaEnv, KheperaParams

A, E = 2, 16


@pytest.fixture(scope="module")
def office_env():
    return KheperaEnv("office", KheperaParams(), num_agents=A, num_envs=E, max_steps=50, seeds=torch.tensor([11, 12]))


def _random_actions(gen, shape):
    turn = torch.randint(0, 2, shape, generator=gen)  # [A, E]
    return torch.where(torch.rand(shape, generator=gen) < 0.7, 2, turn)  # [A, E] mostly forward


def test_protocol_shapes(office_env):
    env = office_env
    assert isinstance(env, BatchedEnv)
    assert (env.num_actions, env.obs_dim, env.num_states, env.max_steps) == (3, 8, 256, 50)
    state, obs = env.reset()
    assert obs.shape == (A, E, 8) and obs.dtype == torch.float32 and 0 <= obs.min() and obs.max() <= 1
    assert state.pose.shape == (A, E, 3) and state.t.shape == (A, E)
    assert env.valid_actions(state).shape == (A, E, 3) and env.valid_actions(state).all()
    m = env.model(state)
    assert isinstance(m, ModelPrediction)
    assert m.next_obs.shape == (A, E, 3, 8) and m.reward.shape == (A, E, 3)
    assert m.terminated.shape == (A, E, 3) and not m.terminated.any() and m.valid.all()
    res = env.step(state, torch.full((A, E), 2))
    assert isinstance(res, StepResult)
    assert res.obs.shape == res.next_obs.shape == (A, E, 8)
    for key in ("collision", "distance", "pose", "forward", "clearance", "simulated"):
        assert key in res.info
    assert res.info["collision"].dtype == torch.bool and res.info["distance"].shape == (A, E)
    assert res.info["distance"].max() <= 0.0101
    with pytest.raises(ValueError):
        env.step(state, torch.full((A, E), 3))


def test_model_matches_step_without_contact(office_env):
    env = office_env
    p = env.params
    state, _ = env.reset()
    gen = torch.Generator().manual_seed(0)
    checked = contacts = agree = 0
    for _ in range(150):
        m = env.model(state)
        act = _random_actions(gen, (A, E))  # [A, E]
        start_clear = state.clearance.clone()  # [A, E]
        res = env.step(state, act)
        idx = act[..., None]  # [A, E, 1]
        pred_pose = m.pose.gather(2, idx[..., None].expand(A, E, 1, 3)).squeeze(2)  # [A, E, 3]
        pred_obs = m.next_obs.gather(2, idx[..., None].expand(A, E, 1, 8)).squeeze(2)  # [A, E, 8]
        pred_rew = m.reward.gather(2, idx).squeeze(2)  # [A, E]
        pred_col = m.collision.gather(2, idx).squeeze(2)  # [A, E]
        free = (start_clear >= p.contact_tolerance) & ~res.info["collision"]  # [A, E]
        assert (pred_pose - res.info["pose"])[free].abs().max() < 1e-9
        assert (pred_obs - res.next_obs)[free].abs().max() < 1e-6
        assert torch.equal(pred_rew[free], res.reward[free])
        checked += int(free.sum())
        contacts += int(res.info["collision"].sum())
        agree += int((pred_col == res.info["collision"]).sum())
        state = res.state
    assert checked > 2000 and contacts > 100
    assert agree / (150 * A * E) > 0.98  # the contact flag is predicted almost always, even with contacts


def test_step_is_a_function_of_the_state_and_model_is_pure(office_env):
    env = office_env
    state, _ = env.reset()
    act = torch.full((A, E), 2)
    for _ in range(30):  # drive into walls: contacts in progress
        state = env.step(state, act).state
    a = env.step(state, act)
    for _ in range(3):
        env.model(state)
    b = env.step(state, act)  # the same state again, after a step and model calls
    assert a.info["collision"].any()
    free = ~a.info["collision"] & ~b.info["collision"] & (state.clearance >= env.params.contact_tolerance)
    assert (a.info["pose"] - b.info["pose"])[free].abs().max() < 1e-12
    assert (a.info["pose"] - b.info["pose"]).abs().max() < 1e-4  # pymunk warm start, see physics.py


def _rollout(env, steps, seed=0):
    gen = torch.Generator().manual_seed(seed)
    state, obs = env.reset()
    out = [obs]
    for _ in range(steps):
        res = env.step(state, _random_actions(gen, (env.num_agents, env.num_envs)))
        state = res.state
        out += [res.obs, res.next_obs, res.reward, res.info["pose"], res.truncated.float()]
    return out, state


def test_same_seed_same_episodes_and_agent_k_equals_solo():
    params = KheperaParams(noise_std=25.0)
    seeds = torch.tensor([7, 8, 9])
    pop = KheperaEnv("cluttered", params, num_agents=3, num_envs=6, max_steps=15, seeds=seeds)
    run1, _ = _rollout(pop, 60)
    run2, _ = _rollout(KheperaEnv("cluttered", params, 3, 6, 15, seeds=seeds), 60)
    assert all(torch.equal(x, y) for x, y in zip(run1, run2, strict=True))
    assert any(bool(t.any()) for t in run1[5::5]), "episodes should auto-reset within the run"
    gen = torch.Generator().manual_seed(0)
    acts = [_random_actions(gen, (3, 6)) for _ in range(60)]
    pstate, pobs = pop.reset()
    solos = [KheperaEnv("cluttered", params, 1, 6, 15, seeds=seeds[k : k + 1]) for k in range(3)]
    sstates = []
    for k, s in enumerate(solos):
        st, ob = s.reset()
        assert torch.equal(ob[0], pobs[k])
        sstates.append(st)
    for act in acts:
        pres = pop.step(pstate, act)
        pstate = pres.state
        for k, s in enumerate(solos):
            sres = s.step(sstates[k], act[k : k + 1])
            sstates[k] = sres.state
            assert torch.equal(sres.obs[0], pres.obs[k]) and torch.equal(sres.reward[0], pres.reward[k])
            assert torch.equal(sres.info["pose"][0], pres.info["pose"][k])
    other = KheperaEnv("cluttered", params, 3, 6, 15, seeds=torch.tensor([7, 8, 10]))
    run3, _ = _rollout(other, 5)
    assert torch.equal(run3[0][:2], run1[0][:2]) and not torch.equal(run3[0][2], run1[0][2])


def test_checkpoint_resume():
    params = KheperaParams()
    env = KheperaEnv("office", params, 1, 16, 50, seeds=torch.tensor([2]))
    _, state = _rollout(env, 40)
    ckpt = env.get_state(state)
    gen = torch.Generator().manual_seed(5)
    acts = [_random_actions(gen, (1, 16)) for _ in range(40)]
    fresh = KheperaEnv("office", params, 1, 16, 50, seeds=torch.tensor([2]))
    s1, s2 = state, fresh.set_state(ckpt)
    touched = state.clearance < 0.01  # [1, E] worlds that may push against something
    for act in acts:
        r1, r2 = env.step(s1, act), fresh.step(s2, act)
        s1, s2 = r1.state, r2.state
        touched |= r1.info["collision"] | r2.info["collision"]
        diff = (r1.info["pose"] - r2.info["pose"]).abs().amax(-1)  # [1, E]
        assert diff[~touched].max() < 1e-9  # free robots resume exactly
        assert diff.max() < 1e-3  # contacts: pymunk's warm-start impulses are not in the checkpoint
        assert torch.equal(r1.state.t, r2.state.t) and torch.equal(r1.state.episode, r2.state.episode)
    assert touched.any() and not touched.all()


def test_rewards_and_collision_ends_episode():
    params = KheperaParams(collision_ends_episode=True, forward_reward=10.0)
    env = KheperaEnv("empty", params, 1, 4, 500, seeds=torch.tensor([0]))
    state, _ = env.reset()
    pose = torch.tensor(
        [[[0.3, 0.3, 0.0], [0.3, 0.45, 0.0], [0.55, 0.2, 0.0], [0.4, 0.4, 1.0]]], dtype=torch.float64
    )  # [1, 4, 3]
    state = env.set_state({**env.get_state(state), "pose": pose})
    done_seen = False
    for _ in range(40):
        res = env.step(state, torch.full((1, 4), 2))
        col, fwd = res.info["collision"], res.info["forward"]  # [1, 4]
        want = torch.where(col, -1.0, 0.0) + 10.0 * fwd  # [1, 4]
        assert torch.allclose(res.reward, want)
        assert torch.equal(res.terminated, col) and not (res.truncated & res.terminated).any()
        if col.any():
            done_seen = True
            assert (res.state.t[col] == 0).all()
            assert torch.equal(res.state.episode[col], state.episode[col] + 1)
        state = res.state
    assert done_seen


def test_model_contact_false_leaves_the_contact_out_of_the_predicted_reward(office_env):
    """``model_contact: false``: the model still predicts the contact and the pose, but its reward is the
    forward progress alone; the step's reward keeps the contact penalty."""
    base = KheperaParams(forward_reward=5.0)
    full = KheperaEnv("office", base, A, E, seeds=torch.tensor([11, 12]))
    odo = KheperaEnv(
        "office", KheperaParams(forward_reward=5.0, model_contact=False), A, E, seeds=torch.tensor([11, 12])
    )
    state, _ = full.reset()
    gen = torch.Generator().manual_seed(3)
    seen = False
    for _ in range(60):
        m_full, m_odo = full.model(state), odo.model(state)
        assert torch.equal(m_full.collision, m_odo.collision) and torch.equal(m_full.next_obs, m_odo.next_obs)
        want = torch.where(m_full.collision, m_full.reward + 1.0, m_full.reward)  # [A, E, K]: the penalty removed
        assert torch.allclose(m_odo.reward, want, atol=1e-6), (m_odo.reward - want).abs().max()
        assert (m_odo.reward >= 0).all()
        seen |= bool(m_full.collision.any())
        state = full.step(state, _random_actions(gen, (A, E))).state
    assert seen, "some look-ahead should predict a contact"
    s_odo, _ = odo.reset()
    res = odo.step(s_odo, torch.full((A, E), 2))
    assert torch.allclose(res.reward, torch.where(res.info["collision"], -1.0, 0.0) + 5.0 * res.info["forward"])


def test_state_index_bits(office_env):
    env = office_env
    obs = torch.zeros(2, 8)
    obs[0, 0] = 0.9
    obs[0, 7] = 0.3
    obs[1] = 0.2
    assert env.state_index(obs).tolist() == [1 + 128, 0]
    assert env.state_index(torch.ones(8)).item() == 255


def test_representative_states_seeded_per_agent():
    params = KheperaParams()
    pop = KheperaEnv("office", params, 3, 1, seeds=torch.tensor([1, 2, 3]))
    solo = KheperaEnv("office", params, 1, 1, seeds=torch.tensor([2]))
    reps = pop.representative_states(300)
    assert reps.shape == (3, 300, 8) and reps.min() >= 0 and reps.max() <= 1
    assert torch.equal(reps[1], solo.representative_states(300)[0])
    assert not torch.equal(reps[0], reps[1])
    assert (reps.amax(-1) > 0.2).float().mean() > 0.05, "some samples should be near walls or blocks"
    mixed = solo.representative_states(100, arenas=["empty", "cluttered"])
    assert mixed.shape == (1, 100, 8)


def test_representative_states_near_obstacles():
    """``pretrain_near``: that fraction of the sample lies within ``pretrain_near_distance`` of an obstacle (so
    far fewer all-zero readings), the uniform part is unchanged, and a population equals its solo runs."""
    near = KheperaParams(pretrain_near=0.5, pretrain_near_distance=0.02)
    pop = KheperaEnv("office", near, 2, 1, seeds=torch.tensor([5, 6]))
    solo = KheperaEnv("office", near, 1, 1, seeds=torch.tensor([6]))
    uni = KheperaEnv("office", KheperaParams(), 2, 1, seeds=torch.tensor([5, 6]))
    reps, reps_uni = pop.representative_states(400), uni.representative_states(400)  # [2, 400, 8] x2
    assert torch.equal(reps[1], solo.representative_states(400)[0])
    assert torch.equal(reps[:, :200], reps_uni[:, :200]), "the uniform part does not depend on the near part"
    poses = pop._sample_poses(pop.geometry, 200, 2048, 0.02)  # [2, 200, 3]: the near part's poses
    clear = pop.geometry.clearance(poses.reshape(-1, 3)[:, :2])  # [400]
    assert (clear >= 0).all() and (clear <= 0.02).all()
    zero_near = (reps[:, 200:].amax(-1) == 0).float().mean()  # near part: a sensor almost always sees the wall
    zero_uni = (reps_uni.amax(-1) == 0).float().mean()
    assert zero_uni > 0.25 and zero_near < 0.05, (zero_uni, zero_near)
    with pytest.raises(ValueError, match="pretrain_near must be in"):
        KheperaParams(pretrain_near=1.5)
    with pytest.raises(ValueError, match="pretrain_near_distance must be positive"):
        KheperaParams(pretrain_near_distance=0.0)


def test_model_cache_sees_pose_changes(office_env):
    env = office_env
    state, _ = env.reset()
    act = torch.full((A, E), 2)
    ref = env.step(state, act)  # no look-ahead: everything computed from the pose
    env.model(state)
    state.pose.numpy()[0, 0, 0] += 0.0  # untouched: the step may reuse the look-ahead
    same = env.step(state, act)
    assert torch.equal(ref.next_obs, same.next_obs) and torch.equal(ref.info["pose"], same.info["pose"])
    env.model(state)
    state.pose.numpy()[0, 0, 1] += 0.05  # moved behind the env's back after the look-ahead
    moved = env.step(state, act)
    fresh = KheperaEnv("office", KheperaParams(), A, E, 50, seeds=torch.tensor([11, 12]))
    assert torch.equal(moved.next_obs, fresh.step(state, act).next_obs)
