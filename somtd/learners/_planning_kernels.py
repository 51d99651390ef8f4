"""Fused CPU kernels (numba) for the planning backups of ``PlanningTD0`` with static SOM features (issue 17).

One call runs all P backups of one real step for every agent: for agent a (outermost) and backup j (in order,
each on the output weights the previous one left), every drawn slot s of the ring buffer is read in place
(no gathered copies) and

    V(f(s, k)) from the remembered features, q_k = gamma * V (0 where terminal) (+ r(s, k)),
    y = max over valid k of q_k, applied where the agent is active, s has a valid action and (``lower_only``)
    y < V(s);

then eq. 7 on the output weights, exactly as ``SomValueMap.update_from``:

- soft readout (features g [B, N]): v_i += eta2 * sum_m g_mi (y_m - V(s_m)) / max(1, sum_m g_mi);
- winner readout (winners c [B], neighbourhood table h [U, N, N]): v_i += eta2 * sum_m h_{c_m i} (y_m - v_i)
  / max(1, sum_m h_{c_m i}).

The soft readout's dot products run in float32 in the order LLVM vectorises them (deterministic on a machine;
MKL's order, which torch uses, depends on the machine too); the per-neuron sums of the update run in float64,
each rounded to float32 where torch materialises a float32 tensor. The result equals the torch per-backup path
to float rounding, not bit for bit. The
agents are independent, so a population gives each agent the values of its solo run, bit for bit. CUDA keeps
the torch path (``PlanningTD0._plan_torch``).
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit

from somtd import rng

# SplitMix64's constants (``somtd.rng``) as numba-typed unsigned integers
_GOLDEN = np.uint64(rng._GOLDEN)
_C1 = np.uint64(rng._C1)
_C2 = np.uint64(rng._C2)


@njit(cache=True, nogil=True, inline="always")
def _mix(z):
    """SplitMix64's finaliser on uint64 (wrapping), ``rng._mix64``'s arithmetic."""
    z = (z ^ (z >> np.uint64(30))) * _C1
    z = (z ^ (z >> np.uint64(27))) * _C2
    return z ^ (z >> np.uint64(31))


@njit(cache=True, nogil=True)
def _draw_slots(seeds, stream_key, counter0, p, m, high, out):
    """``rng.randint(seeds, stream, counter0 + j, (m,), high)`` for j < p into out [A, P*M] (the same integers).

    ``seeds`` [A] uint64 (the int64 bits), ``stream_key`` = splitmix64(stream); element i of backup j is the top
    half of mix(h + (i + 1) * golden), h = mix(seed * golden + splitmix64(stream_key ^ counter)), then
    floor(float32(bits >> 8) / 2**24 * high) in float32, clamped to high - 1.
    """
    scale = np.float32(1.0 / (1 << 24))
    hi = np.float32(high)
    for a in range(seeds.shape[0]):
        lead = seeds[a] * _GOLDEN
        for j in range(p):
            key = _mix((stream_key ^ np.uint64(counter0 + j)) + _GOLDEN)
            h = _mix(lead + key)
            for i in range(m):
                z = _mix(h + np.uint64(i + 1) * _GOLDEN)
                u = np.float32((z >> np.uint64(40)) & np.uint64(0xFFFFFF)) * scale
                out[a, j * m + i] = min(np.int64(np.floor(np.float32(u * hi))), high - 1)


@njit(cache=True, nogil=True, fastmath={"reassoc"})
def _dot(f, v):
    """sum_i f_i v_i of two float32 rows [N] in float32, as torch's batched product rounds it.

    ``reassoc`` lets LLVM vectorise the sum (its order is fixed by the compiled code for this machine:
    deterministic, but neither a plain loop's order nor MKL's). ~30% less kernel time than float64 sums.
    """
    s = np.float32(0.0)
    for i in range(f.shape[0]):
        s += f[i] * v[i]
    return s


@njit(cache=True, nogil=True, inline="always")
def _target(vals, a, s, reward, term, valid, g, model_reward):
    """(y, any valid action) of slot s: max over valid k of gamma * V(f(s, k)) (+ r(s, k)) in float32.

    ``vals`` [K] holds V(f(s, k)) where k is valid and not terminal (as ``TD0Model.score`` rounds each step).
    """
    y = np.float32(-np.inf)
    anyv = False
    for k in range(vals.shape[0]):
        if valid[a, s, k]:
            anyv = True
            q = np.float32(g * (np.float32(0.0) if term[a, s, k] else vals[k]))
            y = max(y, np.float32(q + reward[a, s, k]) if model_reward else q)
    return y, anyv


@njit(cache=True, nogil=True, inline="always")
def _accumulate(num, den, row, r):
    """Add row * r to num and row to den, [N] each (the float64 sums of one backup's rows)."""
    for t in range(row.shape[0]):
        gt = np.float64(row[t])
        den[t] += gt
        num[t] += gt * r


@njit(cache=True, nogil=True)
def _plan_soft(v, idx, f_obs, f_next, reward, term, valid, active, gamma, eta2, p, m, model_reward, lower_only):  # noqa: PLR0913
    """Soft readout: all P backups of one step, in place on v [A, N].

    idx [A, P*M] buffer slots; f_obs [A, B, N] and f_next [A, B, K, N] soft weights; reward [A, B, K], term /
    valid [A, B, K] bool; active [A] bool; gamma / eta2 [A].
    """
    n_agents, n = v.shape
    kk = valid.shape[2]
    num = np.empty(n, dtype=np.float64)  # [N]
    den = np.empty(n, dtype=np.float64)  # [N]
    vals = np.zeros(kk, dtype=np.float32)  # [K]
    for a in range(n_agents):
        if not active[a]:
            continue
        va = v[a]  # [N]
        ga = gamma[a]
        e = eta2[a]
        for j in range(p):
            num[:] = 0.0
            den[:] = 0.0
            for i in range(j * m, (j + 1) * m):
                s = idx[a, i]
                for k in range(kk):
                    if valid[a, s, k] and not term[a, s, k]:
                        vals[k] = np.float32(_dot(f_next[a, s, k], va))
                y, anyv = _target(vals, a, s, reward, term, valid, ga, model_reward)
                if not anyv:
                    continue
                row = f_obs[a, s]  # [N]
                vo = np.float32(_dot(row, va))
                if lower_only and not y < vo:
                    continue
                _accumulate(num, den, row, np.float64(np.float32(y - vo)))  # the TD error, shared by the weights
            for t in range(n):
                d = np.float32(den[t])
                dc = d if d > 1.0 else np.float32(1.0)
                va[t] += np.float32(np.float32(e * np.float32(num[t])) / dc)


@njit(cache=True, nogil=True)
def _plan_winner(  # noqa: PLR0913
    v, idx, c_obs, c_next, h_tab, h_idx, reward, term, valid, active, gamma, eta2, p, m, model_reward, lower_only
):
    """Winner readout: all P backups of one step, in place on v [A, N].

    idx [A, P*M] buffer slots; c_obs [A, B] and c_next [A, B, K] winners; h_tab [U, N, N] neighbourhood rows,
    h_idx [A] each agent's table; the rest as ``_plan_soft``.
    """
    n_agents, n = v.shape
    kk = valid.shape[2]
    num = np.empty(n, dtype=np.float64)  # [N]
    den = np.empty(n, dtype=np.float64)  # [N]
    vals = np.zeros(kk, dtype=np.float32)  # [K]
    for a in range(n_agents):
        if not active[a]:
            continue
        va = v[a]  # [N]
        ha = h_tab[h_idx[a]]  # [N, N]
        ga = gamma[a]
        e = eta2[a]
        for j in range(p):
            num[:] = 0.0
            den[:] = 0.0
            for i in range(j * m, (j + 1) * m):
                s = idx[a, i]
                for k in range(kk):
                    vals[k] = va[c_next[a, s, k]]
                y, anyv = _target(vals, a, s, reward, term, valid, ga, model_reward)
                if not anyv:
                    continue
                c = c_obs[a, s]
                if lower_only and not y < va[c]:
                    continue
                row = ha[c]  # [N]
                _accumulate(num, den, row, np.float64(y))  # eq. 7: every neighbour moves toward the target itself
            for t in range(n):
                d = np.float32(den[t])
                dc = d if d > 1.0 else np.float32(1.0)
                va[t] += np.float32(np.float32(e * np.float32(np.float32(num[t]) - d * va[t])) / dc)


def _np(t: torch.Tensor) -> np.ndarray:
    """A CPU tensor's numpy view (shared memory: v is updated in place)."""
    return t.detach().contiguous().numpy()


def draw_slots(seeds: torch.Tensor, stream: int, counter0: int, steps: int, batch: int, high: int) -> torch.Tensor:
    """Every backup's slots [A, P*M] of one step: ``rng.randint`` at counters counter0 .. counter0 + P - 1.

    The same integers as ``PlanningTD0._draw_indices`` (a test checks them), without its ~60 tensor ops.
    """
    out = np.empty((seeds.shape[0], steps * batch), dtype=np.int64)  # [A, P*M]
    s64 = seeds.to(torch.int64).contiguous().numpy().view(np.uint64)  # [A]
    _draw_slots(s64, np.uint64(rng.splitmix64(stream)), counter0, steps, batch, high, out)
    return torch.from_numpy(out)  # [A, P*M]


def plan_backups(  # noqa: PLR0913
    v: torch.Tensor,
    idx: torch.Tensor,
    feats: tuple[torch.Tensor, torch.Tensor],
    buf: dict[str, torch.Tensor],
    active: torch.Tensor,
    gamma: torch.Tensor,
    eta2: torch.Tensor,
    *,
    steps: int,
    batch: int,
    soft: bool,
    model_reward: bool,
    lower_only: bool,
    h_tab: torch.Tensor | None = None,
    h_idx: torch.Tensor | None = None,
) -> None:
    """Run ``steps`` backups of ``batch`` slots each (slots ``idx`` [A, P*M]) on the output weights v [A, N].

    ``feats`` = the remembered features (obs [A, B(, N)], next_obs [A, B, K(, N)]): soft weights (``soft``) or
    winner indices; ``buf`` the look-ahead buffer's "reward", "terminated", "valid" [A, B, K]; ``active`` [A];
    ``gamma`` and ``eta2`` [A]; winner readout: the neighbourhood table ``h_tab`` [U, N, N] and each agent's
    row ``h_idx`` [A]. CPU tensors; v is updated in place.
    """
    if not v.is_contiguous():
        raise ValueError("the output weights must be contiguous (the kernel updates them in place)")
    f_obs, f_next = feats
    looks = (_np(buf["reward"]), _np(buf["terminated"]), _np(buf["valid"]))  # [A, B, K] each
    rest = (_np(active), _np(gamma.to(torch.float32)), _np(eta2.to(torch.float32)), steps, batch, model_reward)
    if soft:
        _plan_soft(_np(v), _np(idx), _np(f_obs), _np(f_next), *looks, *rest, lower_only)
    else:
        _plan_winner(_np(v), _np(idx), _np(f_obs), _np(f_next), _np(h_tab), _np(h_idx), *looks, *rest, lower_only)
