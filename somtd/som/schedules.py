"""Decay schedules for the neighbourhood width sigma and the step size eta, and their registry.

Every schedule maps progress ``t`` in [0, T] to a value that is exactly ``start`` at t = 0 and ``end`` at
t = T:

- ``linear``:      start + (end - start) * t / T
- ``exponential``: start * (end / start) ** (t / T)          (start, end > 0)
- ``inverse``:     start / (1 + (start / end - 1) * t / T)   (start, end > 0; hyperbolic, fast early decay)

Conventions (chosen so schedules are safe in training loops):

- ``t / T`` is clamped to [0, 1]: before 0 the value is ``start``, past T it stays at ``end``.
- ``T <= 0`` means "no decay": the value is ``start`` (e.g. a one-epoch run with per-epoch decay).
- ``start``, ``end`` are floats or tensors (e.g. [A] per-agent hyperparameters); ``t`` an int/float or a
  tensor; ``T`` an int/float or a tensor. Plain numbers in give a float out; any tensor in gives a tensor,
  broadcast over all the inputs' shapes (float32 unless a float64 tensor is involved; integer steps count as
  float32). For [A] start/end with per-sample steps [M], pass start[:, None] and t[None, :] to get [A, M].
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import torch

Value = float | torch.Tensor


def linear(start: Value, end: Value, frac: Value) -> Value:
    """Straight line from start (frac = 0) to end (frac = 1)."""
    return start + (end - start) * frac


def exponential(start: Value, end: Value, frac: Value) -> Value:
    """Geometric interpolation start * (end / start) ** frac; needs start, end > 0.

    Computed as start * exp(frac * log(end / start)): torch's vectorised and scalar ``pow`` kernels disagree
    by an ulp on ~1.5% of float32 inputs (exp and log agree), which would make a member of a population of
    32+ maps differ from its solo run.
    """
    if isinstance(start, torch.Tensor) or isinstance(end, torch.Tensor) or isinstance(frac, torch.Tensor):
        return start * torch.exp(frac * torch.log(torch.as_tensor(end / start)))
    return start * math.exp(frac * math.log(end / start))


def inverse(start: Value, end: Value, frac: Value) -> Value:
    """Hyperbolic decay start / (1 + (start / end - 1) * frac); needs start, end > 0."""
    return start / (1.0 + (start / end - 1.0) * frac)


SCHEDULES: dict[str, Callable[[Value, Value, Value], Value]] = {
    "linear": linear,
    "exponential": exponential,
    "inverse": inverse,
}


def get_schedule(name: str) -> Callable[[Value, Value, Value], Value]:
    """The registered schedule ``name``; ValueError listing the valid names otherwise."""
    try:
        return SCHEDULES[name]
    except KeyError:
        raise ValueError(f"unknown schedule {name!r}; valid: {sorted(SCHEDULES)}") from None


def _as_float_tensor(v: Value, device: torch.device | None) -> torch.Tensor:
    """V as a tensor on device; integer tensors become float32."""
    t = torch.as_tensor(v, device=device)  # [*]
    return t if t.is_floating_point() else t.to(torch.float32)  # [*]


def progress(t: Value, T: Value) -> Value:
    """T / T clamped to [0, 1], and 0 where T <= 0."""
    if not isinstance(t, torch.Tensor) and not isinstance(T, torch.Tensor):
        return 0.0 if T <= 0 else min(max(float(t) / float(T), 0.0), 1.0)
    dev = t.device if isinstance(t, torch.Tensor) else T.device
    tt = _as_float_tensor(t, dev)  # [*]
    TT = _as_float_tensor(T, dev)  # [*]
    safe = torch.where(TT > 0, TT, torch.ones_like(TT))  # [*]
    return torch.where(TT > 0, (tt / safe).clamp(0.0, 1.0), torch.zeros_like(tt / safe))  # [*]


def decay(name: str, start: Value, end: Value, t: Value, T: Value) -> Value:
    """Value of schedule ``name`` at step ``t`` of ``T`` (see the module docstring for the conventions)."""
    fn = get_schedule(name)
    frac = progress(t, T)
    tensors = [v for v in (frac, start, end) if isinstance(v, torch.Tensor)]
    if tensors:
        # Python numbers become tensors of the tensors' float dtype, so a float hyperparameter and the same
        # value inside a per-agent tensor give bit-identical schedules (solo run == population member).
        dev = tensors[0].device
        floats = [v.dtype for v in tensors if v.is_floating_point()]
        dtype = functools.reduce(torch.promote_types, floats, floats[0]) if floats else torch.float32
        frac, start, end = (torch.as_tensor(v, dtype=dtype, device=dev) for v in (frac, start, end))  # [*]
        out = fn(start, end, frac)  # [*]
        # Pin the endpoints exactly (pow / division can be off by an ulp).
        out = torch.where(frac <= 0, start, out)  # [*]
        return torch.where(frac >= 1, end, out)  # [*]
    if frac <= 0:
        return float(start)
    if frac >= 1:
        return float(end)
    return float(fn(float(start), float(end), frac))
