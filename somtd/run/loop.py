"""The training loop (CleanRL-style: one readable loop over batched tensors) and its state.

``train_steps`` runs the online phase of a population: act (model look-ahead, epsilon-greedy), step every env,
learn, and record finished episodes as ``EpisodeRow``. ``LoopState`` is everything the loop needs to continue
besides the value function and the env, so a checkpoint of it resumes a run.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import torch
from numba import njit

from somtd.population import Population
from somtd.run.faults import fault_point

EPISODE_COLUMNS = ("agent", "env", "episode", "return", "length", "collisions", "distance")
"""The columns of ``episodes.csv`` (one row per finished episode)."""


class EpisodeRow(NamedTuple):
    """One finished training episode, a line of ``episodes.csv`` (columns ``EPISODE_COLUMNS``)."""

    agent: int
    """Agent index in the population."""
    env: int
    """Env index of the agent."""
    episode: int
    """Episode number of the agent, from 1, in completion order."""
    ret: float
    """Return (sum of rewards)."""
    length: int
    """Steps."""
    collisions: float
    """Steps that ended in contact (Khepera; 0 elsewhere)."""
    distance: float
    """Metres driven (Khepera; 0 elsewhere), rounded to 1e-6."""


@dataclass
class LoopState:
    """Everything the loop needs to continue, besides the value function and the env."""

    step: int
    """Global step counter (keys the random streams)."""
    env_state: Any
    """The batched env state the agents act in next."""
    obs: torch.Tensor  # [A, E, D]
    """Observations of ``env_state``."""
    ep_return: torch.Tensor  # [A, E]
    """Return of each env's running episode."""
    ep_length: torch.Tensor  # [A, E]
    """Steps of each env's running episode."""
    ep_collisions: torch.Tensor  # [A, E]
    """Collisions of each env's running episode."""
    ep_distance: torch.Tensor  # [A, E]
    """Distance of each env's running episode."""
    episodes_done: torch.Tensor  # [A] long
    """Finished episodes per agent."""
    rows: list[EpisodeRow] = field(default_factory=list)
    """Finished episodes in completion order."""
    td_abs_sum: torch.Tensor | None = None  # [A]
    """Sum of |TD error| per agent since its last finished episode."""
    elapsed: float = 0.0
    """Seconds of training before this process (resume)."""
    failed: torch.Tensor | None = None  # [A] bool
    """Agents whose values became NaN/inf: masked out of learning from then on."""
    agent_steps: torch.Tensor | None = None  # [A] long
    """Env steps each agent has taken while training, its E envs together (the ``steps`` budget counts these)."""
    row_steps: list[int] = field(default_factory=list)
    """``agent_steps`` of each row's agent when the row's episode finished (parallel to ``rows``)."""
    action_log: list[torch.Tensor] | None = None  # chunks [S_i, A, E] int8
    """Every action taken since the env's reset (None: not recorded). Envs whose simulator keeps state that
    ``get_state`` cannot capture (Khepera's pymunk warm starts) are resumed by replaying it."""

    def actions(self) -> torch.Tensor | None:
        """The action log as one tensor [S, A, E] int8 (chunks merged in place), or None if not recorded."""
        if self.action_log is None:
            return None
        if len(self.action_log) != 1:
            a, e = self.obs.shape[0], self.obs.shape[1]  # A, E
            empty = torch.zeros(0, a, e, dtype=torch.int8)  # [0, A, E]
            self.action_log = [torch.cat([empty, *self.action_log])]  # [S, A, E]
        return self.action_log[0]


def initial_loop_state(pop: Population) -> LoopState:
    """The loop state of a population before its first step: every env reset, every counter zero."""
    env_state, obs = pop.env.reset()
    a, e = obs.shape[0], obs.shape[1]  # A, E
    z = torch.zeros(a, e, dtype=torch.float32, device=obs.device)  # [A, E]
    return LoopState(
        step=0,
        env_state=env_state,
        obs=obs,
        ep_return=z.clone(),
        ep_length=torch.zeros(a, e, dtype=torch.int64, device=obs.device),  # [A, E]
        ep_collisions=z.clone(),
        ep_distance=z.clone(),
        episodes_done=torch.zeros(a, dtype=torch.int64),  # [A]
        td_abs_sum=torch.zeros(a, dtype=torch.float32, device=obs.device),  # [A]
        agent_steps=torch.zeros(a, dtype=torch.int64),  # [A]
    )


_M_TRIM_THRESHOLD = -1  # glibc mallopt parameters (malloc.h)
_M_MMAP_THRESHOLD = -3
HEAP_KEEP_BYTES = 1 << 28
"""Freed heap memory glibc keeps for reuse instead of returning it to the OS (see ``keep_freed_memory``)."""
HEAP_MMAP_BYTES = 1 << 25
"""Blocks up to this size come from the heap rather than their own mmap (glibc's largest allowed threshold)."""
_heap_tuned = False


def keep_freed_memory() -> bool:
    """Let glibc keep freed memory for the next step instead of handing it back to the OS (once per process).

    torch's CPU allocator frees every temporary at once, and glibc returns large freed blocks to the OS (each
    block above its mmap threshold is unmapped; a freed heap top above the trim threshold is trimmed). Every
    loop step then page-faults its [A, M, N] temporaries in again: ~300 minor faults per step at A x E = 1024
    on CartPole, a third of the loop's CPU time. Raising both thresholds (``mallopt``) keeps the pages mapped;
    it changes no result, only how much freed memory stays with the process (at most ``HEAP_KEEP_BYTES`` more).
    A no-op (returns False) off Linux/glibc.
    """
    global _heap_tuned
    if _heap_tuned:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    ok = bool(mallopt(_M_MMAP_THRESHOLD, HEAP_MMAP_BYTES)) and bool(mallopt(_M_TRIM_THRESHOLD, HEAP_KEEP_BYTES))
    _heap_tuned = ok
    return ok


NO_LIMIT = 1 << 62
"""The budget of a limit that is off (``episodes: 0``, ``steps: 0``)."""


def budgets(pop: Population) -> tuple[torch.Tensor, torch.Tensor]:
    """The episode and step budgets [A] long of every agent, ``NO_LIMIT`` where a limit is off."""
    ep = torch.where(pop.episodes > 0, pop.episodes, NO_LIMIT)  # [A]
    steps = pop.steps if pop.steps is not None else torch.zeros_like(pop.episodes)  # [A]
    return ep, torch.where(steps > 0, steps, NO_LIMIT)  # [A], [A]


def agents_done(pop: Population, ls: LoopState) -> torch.Tensor:
    """[A] bool: agents that are through: budget completed (episodes or steps, whichever first), or failed.

    A failed agent's values or TD errors went nonfinite: it stops there, and its summary says ``failed``.

    Without the second part a failed agent under a step budget with ``episodes: 0`` would never be done, and
    the run would end unfinished with no summary.json.
    """
    ep, st = budgets(pop)  # [A], [A]
    done = ls.episodes_done >= ep  # [A]
    if ls.agent_steps is not None:
        done = done | (ls.agent_steps >= st)  # [A]
    if ls.failed is not None:
        done = done | ls.failed  # [A]
    return done


Schedule = tuple[np.ndarray, np.ndarray, np.ndarray]
"""An epsilon schedule: start, final and decay steps [A] float64 (``epsilon_schedule``)."""


def epsilon_schedule(pop: Population) -> Schedule | None:
    """The agents' ``agent.epsilon`` -> ``agent.epsilon_final`` schedules, None when no agent has one.

    An agent without one gets final = start (its constant epsilon) in a population where others have one.
    """
    agents = [c.agent for c in pop.cfgs]
    if all(a.epsilon_final is None for a in agents):
        return None
    start = np.array([a.epsilon for a in agents], dtype=np.float64)  # [A]
    final = np.array([a.epsilon if a.epsilon_final is None else a.epsilon_final for a in agents], dtype=np.float64)
    decay = np.array([max(1, a.epsilon_decay_steps) for a in agents], dtype=np.float64)  # [A]
    return start, final, decay


def scheduled_epsilon(schedule: Schedule, agent_steps: torch.Tensor) -> torch.Tensor:
    """[A] float32: the training epsilon after ``agent_steps`` [A] env steps (linear, then ``final``).

    numpy on the host (``agent_steps`` lives there): a few microseconds per step where the torch ops cost ten
    times that.
    """
    start, final, decay = schedule  # [A] each
    t = agent_steps.cpu().numpy().astype(np.float64)  # [A]
    eps = np.where(t >= decay, final, start + (final - start) * (t / decay))  # [A]
    return torch.from_numpy(eps.astype(np.float32))  # [A]


def train_steps(
    pop: Population,
    ls: LoopState,
    on_episodes: Callable[[list[EpisodeRow]], None] | None = None,
    should_stop: Callable[[LoopState], bool] | None = None,
    on_step_end: Callable[[LoopState], None] | None = None,
) -> LoopState:
    """Run the online phase until every agent has completed its budget (or ``should_stop``).

    The budget of an agent is ``episodes`` finished episodes or ``steps`` env steps of its E envs together,
    whichever comes first (0 turns either off). E envs step together, so an agent stops at the first multiple of
    E that is >= ``steps``: exactly ``steps`` when E divides it.

    Each step: act (model look-ahead, epsilon-greedy), step all envs, TD(0) update for agents still training,
    bookkeeping of finished episodes. Agents that reached their budget are masked out of learning and their
    episodes are no longer recorded; their envs keep stepping so the batch keeps its shape. ``on_episodes``
    sees the rows of each step that finished episodes; ``should_stop`` is asked before every step;
    ``on_step_end`` sees the state at the end of every step, after the env state and observations moved on:
    one consistent instant (a checkpoint is taken there). With ``agent.epsilon_final`` schedules the learner's
    [A] ``epsilon`` is ``scheduled_epsilon`` of the agents' ``agent_steps`` (checkpointed, so resume is exact).

    Host syncs: none per step for the NaN check. The check (``nonfinite_agents``) runs on the device every step
    and masks an agent out of learning from the next step on, as before; the host reads it only at steps where
    an episode ended (before recording them) and when the loop ends, and then applies the failure as of the step
    it happened (budget, ``failed``, ``agent_steps``), so the results are the same. The one sync left per step
    is ``done.any()``: a failed agent that was the last one training may step its envs on until the next episode
    end before the loop notices (no rows, values or counts change).
    """
    env, learner = pop.env, pop.learner
    keep_freed_memory()
    if ls.failed is None:
        ls.failed = torch.zeros(pop.num_agents, dtype=torch.bool)  # [A]
    if ls.agent_steps is None:
        ls.agent_steps = torch.zeros(pop.num_agents, dtype=torch.int64)  # [A]
    ep_budget, step_budget = budgets(pop)  # [A], [A]
    e = int(ls.obs.shape[1])  # E
    # a failed agent's budget shrinks to the episodes it completed: it stops learning and logging
    budget = torch.where(ls.failed, ls.episodes_done, ep_budget)  # [A]
    dev = ls.obs.device
    # first step (index into `hist`) at which an agent's values or TD errors were nonfinite, -1: none so far
    bad_step = torch.full((pop.num_agents,), -1, dtype=torch.int64, device=dev)  # [A]
    hist: list[torch.Tensor] = []  # agent_steps [A] after each step since the last read of bad_step

    def apply_failures() -> None:
        """Read ``bad_step`` (a host sync) and fail its agents as of the step they went bad."""
        nonlocal budget
        if not hist:
            return
        first = bad_step.cpu()  # [A]
        new = (first >= 0) & ~ls.failed  # [A]
        if bool(new.any()):
            for a in new.nonzero().flatten().tolist():
                ls.agent_steps[a] = hist[int(first[a])][a]  # counted up to and including that step
            ls.failed |= new  # [A]
            budget = torch.where(ls.failed, torch.minimum(ls.episodes_done, budget), budget)  # [A]
        bad_step.fill_(-1)
        hist.clear()

    # epsilon schedules: the learner's [A] epsilon is set from the agent's step count before the step's act
    # and, before learn (where Sarsa chooses the next step's action), from the count the next act will see
    # (each agent's epsilon is final from its decay's end on: then the schedule is dropped)
    schedule = epsilon_schedule(pop)
    if schedule is not None:
        learner.epsilon.copy_(scheduled_epsilon(schedule, ls.agent_steps))  # [A]
        schedule = None if bool((ls.agent_steps.cpu().numpy() >= schedule[2]).all()) else schedule
    running_dev: torch.Tensor | None = None
    last_running: torch.Tensor | None = None
    while True:
        running = (ls.episodes_done < budget) & (ls.agent_steps < step_budget)  # [A]
        if not bool(running.any()):
            break
        if should_stop is not None and should_stop(ls):
            break
        if last_running is None or not torch.equal(running, last_running):
            running_dev, last_running = running.to(dev), running  # [A]: copied only when it changes
        active = running_dev & (bad_step < 0)  # [A]
        actions = learner.act(env, ls.env_state, ls.obs, ls.step)  # [A, E]
        if ls.action_log is not None:
            ls.action_log.append(actions.to(device="cpu", dtype=torch.int8)[None])  # [1, A, E]
        res = env.step(ls.env_state, actions)
        counted = running.long() * e  # [A]
        if schedule is not None:
            upcoming = ls.agent_steps + counted  # [A]
            learner.epsilon.copy_(scheduled_epsilon(schedule, upcoming))  # [A]
            schedule = None if bool((upcoming.cpu().numpy() >= schedule[2]).all()) else schedule
        td = learner.learn(ls.obs, res, active)  # [A, E]
        if not _mark_nonfinite(pop.value, td, bad_step, len(hist)):  # CPU: one numba pass, the same flags
            bad = nonfinite_agents(pop.value, td)  # [A] on the device
            bad_step.masked_fill_(bad & (bad_step < 0), len(hist))  # [A]
        ls.agent_steps += counted  # [A]
        hist.append(ls.agent_steps.clone())  # [A]
        ls.td_abs_sum += td.abs().sum(dim=1)  # [A]
        done, any_done = _accumulate(ls, res)  # [A, E]
        ls.step += 1
        if any_done:
            apply_failures()
            open_budget = torch.where(running, budget, ls.episodes_done)  # [A]: no rows for agents already done
            new_rows = _finish_episodes(ls, done, open_budget)
            if new_rows and on_episodes is not None:
                on_episodes(new_rows)
        ls.env_state, ls.obs = res.state, res.obs
        fault_point("step")
        if on_step_end is not None:
            on_step_end(ls)
    apply_failures()
    return ls


@njit(cache=True, nogil=True)
def _accumulate_kernel(ret, length, reward, terminated, truncated, done) -> int:  # noqa: ANN001
    """``_accumulate``'s CPU pass over the A*E envs (flat arrays): the same float32 additions; finished count."""
    n = 0
    for i in range(ret.shape[0]):
        ret[i] = ret[i] + reward[i]
        length[i] += 1
        d = terminated[i] or truncated[i]
        done[i] = d
        n += d
    return n


@njit(cache=True, nogil=True)
def _info_kernel(col, collision, dist, distance) -> None:  # noqa: ANN001
    """``_accumulate``'s Khepera counters in one pass (flat [A*E]): col += collision (bool), dist += distance."""
    one = np.float32(1.0)
    zero = np.float32(0.0)
    for i in range(col.shape[0]):
        col[i] = col[i] + (one if collision[i] else zero)
        dist[i] = dist[i] + distance[i]


def _info_arrays(ls: LoopState, res: Any) -> tuple[np.ndarray, ...] | None:
    """Flat numpy views of Khepera's counters and infos for ``_info_kernel``, or None where it does not apply."""
    col, dist = res.info.get("collision"), res.info.get("distance")
    if not (isinstance(col, torch.Tensor) and isinstance(dist, torch.Tensor)):
        return None
    parts = (ls.ep_collisions, col, ls.ep_distance, dist)
    if not (
        all(t.device.type == "cpu" and t.is_contiguous() and t.shape == ls.ep_return.shape for t in parts)
        and col.dtype == torch.bool
        and ls.ep_collisions.dtype == ls.ep_distance.dtype == dist.dtype == torch.float32
    ):
        return None
    return tuple(t.view(-1).numpy() for t in parts)  # per part: [A*E] or [A] flat views


def _accumulate(ls: LoopState, res: Any) -> tuple[torch.Tensor, bool]:
    """Add a step to the running episodes (return, length, Khepera's collisions and distance); (done [A, E], any).

    On CPU with float32 returns and rewards one numba pass (float32 adds are exact: the torch ops' floats) that
    also counts the finished envs, and one for Khepera's collisions (bool, added as 1 or 0) and distance;
    elsewhere the torch ops.
    """
    flat = (ls.ep_return, ls.ep_length, res.reward, res.terminated, res.truncated)
    if all(t.device.type == "cpu" and t.is_contiguous() for t in flat) and (
        ls.ep_return.dtype == res.reward.dtype == torch.float32
        and ls.ep_length.dtype == torch.int64
        and res.terminated.dtype == res.truncated.dtype == torch.bool
        and res.reward.shape == ls.ep_return.shape == res.terminated.shape == res.truncated.shape
    ):
        done_np = np.empty(ls.ep_return.numel(), dtype=np.bool_)  # [A*E]
        any_done = _accumulate_kernel(*(t.view(-1).numpy() for t in flat), done_np) > 0
        done = torch.from_numpy(done_np).view(ls.ep_return.shape)  # [A, E]
        info = _info_arrays(ls, res)
        if info is not None:
            _info_kernel(*info)
            return done, any_done
    else:
        ls.ep_return += res.reward  # [A, E]
        ls.ep_length += 1  # [A, E]
        done = res.terminated | res.truncated  # [A, E]
        any_done = bool(done.any())
    if "collision" in res.info:
        ls.ep_collisions += res.info["collision"].to(ls.ep_collisions.dtype)  # [A, E]
    if "distance" in res.info:
        ls.ep_distance += res.info["distance"].to(ls.ep_distance.dtype)  # [A, E]
    return done, any_done


def nonfinite_agents(value: Any, td: torch.Tensor) -> torch.Tensor:
    """[A] bool: agents whose TD errors ``td`` [A, E] or value parameters (``v``, ``w``) hold NaN or inf."""
    # One pass per tensor: a row sum is NaN/inf iff the row holds a NaN or inf (or overflows float32, which a
    # value function that large has in effect already done); isfinite(..).all() costs three passes + a copy.
    # The per-agent sums are added up and tested once: s - s is 0 for finite s and NaN for NaN or inf (two
    # small ops where isfinite is four, per tensor).
    total = td.sum(dim=1)  # [A]
    names = ("v", "w") if getattr(value, "refine", True) else ("v",)  # w only moves when refined
    for name in names:
        t = getattr(value, name, None)
        if isinstance(t, torch.Tensor):
            total = total + t.reshape(t.shape[0], -1).sum(dim=1)  # [A]
    return (total - total) != 0  # [A]


_SUM_BOUND = 1.0e38
"""Below this sum of magnitudes no float32 partial sum of finite values can overflow (float32 max ~3.4e38)."""


@njit(cache=True, nogil=True)
def _nonfinite_kernel(td, v, w, bad_step, mark) -> bool:  # noqa: ANN001
    """``nonfinite_agents`` then ``bad_step``'s mark in one pass over td [A, E], v [A, N], w [A, P] float32.

    An agent is bad iff any entry is NaN or inf (torch's sums are then NaN or inf) or its float32 sums overflow,
    which only a sum of magnitudes >= ``_SUM_BOUND`` allows: returns False (nothing marked) if one agent's is, so
    the caller runs the torch ops; True after marking ``bad_step[a] = mark`` where bad and not yet marked.
    """
    a_n = td.shape[0]
    bad = np.zeros(a_n, dtype=np.bool_)  # [A]
    for a in range(a_n):
        s = 0.0
        for arr in (td[a], v[a], w[a]):
            for x in arr:
                if not np.isfinite(x):
                    bad[a] = True
                s += abs(np.float64(x))
        if not bad[a] and s >= _SUM_BOUND:
            return False
    for a in range(a_n):
        if bad[a] and bad_step[a] < 0:
            bad_step[a] = mark
    return True


def _mark_nonfinite(value: Any, td: torch.Tensor, bad_step: torch.Tensor, mark: int) -> bool:
    """``bad_step.masked_fill_(nonfinite_agents(value, td) & (bad_step < 0), mark)`` by ``_nonfinite_kernel``.

    Returns False (nothing done) where the kernel does not apply (off CPU, other dtypes, a value without ``v``, a
    sum that could overflow): the caller runs the torch ops. The same flags (``nonfinite_agents``'s rule).
    """
    refine = getattr(value, "refine", True)
    v, w = getattr(value, "v", None), getattr(value, "w", None) if refine else None
    if not (isinstance(v, torch.Tensor) and (isinstance(w, torch.Tensor) or not refine)):
        return False
    a = td.shape[0]
    parts = [td, v] if w is None else [td, v, w]
    if not (
        all(
            t.device.type == "cpu" and t.dtype == torch.float32 and t.is_contiguous() and t.shape[0] == a for t in parts
        )
        and td.dim() == 2
        and bad_step.dtype == torch.int64
        and bad_step.device.type == "cpu"
    ):
        return False
    w_np = w.view(a, -1).numpy() if w is not None else np.zeros((a, 0), dtype=np.float32)  # [A, P]
    return _nonfinite_kernel(td.numpy(), v.view(a, -1).numpy(), w_np, bad_step.numpy(), mark)  # bool: [A] agents marked


def _finish_episodes(ls: LoopState, done: torch.Tensor, budget: torch.Tensor) -> list[EpisodeRow]:
    """Record finished episodes (completion order: by agent, then env index) and reset their accumulators."""
    pos = done.view(-1).nonzero().view(-1)  # [R] flat indices a * E + e, row-major
    e_n = int(done.shape[1])  # E
    idx = [divmod(i, e_n) for i in pos.tolist()]  # [(a, e), ...]
    ret = ls.ep_return.view(-1).index_select(0, pos).tolist()  # [R]: only the finished envs' values
    length = ls.ep_length.view(-1).index_select(0, pos).tolist()
    col = ls.ep_collisions.view(-1).index_select(0, pos).tolist()
    dist = ls.ep_distance.view(-1).index_select(0, pos).tolist()
    steps = ls.agent_steps.tolist() if ls.agent_steps is not None else [0] * int(done.shape[0])
    new_rows = []
    count, cap = ls.episodes_done.tolist(), budget.tolist()  # [A] each
    for j, (a, e) in enumerate(idx):
        if count[a] >= cap[a]:
            continue
        count[a] += 1
        new_rows.append(EpisodeRow(a, e, count[a], ret[j], length[j], col[j], round(dist[j], 6)))
        ls.row_steps.append(steps[a])
    ls.episodes_done.copy_(torch.tensor(count, dtype=ls.episodes_done.dtype))  # [A]
    ls.rows.extend(new_rows)
    for t in (ls.ep_return, ls.ep_length, ls.ep_collisions, ls.ep_distance):
        t.masked_fill_(done, 0)  # [A, E]
    return new_rows


__all__ = [
    "EPISODE_COLUMNS",
    "NO_LIMIT",
    "EpisodeRow",
    "LoopState",
    "agents_done",
    "budgets",
    "epsilon_schedule",
    "initial_loop_state",
    "keep_freed_memory",
    "nonfinite_agents",
    "scheduled_epsilon",
    "train_steps",
]
