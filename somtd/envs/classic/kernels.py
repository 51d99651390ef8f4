"""Fused CPU step of the native CartPole (numba): the same floats as the torch step, in one pass over the envs.

Why: at 16,384 envs the torch step is ~40 elementwise ops over [A, E] float64 tensors (dynamics, termination,
scaling, the mask of finished envs, their counter-based start states and observations), each a full pass over
memory plus a fresh allocation; this kernel reads each env's state once and writes its successor, both
observations and the flags. numba is somtd's hard dependency (see ``somtd.som.kernels``); CUDA keeps the torch
path.

Bit for bit with the torch path (``tests/unit/test_classic_envs.py`` checks it): every arithmetic step is the
torch expression's, in its order, with no fused multiply-add (numba contracts nothing without ``fastmath``);
``cos``/``sin`` are not recomputed here (torch's vectorised ones round differently from libm's) but passed in,
computed by torch on the same contiguous ``theta``; the start states' random bits are ``somtd.rng``'s SplitMix64
in wrapping uint64 arithmetic, which is what the int64 torch version emulates.
"""

from __future__ import annotations

import numpy as np
from numba import njit, uint64

from somtd.rng import _GOLDEN, _M64, splitmix64
from somtd.rng import mix64_u64 as _mix64  # SplitMix64's finaliser on uint64, as somtd.rng._mix64


def stream_key(stream: int) -> int:
    """``splitmix64(stream)``, the constant a tensor-counter draw of ``stream`` XORs its counters with."""
    return splitmix64(stream) & _M64


@njit(cache=True, nogil=True, inline="always")
def _uniform64(h, j):
    """Value j of a ``uniform64`` draw whose state is h: bits 2j+1 and 2j+2 of the sequence, 53 random bits."""
    g = uint64(_GOLDEN)
    hi = (_mix64(h + uint64(2 * j + 1) * g) >> uint64(32)) >> uint64(5)  # 27 bits
    lo = (_mix64(h + uint64(2 * j + 2) * g) >> uint64(32)) >> uint64(6)  # 26 bits
    return np.float64(np.int64(hi * uint64(1 << 26) + lo)) * (1.0 / (1 << 53))


@njit(cache=True, nogil=True, inline="always")
def _unpack9(c):
    """The 9 CartPole constants of ``c`` [9] as a tuple (the order of ``cartpole_step``'s docstring)."""
    return c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]


@njit(cache=True, nogil=True, inline="always")
def _scaled(v, low, inv_span):
    """One state coordinate scaled by its bounds to [0, 1], clipped, as float32 (the torch path's arithmetic)."""
    y = (v - low) * inv_span
    if y < 0.0:
        y = 0.0
    elif y > 1.0:
        y = 1.0
    return np.float32(y)


@njit(cache=True, nogil=True, inline="always")
def _accelerations(theta_dot, c, sn, force, denom, pml, total_mass, gravity):
    """CartPole's (thetaacc, xacc) under ``force``: Gymnasium's expressions in their order (every kernel's)."""
    temp = ((theta_dot * theta_dot) * pml * sn + force) / total_mass
    thetaacc = (sn * gravity - c * temp) / denom
    return thetaacc, -(((thetaacc * pml) * c) / total_mass) + temp


@njit(cache=True, nogil=True)
def cartpole_step(
    s,
    cos_t,
    sin_t,
    actions,
    t,
    episode,
    seeds,
    num_envs,
    max_steps,
    key,
    env_bits,
    consts,
    start_low,
    start_span,
    obs_low,
    obs_inv_span,
    s_out,
    next_obs,
    obs,
    terminated,
    truncated,
    t_info,
    t_out,
    episode_out,
):
    """One CartPole step of N = A*E envs with auto-reset; arrays are numpy views of the torch tensors.

    In: ``s`` [4, N] float64 (component-major state), ``cos_t``/``sin_t`` [N] of ``s[2]``, ``actions``, ``t``,
    ``episode`` [N] int64, ``seeds`` [A] int64, ``key`` the stream key (``stream_key(STREAM_RESET)``) as
    uint64, ``consts`` (force, polemass_length, total_mass, masspole, length, gravity, tau, x_threshold,
    theta_threshold), bounds [4]. Out: ``s_out`` [4, N], ``next_obs``/``obs`` [N, 4] float32, ``terminated``/
    ``truncated`` [N] bool, ``t_info`` (steps after this one), ``t_out``, ``episode_out`` [N] int64.
    """
    force_mag, pml, total_mass, masspole, length, gravity, tau, x_thr, th_thr = _unpack9(consts)
    g = uint64(_GOLDEN)
    n = s.shape[1]
    for i in range(n):
        x = s[0, i]
        x_dot = s[1, i]
        theta = s[2, i]
        theta_dot = s[3, i]
        force = force_mag if actions[i] == 1 else -force_mag
        c = cos_t[i]
        sn = sin_t[i]
        denom = (-(((c * c) * masspole) / total_mass) + 4.0 / 3.0) * length
        thetaacc, xacc = _accelerations(theta_dot, c, sn, force, denom, pml, total_mass, gravity)
        nxt0 = x + tau * x_dot
        nxt1 = x_dot + tau * xacc
        nxt2 = theta + tau * theta_dot
        nxt3 = theta_dot + tau * thetaacc
        term = abs(nxt0) > x_thr or abs(nxt2) > th_thr
        ti = t[i] + 1
        trunc = ti >= max_steps and not term
        terminated[i] = term
        truncated[i] = trunc
        t_info[i] = ti
        nxt = (nxt0, nxt1, nxt2, nxt3)
        for d in range(4):
            next_obs[i, d] = _scaled(nxt[d], obs_low[d], obs_inv_span[d])
        if term or trunc:
            ep = episode[i] + 1
            e = i % num_envs
            counter = uint64((ep << env_bits) + e)
            k = _mix64((counter ^ key) + g)
            h = _mix64(uint64(seeds[i // num_envs]) * g + k)
            for d in range(4):
                v = start_low[d] + start_span[d] * _uniform64(h, d)
                s_out[d, i] = v
                obs[i, d] = _scaled(v, obs_low[d], obs_inv_span[d])
            t_out[i] = 0
            episode_out[i] = ep
        else:
            s_out[0, i] = nxt0
            s_out[1, i] = nxt1
            s_out[2, i] = nxt2
            s_out[3, i] = nxt3
            for d in range(4):
                obs[i, d] = next_obs[i, d]
            t_out[i] = ti
            episode_out[i] = episode[i]


@njit(cache=True, nogil=True)
def cartpole_model(s, cos_t, sin_t, consts, obs_low, obs_inv_span, next_obs, terminated):
    """The successor of both actions of N envs: ``next_obs`` [N, 2, 4] float32, ``terminated`` [N, 2] bool.

    The same arithmetic as ``cartpole_step`` (and as the torch model) for action 0 (push left) and 1 (right).
    """
    force_mag, pml, total_mass, masspole, length, gravity, tau, x_thr, th_thr = _unpack9(consts)
    n = s.shape[1]
    for i in range(n):
        x = s[0, i]
        x_dot = s[1, i]
        theta = s[2, i]
        theta_dot = s[3, i]
        c = cos_t[i]
        sn = sin_t[i]
        denom = (-(((c * c) * masspole) / total_mass) + 4.0 / 3.0) * length
        nxt0 = x + tau * x_dot
        nxt2 = theta + tau * theta_dot
        term = abs(nxt0) > x_thr or abs(nxt2) > th_thr
        for k in range(2):
            force = force_mag if k == 1 else -force_mag
            thetaacc, xacc = _accelerations(theta_dot, c, sn, force, denom, pml, total_mass, gravity)
            nxt = (nxt0, x_dot + tau * xacc, nxt2, theta_dot + tau * thetaacc)
            terminated[i, k] = term
            for d in range(4):
                next_obs[i, k, d] = _scaled(nxt[d], obs_low[d], obs_inv_span[d])


@njit(cache=True, nogil=True)
def cartpole_model_step(s, cos_t, sin_t, actions, consts, obs_low, obs_inv_span, s_new, next_obs, terminated):
    """The successor of each of N envs under its own action: ``s_new`` [4, N], ``next_obs`` [N, 4], ``terminated`` [N].

    ``cartpole_model``'s arithmetic for the one action ``actions[i]`` (0 push left, 1 right); no reset.
    """
    force_mag, pml, total_mass, masspole, length, gravity, tau, x_thr, th_thr = _unpack9(consts)
    n = s.shape[1]
    for i in range(n):
        x = s[0, i]
        x_dot = s[1, i]
        theta = s[2, i]
        theta_dot = s[3, i]
        c = cos_t[i]
        sn = sin_t[i]
        denom = (-(((c * c) * masspole) / total_mass) + 4.0 / 3.0) * length
        force = force_mag if actions[i] == 1 else -force_mag
        thetaacc, xacc = _accelerations(theta_dot, c, sn, force, denom, pml, total_mass, gravity)
        nxt = (x + tau * x_dot, x_dot + tau * xacc, theta + tau * theta_dot, theta_dot + tau * thetaacc)
        terminated[i] = abs(nxt[0]) > x_thr or abs(nxt[2]) > th_thr
        for d in range(4):
            s_new[d, i] = nxt[d]
            next_obs[i, d] = _scaled(nxt[d], obs_low[d], obs_inv_span[d])
