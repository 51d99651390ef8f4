"""TD(0) soft-feature reuse (issue 13): the reused path equals the recomputed path bit for bit.

With refinement off a soft SOM's features of a state never change, so ``TD0Model`` takes V(s') from the
look-ahead's features of the chosen successor and V(s) from the last step's s' (``SomValueMap.features_known``
recomputes only rows whose observation differs). These tests run the same training with reuse on and off
(``reusable_features`` forced False) and compare everything, on an exact model (CartPole, the gridworld) and on
a model that is wrong in some rows; and check where the probe turns reuse off.
"""

from __future__ import annotations

import pytest
import torch

from somtd.config import load_config
from somtd.envs.base import ModelPrediction
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.values.som_value import SomValueMap


def _train(config: str, sets: list[str], reuse: bool, break_model: bool = False):
    cfg = load_config(config, [*sets, "logging.tensorboard=false"])
    pop = build_population(solo_configs(cfg), device="cpu")
    if not reuse:
        pop.value.reusable_features = lambda e, k: False
    if break_model:
        exact = pop.env.model

        def model(state):
            # the even envs' predictions are off by 1e-3: their successors' features cannot be reused
            pred = exact(state)
            nxt = pred.next_obs.clone()  # [A, E, K, D]
            nxt[:, ::2] = (nxt[:, ::2] + 1e-3).clamp(max=1.0)  # [A, E/2, K, D]
            return ModelPrediction(nxt, pred.reward, pred.terminated, pred.valid)

        pop.env.model = model
    ls = initial_loop_state(pop)
    calls = {"known": 0}
    for name in ("features_known", "features_taken"):  # V(s) from the last s', V(s') from the look-ahead
        orig = getattr(pop.value, name)

        def counted(*args, orig=orig):
            calls["known"] += 1
            return orig(*args)

        setattr(pop.value, name, counted)
    train_steps(pop, ls)
    return ls, pop, calls["known"]


CARTPOLE = ["agents=2", "env.num_envs=16", "steps=3200", "pretrain.sample=400", "pretrain.epochs=5"]
GRIDWORLD = ["agents=2", "env.num_envs=8", "episodes=6", "env.max_steps=100", "pretrain.epochs=5"]


@pytest.mark.parametrize(
    ("config", "sets", "break_model"),
    [
        ("cartpole_td0.yaml", CARTPOLE, False),
        ("cartpole_td0.yaml", CARTPOLE, True),
        ("gridworld.yaml", GRIDWORLD, False),
    ],
    ids=["cartpole", "cartpole-inexact-model", "gridworld"],
)
def test_reused_features_train_bit_for_bit_like_recomputed(config, sets, break_model):
    off, pop_off, n_off = _train(config, sets, reuse=False, break_model=break_model)
    on, pop_on, n_on = _train(config, sets, reuse=True, break_model=break_model)
    assert n_off == 0 and n_on >= on.step  # reuse ran (V(s') every step, V(s) from the second step on)
    assert on.rows and on.rows == off.rows and on.row_steps == off.row_steps
    assert torch.equal(pop_on.value.v, pop_off.value.v)
    assert torch.equal(on.td_abs_sum, off.td_abs_sum)
    assert torch.equal(on.obs, off.obs)


def _map(a: int, n_side: int, d: int, refine: bool = False, readout: str = "soft", seed: int = 0) -> SomValueMap:
    g = torch.Generator().manual_seed(seed)
    return SomValueMap(
        torch.rand(a, n_side * n_side, d, generator=g),
        n_side,
        n_side,
        value_init=torch.zeros(a),
        sigma=torch.full((a,), 0.5),
        eta=torch.full((a,), 0.1),
        eta2=torch.full((a,), 0.3),
        refine=refine,
        readout=readout,
        soft_width=torch.full((a,), 0.6),
    )


@pytest.mark.parametrize(("a", "e", "changed"), [(1, 1024, 7), (3, 64, 40), (2, 16, 16), (2, 16, 0)])
def test_features_known_equals_features(a, e, changed):
    som = _map(a, 10, 4)
    som.v = torch.randn(a, 100, generator=torch.Generator().manual_seed(1))  # [A, N]
    g = torch.Generator().manual_seed(2)
    obs = torch.rand(a, e, 4, generator=g)  # [A, E, D]
    known = obs.clone()  # [A, E, D]
    rows = torch.randperm(a * e, generator=g)[:changed]  # rows that differ (some agents more than others)
    known.view(-1, 4)[rows] = torch.rand(changed, 4, generator=g)
    assert som.reusable_features(e, 2)
    got, all_known = som.features_known(obs, known, som.features(known))  # [A, E, N]
    assert all_known == (changed == 0)
    want = som.features(obs)  # [A, E, N]
    assert torch.equal(got, want)
    v_got, v_want = som.value_from(got), som.value(obs)  # [A, E]
    assert torch.equal(v_got, v_want)
    # the 1e-6-relative bound the lead asked for holds a fortiori
    assert torch.allclose(v_got, v_want, rtol=1e-6, atol=0.0)


def test_reuse_off_where_it_could_change_results():
    assert not _map(2, 10, 2).reusable_features(1, 4)  # one row: the matrix-vector kernel rounds differently
    assert not _map(2, 10, 2, refine=True).reusable_features(64, 4)  # prototypes move
    assert _map(2, 10, 2).reusable_features(64, 4)
    # winners: the fused kernel's winner of a row is its own in any batch (the learner checks w's version)
    assert _map(2, 10, 2, readout="winner").reusable_features(1, 4)


def test_learn_recomputes_after_the_prototypes_change():
    # a change of w between act and learn (e.g. consolidation) invalidates the kept features
    _, pop, _ = _train("cartpole_td0.yaml", ["agents=1", "env.num_envs=8", "steps=80", "pretrain.epochs=2"], True)
    ls = initial_loop_state(pop)
    learner = pop.learner
    learner.act(pop.env, ls.env_state, ls.obs, 0)
    assert learner._succ is not None
    res = pop.env.step(ls.env_state, torch.zeros(1, 8, dtype=torch.int64))
    pop.value.w.add_(0.0)  # same values, new version
    learner.learn(ls.obs, res, torch.ones(1, dtype=torch.bool))
    assert learner._succ is None and learner._next is None  # took the recomputing path, kept nothing


@pytest.mark.parametrize("seed", range(4))
def test_fused_cpu_features_equal_the_torch_ops(seed):
    # features' CPU path (cached prototype operand, clamp/scale/max/shift/threshold in one numba pass) against
    # sq_distances + the torch ops it replaces, on random maps, widths and points (a zero distance included)
    from somtd.som import sq_distances
    from somtd.som.update import _LOG_H_TINY

    g = torch.Generator().manual_seed(seed)
    for _ in range(10):
        a, r, c, d = (int(torch.randint(lo, hi, (1,), generator=g)) for lo, hi in ((1, 4), (1, 12), (2, 12), (1, 9)))
        m = int(torch.randint(1, 300, (1,), generator=g))
        som = SomValueMap(
            torch.rand(a, r * c, d, generator=g),
            r,
            c,
            value_init=torch.zeros(a),
            sigma=torch.full((a,), 0.5),
            eta=torch.zeros(a),
            eta2=torch.full((a,), 0.3),
            refine=False,
            soft_width=torch.rand(a, generator=g) + 0.2,
        )
        x = torch.rand(a, m, d, generator=g)  # [A, M, D]
        x[0, 0] = som.w[0, 0]
        z = sq_distances(x, som.w) * (-0.5 / som.tau.view(-1, 1, 1) ** 2)  # [A, M, N]
        z -= z.amax(dim=-1, keepdim=True)  # [A, M, N]
        want = torch.softmax(torch.nn.functional.threshold(z, _LOG_H_TINY, -float("inf")), dim=-1)  # [A, M, N]
        assert torch.equal(som.features(x), want)


def test_fused_cpu_features_keep_nan_and_inf_rows_like_the_torch_ops():
    # the fused logits' row minimum is an integer minimum of the clamped bits; a NaN anywhere in a row makes
    # the row NaN (amin's NaN), a point at infinity gives inf distances: both as the torch ops give them
    from somtd.som import sq_distances
    from somtd.som.update import _LOG_H_TINY

    g = torch.Generator().manual_seed(7)
    som = SomValueMap(
        torch.rand(2, 12, 3, generator=g),
        3,
        4,
        value_init=torch.zeros(2),
        sigma=torch.full((2,), 0.5),
        eta=torch.zeros(2),
        eta2=torch.full((2,), 0.3),
        refine=False,
        soft_width=torch.tensor([0.5, 2.0]),
    )
    x = torch.rand(2, 40, 3, generator=g)  # [A, M, D]
    x[0, 3, 1] = torch.nan
    x[1, 5] = torch.inf
    x[1, 6, 0] = -torch.inf
    x[0, 7] = 1e30  # finite input, inf distances
    x[1, 8] = som.w[1, 2]  # a zero distance
    z = sq_distances(x, som.w) * (-0.5 / som.tau.view(-1, 1, 1) ** 2)  # [A, M, N]
    z -= z.amax(dim=-1, keepdim=True)  # [A, M, N]
    want = torch.softmax(torch.nn.functional.threshold(z, _LOG_H_TINY, -float("inf")), dim=-1)  # [A, M, N]
    got = som.features(x)  # [A, M, N]
    assert bool(got[0, 3].isnan().all()) and bool(got[1, 5].isnan().all())
    torch.testing.assert_close(got, want, rtol=0, atol=0, equal_nan=True)


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_x_operand_kernel_equals_the_torch_ops(d):
    # features' CPU input operand [x, 1, ||x||^2] for D <= 4 adds the squares left to right, as torch's sum does
    import numpy as np

    from somtd.som.distance import x_operand
    from somtd.values import som_value

    x = torch.rand(2, 200_000, d, generator=torch.Generator().manual_seed(d)) * 3 - 1  # [A, M, D]
    want = torch.cat((x_operand(x), (x * x).sum(-1, keepdim=True)), dim=-1)  # [A, M, D+2]
    got = np.empty((2, 200_000, d + 2), dtype=np.float32)
    som_value._x_operand_kernel(x.numpy(), got)
    assert d <= som_value._XA_MAX_D and torch.equal(torch.from_numpy(got), want)


def test_in_place_softmax_equals_the_allocating_one():
    # the CPU soft readout runs torch.softmax(out=its input) for N <= _INPLACE_SOFTMAX_MAX_N
    from somtd.values import som_value

    g = torch.Generator().manual_seed(0)
    for n in [*range(1, 300, 7), 511, 1024, 4097, som_value._INPLACE_SOFTMAX_MAX_N]:
        x = torch.randn(2, 9, n, generator=g) * 5  # [A, M, N]
        x -= x.amax(-1, keepdim=True)
        x[x < -30] = -torch.inf
        x[1, 3] = -torch.inf  # an all -inf row (NaN either way)
        want = torch.softmax(x, -1)  # [A, M, N]
        torch.softmax(x, -1, out=x)
        torch.testing.assert_close(x, want, rtol=0, atol=0, equal_nan=True)


def test_features_taken_never_reads_other_dtypes_as_float32_bits():
    """float64 rows are not compared as float32 bits (the row kernel would read past the end): it fails as features."""
    cfg = load_config("cartpole_td0.yaml", ["agents=2", "env.num_envs=4", "pretrain.sample=200", "pretrain.epochs=2"])
    val = build_population(solo_configs(cfg), device="cpu").value
    k, d = 2, 4  # K actions, D dims of CartPole
    succ = torch.rand(2, 4 * k, d)  # [A, E*K, D]
    feat = val.features(succ)  # [A, E*K, N]
    chosen = succ.view(2, 4, k, d)[:, :, 0]  # [A, E, D]: action 0's successors
    actions = torch.zeros(2, 4, dtype=torch.int64)  # [A, E]
    f, _, known = val.features_taken(chosen.clone(), chosen, feat, val.value_from(feat), actions)
    assert known and torch.equal(f, feat.view(2, 4, k, -1)[:, :, 0])  # float32: every row taken
    with pytest.raises(RuntimeError, match="Double"):
        val.features(chosen.double())
    with pytest.raises(RuntimeError, match="Double"):  # the same error as features, not rows of garbage
        val.features_taken(chosen.double(), chosen, feat, val.value_from(feat), actions)
