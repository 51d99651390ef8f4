"""The training loop's CPU bookkeeping kernels (issue 17) against the torch ops they replace.

- ``_mark_nonfinite``: ``nonfinite_agents`` and the ``bad_step`` mark in one numba pass; the same flags on NaN,
  +-inf and finite values, and it declines (the caller runs the torch ops) where a float32 sum could overflow.
- ``_accumulate``: Khepera's collision and distance counters added in numba, the torch ops' floats.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from somtd.run import loop


def _torch_mark(value, td, bad_step, mark):
    bad = loop.nonfinite_agents(value, td)  # [A]
    return bad_step.masked_fill(bad & (bad_step < 0), mark)  # [A]


@pytest.mark.parametrize("refine", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_mark_nonfinite_equals_the_torch_ops(refine, seed):
    g = torch.Generator().manual_seed(seed)
    a = 5
    value = SimpleNamespace(v=torch.randn(a, 30, generator=g), w=torch.randn(a, 30, 4, generator=g), refine=refine)
    td = torch.randn(a, 16, generator=g)  # [A, E]
    specials = [float("nan"), float("inf"), -float("inf")]
    for _ in range(3):  # nonfinite entries in random agents' td, v or w
        t = [td, value.v, value.w][int(torch.randint(0, 3, (1,), generator=g))]
        t.view(a, -1)[int(torch.randint(0, a, (1,), generator=g)), 0] = specials[seed % 3]
    bad_step = torch.tensor([-1, 3, -1, -1, 0], dtype=torch.int64)  # [A]: agents 1 and 4 already marked
    want = _torch_mark(value, td, bad_step, 7)  # [A]
    got = bad_step.clone()  # [A]
    assert loop._mark_nonfinite(value, td, got, 7)
    assert torch.equal(got, want)


def test_mark_nonfinite_declines_where_a_sum_could_overflow():
    value = SimpleNamespace(v=torch.full((2, 4), 3e38), w=torch.zeros(2, 4, 2), refine=True)
    td = torch.zeros(2, 3)  # [A, E]
    bad_step = torch.full((2,), -1, dtype=torch.int64)  # [A]
    assert not loop._mark_nonfinite(value, td, bad_step, 0)  # the torch ops decide (their sum overflows)
    assert torch.equal(bad_step, torch.full((2,), -1, dtype=torch.int64))
    assert bool(loop.nonfinite_agents(value, td).all())
    value.v = torch.full((2, 4), 1e37)  # a sum of magnitudes 4e37: finite in any order
    assert loop._mark_nonfinite(value, td, bad_step, 0) and bool((bad_step == -1).all())


def test_accumulate_info_equals_the_torch_ops():
    g = torch.Generator().manual_seed(1)
    a, e = 3, 7
    z = torch.rand(a, e, generator=g)  # [A, E]

    def state():
        return SimpleNamespace(
            ep_return=z.clone(),
            ep_length=torch.randint(0, 9, (a, e), generator=torch.Generator().manual_seed(2)),
            ep_collisions=z.clone() * 3,
            ep_distance=z.clone() / 7,
        )

    res = SimpleNamespace(
        reward=torch.randn(a, e, generator=g),
        terminated=torch.rand(a, e, generator=g) < 0.2,
        truncated=torch.rand(a, e, generator=g) < 0.2,
        info={"collision": torch.rand(a, e, generator=g) < 0.5, "distance": torch.rand(a, e, generator=g) * 0.01},
    )
    fused, ref = state(), state()
    done, any_done = loop._accumulate(fused, res)
    ref.ep_return += res.reward
    ref.ep_length += 1
    ref.ep_collisions += res.info["collision"].to(torch.float32)
    ref.ep_distance += res.info["distance"].to(torch.float32)
    assert torch.equal(done, res.terminated | res.truncated) and any_done == bool(done.any())
    for name in ("ep_return", "ep_length", "ep_collisions", "ep_distance"):
        assert torch.equal(getattr(fused, name), getattr(ref, name)), name
