"""The winner readout's CPU fast paths (issue 17) against the torch paths they replace, bit for bit.

- ``SomValueMap.winner_index`` keeps the winner kernel's prototype operands per version of ``w`` and skips the
  winning distances: the same indices as ``winners(obs, w)[0]`` (ties to the lowest index included), renewed
  whenever ``w`` moves (by a torch op or by the sparse refinement, which writes through numpy and moves the
  version by hand: before that, the soft readout's kept operand could go stale after a sparse refinement).
- ``TD0Model`` takes V(s') of the winner readout from the look-ahead's winners of the chosen successor (the
  prototypes do not move between act and learn), searches s's winners in one call with the rows the model
  missed (``SomValueMap.winners_taken``) and passes them to the update: training with this reuse equals
  training without it (everything compared), on Khepera's own model and on a broken one.
- The update skips ``_h_rows(c) * mask`` where every row is active (h * 1 is h).
"""

from __future__ import annotations

import pytest
import torch

from somtd.config import load_config
from somtd.envs.base import ModelPrediction
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.som import sq_distances, winners
from somtd.values.base import normalised_update
from somtd.values.som_value import SomValueMap


def _map(a: int, rows: int, cols: int, d: int, *, readout: str = "winner", sigma: float = 0.1, seed: int = 0,
         dtype: torch.dtype = torch.float32) -> SomValueMap:  # fmt: skip
    g = torch.Generator().manual_seed(seed)
    return SomValueMap(
        torch.rand(a, rows * cols, d, generator=g).to(dtype),
        rows,
        cols,
        value_init=torch.zeros(a),
        sigma=torch.full((a,), sigma),
        eta=torch.full((a,), 0.3),
        eta2=torch.full((a,), 0.37),  # not a power of two: every rounding of eq. 7 shows
        refine=True,
        readout=readout,
    )


@pytest.mark.parametrize("d", [1, 2, 3, 5, 8, 16])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_winner_index_equals_winners(d, dtype):
    som = _map(2, 6, 7, d, seed=d, dtype=dtype)
    som.w[0, 5] = som.w[0, 3]  # a tie: the lower index wins
    som.w[1, 41] = som.w[1, 0]  # a tie with the first and the last neuron
    g = torch.Generator().manual_seed(1)
    for m in (1, 3, 16, 17, 100):
        x = torch.rand(2, m, d, generator=g).to(dtype)  # [A, M, D]
        x[0, 0] = som.w[0, 3]
        x[1, m - 1] = som.w[1, 41]
        got = som.winner_index(x)  # [A, M]
        assert torch.equal(got, winners(x, som.w)[0])
        assert int(got[0, 0]) == 3 and int(got[1, m - 1]) == 0


def test_winner_index_follows_every_change_of_w():
    som = _map(2, 30, 30, 8)
    g = torch.Generator().manual_seed(2)
    x = torch.rand(2, 64, 8, generator=g)  # [A, M, D]
    assert torch.equal(som.winner_index(x), winners(x, som.w)[0])
    som.w.mul_(0.5)  # a torch op
    assert torch.equal(som.winner_index(x), winners(x, som.w)[0])
    for _ in range(3):  # the refinement (sigma 0.1 on 30x30: the sparse kernel) toward the samples themselves
        version = som.w._version
        obs = torch.rand(2, 64, 8, generator=g)  # [A, M, D]
        som.update(obs, torch.rand(2, 64, generator=g), torch.ones(2, 64, dtype=torch.bool))
        assert som.w._version != version
        assert torch.equal(som.winner_index(x), winners(x, som.w)[0])
        assert torch.equal(som.winner_index(obs), winners(obs, som.w)[0])


def test_soft_features_follow_the_sparse_refinement():
    # the soft readout keeps its prototype operand per version of w: the sparse refinement moves it
    som = _map(1, 30, 30, 8, readout="soft")
    g = torch.Generator().manual_seed(3)
    x = torch.rand(1, 32, 8, generator=g)  # [A, M, D]
    som.features(x)  # keeps the operand
    som.update(torch.rand(1, 64, 8, generator=g), torch.rand(1, 64, generator=g), torch.ones(1, 64, dtype=torch.bool))
    got = som.features(x)  # [A, M, N]
    som._w_side = None
    assert torch.equal(got, som.features(x))
    assert torch.equal(got, som._soft_weights_(sq_distances(x, som.w)))


@pytest.mark.parametrize("refine", [True, False])
@pytest.mark.parametrize("m", [1, 48, 256])
@pytest.mark.parametrize("every", [True, False])
def test_update_equals_the_torch_ops(every, m, refine):
    # eq. 7 (and eq. 3) for winners passed in (or searched), against _h_rows * mask and normalised_update (the
    # sparse refinement gives the dense ops' floats)
    som, ref = _map(2, 30, 30, 8), _map(2, 30, 30, 8)
    som.refine = ref.refine = refine
    som.v.normal_(generator=torch.Generator().manual_seed(m))  # [A, N]: values of both signs (v * den rounds)
    ref.v.copy_(som.v)
    g = torch.Generator().manual_seed(4)
    for step in range(3):
        obs = torch.rand(2, m, 8, generator=g)  # [A, M, D]
        obs[1, -1] = obs[1, 0]  # two samples with one winner
        y = torch.randn(2, m, generator=g)  # [A, M]
        mask = torch.ones(2, m, dtype=torch.bool) if every else torch.rand(2, m, generator=g) < 0.7  # [A, M]
        c = winners(obs, ref.w)[0]  # [A, M]
        h = ref._h_rows(c).mul_(mask.to(torch.float32).unsqueeze(-1))  # [A, M, N]
        before = torch.gather(ref.v, 1, c)  # [A, M]
        ref.v += normalised_update(h, y.unsqueeze(-1), ref.v.unsqueeze(-1), ref.eta2).squeeze(-1)  # [A, N]
        if refine:
            ref.w += normalised_update(h, obs, ref.w, ref.eta)  # [A, N, D]
        version = som.v._version
        if refine:
            td = som.update(obs, y, mask, feat=som.winner_index(obs) if step % 2 else None)  # [A, M]
        else:
            td = som.update_from(som.winner_index(obs), y, mask)  # [A, M]
        assert som.v._version != version
        assert torch.equal(td, torch.where(mask, y - before, torch.zeros_like(y)))
        assert torch.equal(som.v.view(torch.int32), ref.v.view(torch.int32))
        assert torch.equal(som.w.view(torch.int32), ref.w.view(torch.int32))


def _train(reuse: bool, break_model: bool):
    sets = ["agents=2", "env.num_envs=16", "steps=1920", "pretrain.sample=400", "pretrain.epochs=3"]
    cfg = load_config("khepera_fig6.yaml", [*sets, "logging.tensorboard=false"])
    pop = build_population(solo_configs(cfg), device="cpu")
    if not reuse:
        pop.value.reusable_features = lambda e, k: False
    taken = {"rows": 0}
    for name in ("features_taken", "winners_taken"):  # V(s') from the look-ahead (with s's winners: refined)
        orig = getattr(pop.value, name)

        def counted(*args, orig=orig):
            taken["rows"] += 1
            return orig(*args)

        setattr(pop.value, name, counted)
    if break_model:
        exact = pop.env.model

        def model(state):
            pred = exact(state)  # the even envs' predicted sensors are off: their winners are searched again
            nxt = pred.next_obs.clone()  # [A, E, K, D]
            nxt[:, ::2] = nxt[:, ::2] * 0.5  # [A, E/2, K, D]
            return ModelPrediction(nxt, pred.reward, pred.terminated, pred.valid)

        pop.env.model = model
    ls = initial_loop_state(pop)
    train_steps(pop, ls)
    return ls, pop, taken["rows"]


@pytest.mark.parametrize("break_model", [False, True])
def test_khepera_training_with_winner_reuse_equals_without(break_model):
    ls_on, pop_on, taken_on = _train(True, break_model)
    ls_off, pop_off, taken_off = _train(False, break_model)
    assert taken_on == 120 and taken_off == 0  # every step reused (1920 / 16 steps), or none
    assert ls_on.rows == ls_off.rows and len(ls_on.rows) == 2 * 16 * 2  # 120-step runs: 2 episodes per env
    assert torch.equal(pop_on.value.v, pop_off.value.v)
    assert torch.equal(pop_on.value.w, pop_off.value.w)
    assert torch.equal(ls_on.td_abs_sum, ls_off.td_abs_sum)


@pytest.mark.parametrize("changed", [0, 1, 5, 23])
def test_winners_taken_equals_searching_anew(changed):
    # the chosen successors' winners where s' equals them, the others (different counts per agent) and s's
    # winners searched together: each equals its own search
    som = _map(2, 30, 30, 8, seed=5)
    g = torch.Generator().manual_seed(changed)
    a, e, k = 2, 24, 3
    succ = torch.rand(a, e, k, 8, generator=g)  # [A, E, K, D]
    feat = som.winner_index(succ.reshape(a, e * k, 8))  # [A, E*K]
    v_succ = som.value_from(feat)  # [A, E*K]
    actions = torch.randint(0, k, (a, e), generator=g)  # [A, E]
    chosen = succ[torch.arange(a)[:, None], torch.arange(e)[None], actions]  # [A, E, D]
    nxt = chosen.clone()  # [A, E, D]
    nxt.view(-1, 8)[torch.randperm(a * e, generator=g)[:changed]] += 0.25  # rows the model missed
    if changed:
        nxt[0, :4] += 0.5  # agent 0 misses more rows than agent 1 (padded rows in agent 1's search)
    prev = torch.rand(a, e, 8, generator=g)  # [A, E, D]
    c_next, v_next, all_known, c_prev = som.winners_taken(nxt, chosen, feat, v_succ, actions, prev)
    assert torch.equal(c_next, winners(nxt, som.w)[0])
    assert torch.equal(c_prev, winners(prev, som.w)[0])
    known = (nxt == chosen).all(-1)  # [A, E]
    assert all_known == bool(known.all())
    assert torch.equal(v_next[known], som.value_from(c_next)[known])


def test_winners_taken_of_float64_states_takes_the_torch_path():
    som = _map(1, 5, 5, 3, seed=6)
    g = torch.Generator().manual_seed(6)
    succ = torch.rand(1, 4 * 2, 3, generator=g)  # [A, E*K, D]
    feat = som.winner_index(succ)  # [A, E*K]
    actions = torch.zeros(1, 4, dtype=torch.int64)  # [A, E]
    nxt, prev = succ[:, ::2].double(), torch.rand(1, 4, 3, generator=g).double()  # [A, E, D] float64
    c_next, _, all_known, c_prev = som.winners_taken(nxt, succ[:, ::2], feat, som.value_from(feat), actions, prev)
    assert torch.equal(c_next, winners(nxt, som.w)[0]) and torch.equal(c_prev, winners(prev, som.w)[0])
    assert not all_known  # rows of another dtype are searched, not compared


def test_winner_index_follows_a_replaced_codebook():
    som = _map(1, 6, 6, 4, seed=7)
    x = torch.rand(1, 20, 4, generator=torch.Generator().manual_seed(7))  # [A, M, D]
    som.winner_index(x)  # keeps the operands of this w
    som.w = torch.rand(1, 36, 4, generator=torch.Generator().manual_seed(8))  # a new tensor, version 0
    assert torch.equal(som.winner_index(x), winners(x, som.w)[0])
