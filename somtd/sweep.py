"""``somtd-sweep``: hyperparameter sweeps run as batched populations (grid search, or Optuna ask/tell).

A sweep is a list of *members*: one configuration (the base config with some keys set) times K seeds
(``seed_j = seed + j``). Members whose shapes and schedule names agree (``somtd.population.group_key``) train
together as one population, one member per agent; members that differ in a shape key (``agent.som.rows``,
``env.map``, ...) land in separate populations automatically. Randomness is counter-based per agent, so
member k of a population is bit for bit the solo run of its config.

- ``--grid KEY=V1,V2,...`` (repeatable): the cartesian product of the values, times ``--seeds`` K.
- ``--search KEY=LOW:HIGH[:log]`` (or ``KEY=A,B,C`` for a categorical key) with ``--trials N``: an Optuna
  study; ``--batch P`` trials are asked at a time and trained as one population of P x K agents, then told
  back (the mean objective over the K seeds). ``--trials`` is the study's total over every worker sharing
  ``--storage``; re-running the same command resumes the study.

Sweep directory ``<logdir>/<run-name>/``: ``config.yaml`` (the base config), ``meta.json``, ``sweep.csv`` (one
row per member), ``episodes.csv`` (every member's episodes), ``member_XXXX/`` TensorBoard runs with the
member's hyperparameters and summary metrics (the HPARAMS tab compares them), and ``best.yaml``: the best
configuration by its mean over seeds, runnable with ``somtd-train --config best.yaml`` (``agents`` = K).
See docs/sweeps.md.
"""

from __future__ import annotations

import argparse
import copy
import csv
import dataclasses
import io
import itertools
import json
import math
import os
import signal
import statistics
import sys
import threading
import time
import typing
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
import yaml

from somtd.cliargs import OneLineParser, add_run_flags
from somtd.config import (
    Config,
    ConfigError,
    apply_override,
    config_from_dict,
    config_warnings,
    dump_config,
    read_yaml,
)

# -- objectives ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Objective:
    """A summary metric to optimise, its direction, and the score of a member without a value."""

    name: str
    direction: str  # "minimize" | "maximize"
    worst: Callable[[Config], float]
    """Score of a member whose metric is null (e.g. never optimal) or that failed: worse than any real one."""


OBJECTIVES: dict[str, Objective] = {
    o.name: o
    for o in (
        # never optimal within the budget: one episode more than the budget
        Objective("episodes_to_optimal", "minimize", lambda c: float(c.episodes + 1)),
        # the greedy episode did not terminate within the cap: one step more than the cap
        Objective("greedy_length", "minimize", lambda c: float(c.env.max_steps + 1)),
        Objective("return_last10", "maximize", lambda c: -math.inf),
        Objective("greedy_return", "maximize", lambda c: -math.inf),
        Objective("collisions_last10", "minimize", lambda c: math.inf),
        Objective("distance_last10", "maximize", lambda c: -math.inf),
    )
}
METRICS = ("episodes_to_optimal", "greedy_length", "return_last10", "collisions_last10")
STATUSES = ("ok", "failed", "interrupted")
FORBIDDEN_KEYS = {"seed": "use --seeds K (seed_j = seed + j)", "agents": "use --seeds K"}


class SweepError(Exception):
    """Bad sweep input: reported as one ``somtd-sweep: error: ...`` line, exit 2."""


# -- keys, --grid and --search -------------------------------------------------------------------------------


def key_type(key: str) -> Any:
    """The Python type of a config key path (``agent.som.rows`` -> int); ConfigError names an unknown key."""
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ConfigError(f"{key!r}: bad key")
    cls: Any = Config
    for i, part in enumerate(parts):
        names = {f.name for f in dataclasses.fields(cls)}
        sub = ".".join(parts[: i + 1])
        if part not in names:
            raise ConfigError(f"{sub}: unknown key (expected one of {', '.join(sorted(names))})")
        tp = typing.get_type_hints(cls)[part]
        if i == len(parts) - 1:
            if dataclasses.is_dataclass(tp):
                raise ConfigError(f"{sub}: is a section, not a key")
            return tp
        if not dataclasses.is_dataclass(tp):
            raise ConfigError(f"{sub}: is not a section")
        cls = tp
    raise AssertionError  # pragma: no cover


def _check_key(flag: str, spec: str, key: str) -> Any:
    """Check a swept key; ``a+b`` links keys of one type that take the same value (square maps)."""
    types = []
    for part in key.split("+"):
        try:
            types.append(key_type(part.strip()))
        except ConfigError as exc:
            raise SweepError(f"{flag} {spec}: {exc}") from None
        if part.strip() in FORBIDDEN_KEYS:
            raise SweepError(f"{flag} {spec}: {part} cannot be swept; {FORBIDDEN_KEYS[part.strip()]}")
    if len(set(types)) != 1:
        raise SweepError(f"{flag} {spec}: linked keys {key} have different types")
    return types[0]


def _yaml_value(flag: str, spec: str, key: str, raw: str) -> Any:
    try:
        return yaml.safe_load(raw)
    except yaml.YAMLError:
        raise SweepError(f"{flag} {spec}: {key}: cannot parse value {raw!r}") from None


def parse_grid(spec: str) -> tuple[str, list[Any]]:
    """``KEY=V1,V2,...`` -> (key, values); values are YAML scalars, as with ``--set``."""
    if "=" not in spec:
        raise SweepError(f"--grid {spec}: expected KEY=V1,V2,..., e.g. online.sigma=0.25,0.5")
    key, raw = (s.strip() for s in spec.split("=", 1))
    _check_key("--grid", spec, key)
    parts = [p.strip() for p in raw.split(",")]
    if not raw or any(p == "" for p in parts):
        raise SweepError(f"--grid {spec}: {key}: expected comma-separated values, e.g. {key}=1,2")
    values = [_yaml_value("--grid", spec, key, p) for p in parts]
    if len(set(map(repr, values))) != len(values):
        raise SweepError(f"--grid {spec}: {key}: repeated value")
    return key, values


@dataclass(frozen=True)
class SearchDim:
    """One ``--search`` dimension: a float or int range (optionally log-uniform) or a categorical choice."""

    key: str
    kind: str  # "float" | "int" | "categorical"
    low: float | int | None = None
    high: float | int | None = None
    log: bool = False
    choices: tuple[Any, ...] = ()

    def distribution(self) -> Any:
        from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

        if self.kind == "int":
            return IntDistribution(int(self.low), int(self.high), log=self.log)
        if self.kind == "float":
            return FloatDistribution(float(self.low), float(self.high), log=self.log)
        return CategoricalDistribution(list(self.choices))

    def corners(self) -> list[Any]:
        return [self.low, self.high] if self.kind != "categorical" else list(self.choices)


def parse_search(spec: str) -> SearchDim:
    """``KEY=LOW:HIGH[:log]`` (int keys suggest ints) or ``KEY=A,B,C`` (categorical)."""
    if "=" not in spec:
        raise SweepError(f"--search {spec}: expected KEY=LOW:HIGH[:log], e.g. online.eta2=0.05:1:log")
    key, raw = (s.strip() for s in spec.split("=", 1))
    tp = _check_key("--search", spec, key)
    if ":" not in raw:
        parts = [p.strip() for p in raw.split(",")]
        if len(parts) < 2 or any(p == "" for p in parts):
            raise SweepError(f"--search {spec}: {key}: expected LOW:HIGH[:log] or a list of choices A,B")
        return SearchDim(key, "categorical", choices=tuple(_yaml_value("--search", spec, key, p) for p in parts))
    parts = [p.strip() for p in raw.split(":")]
    log = False
    if len(parts) == 3 and parts[2] == "log":
        log = True
        parts = parts[:2]
    if len(parts) != 2 or not all(parts):
        raise SweepError(f"--search {spec}: {key}: expected LOW:HIGH or LOW:HIGH:log")
    if tp not in (int, float):
        raise SweepError(f"--search {spec}: {key} is not numeric; give choices instead, e.g. {key}=A,B")
    bounds = [_yaml_value("--search", spec, key, p) for p in parts]
    for b in bounds:
        if isinstance(b, bool) or not isinstance(b, int | float) or not math.isfinite(b):
            raise SweepError(f"--search {spec}: {key}: bound {b!r} is not a finite number")
        if tp is int and not float(b).is_integer():
            raise SweepError(f"--search {spec}: {key} is an integer key; bound {b!r} is not an integer")
    low, high = bounds
    if not low < high:
        raise SweepError(f"--search {spec}: {key}: need LOW < HIGH, got {low}:{high}")
    if log and low <= 0:
        raise SweepError(f"--search {spec}: {key}: a log range needs LOW > 0, got {low}")
    if tp is int:
        return SearchDim(key, "int", int(low), int(high), log)
    return SearchDim(key, "float", float(low), float(high), log)


def set_key(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``a.b.c`` (or each of linked ``a.b+a.c``) in a raw config dict in place (keys checked before)."""
    for one in key.split("+"):
        *parents, last = one.strip().split(".")
        node = data
        for p in parents:
            nxt = node.get(p)
            if not isinstance(nxt, dict):
                nxt = node[p] = {}
            node = nxt
        node[last] = value


def member_config(base: dict[str, Any], params: dict[str, Any], seed_index: int = 0) -> Config:
    """The base raw config with ``params`` set, validated, as a one-agent config with seed + seed_index."""
    data = copy.deepcopy(base)
    for k, v in params.items():
        set_key(data, k, v)
    cfg = config_from_dict(data)
    return dataclasses.replace(cfg, seed=cfg.seed + seed_index, agents=1)


def expand_grid(grid: list[tuple[str, list[Any]]]) -> list[dict[str, Any]]:
    """Cartesian product of the grid, first key slowest: [{key: value, ...}, ...]."""
    keys = [k for k, _ in grid]
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in grid))]


# -- members and running them --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Member:
    index: int  # member number in this sweep (process)
    trial: int  # grid configuration index, or Optuna trial number
    seed_index: int  # j: seed = base seed + j
    params: dict[str, Any]
    cfg: Config


@dataclass
class MemberResult:
    member: Member
    status: str  # ok | failed | interrupted
    rows: list[list[Any]] = field(default_factory=list)  # this member's episodes, agent column 0
    summary: dict[str, Any] | None = None  # its entry of summarise(...), None if interrupted
    objective: float | None = None  # scored objective (worst value when null or failed); None if interrupted


def make_members(
    configs: list[dict[str, Any]],
    base: dict[str, Any],
    seeds: int,
    trials: list[int] | None = None,
    start: int = 0,
) -> list[Member]:
    """Members for each configuration (params dict) times ``seeds``; ConfigError names a bad value."""
    out = []
    for c, params in enumerate(configs):
        for j in range(seeds):
            t = trials[c] if trials is not None else c
            out.append(Member(start + len(out), t, j, params, member_config(base, params, j)))
    return out


def score(objective: Objective, status: str, summary: dict[str, Any] | None, cfg: Config) -> float | None:
    if status == "interrupted" or summary is None:
        return None
    v = summary.get(objective.name)
    if status == "failed" or v is None or not math.isfinite(float(v)):
        return objective.worst(cfg)
    return float(v)


def group_members(members: list[Member], max_population: int | None = None) -> list[list[Member]]:
    """Split members into populations by ``group_key`` (first-seen order), each at most ``max_population``."""
    from somtd.population import group_key

    groups: dict[Any, list[Member]] = {}
    for m in members:
        groups.setdefault(group_key(m.cfg), []).append(m)
    out = []
    for g in groups.values():
        size = max_population or len(g)
        out.extend(g[i : i + size] for i in range(0, len(g), size))
    return out


class _MemberBoard:
    """One TensorBoard run per member (``member_XXXX/``): episode scalars, then hparams and summaries."""

    def __init__(self, sweep_dir: Path, members: list[Member]) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writers = [SummaryWriter(str(sweep_dir / f"member_{m.index:04d}")) for m in members]

    def episode(self, k: int, row: list[Any]) -> None:
        _, _, ep, ret, length, col, dist = row
        w = self.writers[k]
        w.add_scalar("charts/episodic_return", ret, ep)
        w.add_scalar("charts/episodic_length", length, ep)
        w.add_scalar("charts/collisions", col, ep)
        w.add_scalar("charts/distance", dist, ep)

    def hparams(self, k: int, res: MemberResult, objective: Objective) -> None:
        from torch.utils.tensorboard.summary import hparams

        m = res.member
        hp: dict[str, Any] = {"trial": m.trial, "seed": m.cfg.seed, "status": res.status}
        for key, v in m.params.items():
            hp[key] = v if isinstance(v, bool | int | float | str) else str(v)
        metrics: dict[str, float] = {}
        for name in METRICS:
            v = (res.summary or {}).get(name)
            if v is not None:
                metrics[f"summary/{name}"] = float(v)
        if res.objective is not None:
            metrics[f"summary/objective_{objective.name}"] = float(res.objective)
        w = self.writers[k]
        for part in hparams(hp, metrics):
            w.file_writer.add_summary(part)
        for tag, v in metrics.items():
            w.add_scalar(tag, v, 0)

    def close(self) -> None:
        for w in self.writers:
            w.flush()
            w.close()


def run_members(
    members: list[Member],
    objective: Objective,
    *,
    device: str = "cpu",
    sweep_dir: Path | None = None,
    tensorboard: bool = False,
    should_stop: Callable[[], bool] | None = None,
    max_population: int | None = None,
    progress: bool = False,
    inject: Callable[[Any, list[Member]], None] | None = None,
    heartbeat: Callable[[], None] | None = None,
) -> list[MemberResult]:
    """Train the members as batched populations (one per ``group_key`` group); results in member order.

    ``should_stop`` (checked every step) ends training early: members that completed their budget keep their
    results, the others are ``interrupted``, and populations not yet started are not built. ``inject(pop,
    members)`` runs after building each population (tests use it to poison one member's values).
    """
    from somtd.population import build_population
    from somtd.train import greedy_rollout, initial_loop_state, summarise, train_steps

    results: dict[int, MemberResult] = {}
    stop = should_stop or (lambda: False)
    for group in group_members(members, max_population):
        if stop():
            break
        pop = build_population([m.cfg for m in group], device=device)
        if inject is not None:
            inject(pop, group)
        ls = initial_loop_state(pop)
        board = _MemberBoard(sweep_dir, group) if tensorboard and sweep_dir is not None else None
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(
                total=int(pop.episodes.sum()),
                unit="ep",
                file=sys.stderr,
                dynamic_ncols=True,
                desc=f"population of {len(group)}",
            )
        last_beat = [time.monotonic()]

        def on_episodes(
            new_rows: list[list[Any]], board: Any = board, bar: Any = bar, last_beat: list[float] = last_beat
        ) -> None:
            if board is not None:
                for row in new_rows:
                    board.episode(row[0], row)
            if bar is not None:
                bar.update(len(new_rows))
            if heartbeat is not None and time.monotonic() - last_beat[0] > 10.0:
                last_beat[0] = time.monotonic()
                heartbeat()

        train_steps(pop, ls, on_episodes, lambda _ls: stop())
        if bar is not None:
            bar.total = bar.n  # failed members stop early
            bar.close()
        failed = ls.failed.tolist() if ls.failed is not None else [False] * len(group)
        done = (ls.episodes_done >= pop.episodes).tolist()  # [A]
        greedy = greedy_rollout(pop) if pop.value is not None else None
        summ = summarise(pop, ls.rows, greedy)["agents"]
        for k, m in enumerate(group):
            status = "failed" if failed[k] else ("ok" if done[k] else "interrupted")
            rows = [[0, *r[1:]] for r in ls.rows if r[0] == k]
            entry = summ[k] if status != "interrupted" else None
            res = MemberResult(m, status, rows, entry, score(objective, status, entry, m.cfg))
            results[m.index] = res
            if board is not None and status != "interrupted":
                board.hparams(k, res, objective)
        if board is not None:
            board.close()
    return [results.get(m.index) or MemberResult(m, "interrupted") for m in members]


# -- outputs -------------------------------------------------------------------------------------------------


def _fmt(v: Any) -> Any:
    return "" if v is None else v


def sweep_csv(results: list[MemberResult], keys: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["member", "trial", "seed", *keys, "objective", "status", *METRICS, "episodes"])
    for r in results:
        m, s = r.member, r.summary or {}
        w.writerow(
            [m.index, m.trial, m.cfg.seed, *(m.params.get(k) for k in keys), _fmt(r.objective), r.status]
            + [_fmt(s.get(x)) for x in METRICS]
            + [len(r.rows)]
        )
    return buf.getvalue()


def member_episodes_csv(results: list[MemberResult]) -> str:
    from somtd.train import EPISODE_COLUMNS

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["member", *EPISODE_COLUMNS[1:]])
    for r in results:
        w.writerows([r.member.index, *row[1:]] for row in r.rows)
    return buf.getvalue()


@dataclass
class ConfigStats:
    """The objective of one configuration over its seeds."""

    trial: int
    params: dict[str, Any]
    values: list[float]  # scored objectives of the finished seeds
    failed: int = 0
    interrupted: int = 0

    @property
    def mean(self) -> float | None:
        return sum(self.values) / len(self.values) if self.values else None

    @property
    def std(self) -> float | None:
        if len(self.values) < 2:
            return 0.0 if self.values else None
        if not all(math.isfinite(v) for v in self.values):
            return math.nan
        return statistics.stdev(self.values)


def config_stats(results: list[MemberResult]) -> list[ConfigStats]:
    by_trial: dict[int, ConfigStats] = {}
    for r in results:
        m = r.member
        st = by_trial.setdefault(m.trial, ConfigStats(m.trial, m.params, []))
        if r.status == "interrupted":
            st.interrupted += 1
            continue
        st.failed += r.status == "failed"
        st.values.append(float(r.objective))
    return list(by_trial.values())


def rank(stats: list[ConfigStats], objective: Objective) -> list[ConfigStats]:
    """Best first by the mean objective; configurations with no finished seed last (ties: trial order)."""
    sign = 1.0 if objective.direction == "minimize" else -1.0
    return sorted(stats, key=lambda s: (s.mean is None or s.interrupted > 0, sign * (s.mean or 0.0), s.trial))


def _short(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def format_table(ranked: list[ConfigStats], keys: list[str], objective: Objective, top: int = 20) -> str:
    head = ["rank", "trial", *keys, "seeds", "failed", f"{objective.name} mean", "std"]
    lines = []
    for i, s in enumerate(ranked[:top], start=1):
        mean = "-" if s.mean is None else f"{s.mean:.3f}"
        std = "-" if s.std is None else f"{s.std:.3f}"
        n = f"{len(s.values)}" + (f"+{s.interrupted}i" if s.interrupted else "")
        vals = [_short(s.params.get(k)) for k in keys]
        lines.append([str(i), str(s.trial), *vals, n, str(s.failed), mean, std])
    widths = [max(len(h), *(len(row[c]) for row in lines)) if lines else len(h) for c, h in enumerate(head)]
    out = ["  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True))]
    out += ["  ".join(v.rjust(w) for v, w in zip(row, widths, strict=True)) for row in lines]
    if len(ranked) > top:
        out.append(f"({len(ranked) - top} more configurations in sweep.csv)")
    return "\n".join(out)


def best_yaml(base: dict[str, Any], best: ConfigStats, seeds: int, objective: Objective, command: str) -> str:
    cfg = member_config(base, best.params)
    cfg = dataclasses.replace(cfg, seed=cfg.seed, agents=seeds)
    params = ", ".join(f"{k}={v}" for k, v in best.params.items())
    head = (
        f"# Best configuration of a somtd-sweep by mean {objective.name} ({objective.direction}) over "
        f"{seeds} seed(s):\n#   {params}\n#   mean {best.mean:.6g}, std {best.std:.6g}, trial {best.trial}\n"
        f"# Sweep: {command}\n# Run: somtd-train --config best.yaml  (agents = the sweep's seeds)\n"
    )
    return head + dump_config(cfg)


def _atomic_write(path: Path, text: str) -> None:
    from somtd.train import _atomic_write as write

    write(path, text)


# -- Optuna storage and study --------------------------------------------------------------------------------


def safe_url(url: str | None) -> str | None:
    """The storage URL with any password masked, for meta.json and error messages."""
    if url is None or "://" not in url or "@" not in url:
        return url
    scheme, rest = url.split("://", 1)
    cred, _, host = rest.rpartition("@")
    user = cred.split(":", 1)[0]
    return f"{scheme}://{user}{':***' if ':' in cred else ''}@{host}"


def _importable(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is not None


def open_storage(url: str | None) -> Any:
    """None: in memory; ``journal:PATH``: a journal file (several processes, one machine); else an RDB URL."""
    import optuna

    if url is None:
        return optuna.storages.InMemoryStorage()
    if url.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        path = url[len("journal:") :]
        if not path:
            raise SweepError("--storage journal:PATH: missing the journal file path")
        Path(path).expanduser().resolve().parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(Path(path).expanduser())))
    if "://" not in url:
        raise SweepError(f"--storage {url}: expected sqlite:///FILE, postgresql://..., or journal:PATH")
    if url.startswith("postgresql://") and not _importable("psycopg") and _importable("psycopg2"):
        url = "postgresql+psycopg2://" + url[len("postgresql://") :]  # SQLAlchemy 2.1 defaults to psycopg 3
    # heartbeats let a re-run fail the RUNNING trials of a worker that died (not Ctrl-C: that tells them)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RDBStorage(
            url, heartbeat_interval=60, grace_period=300, engine_kwargs={"pool_pre_ping": True}
        )


def study_fingerprint(base: dict[str, Any], dims: list[SearchDim], objective: Objective, seeds: int) -> dict:
    """What every worker of one study must agree on (logging settings may differ)."""
    cfg = config_from_dict(copy.deepcopy(base))
    from somtd.config import config_to_dict

    d = config_to_dict(cfg)
    d.pop("logging", None)
    return {
        "objective": objective.name,
        "seeds": seeds,
        "search": [dataclasses.asdict(x) | {"choices": list(x.choices)} for x in dims],
        "base": d,
    }


LIVE_STATES = ("COMPLETE", "RUNNING", "WAITING")


def live_trials(study: Any) -> list[Any]:
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=tuple(TrialState[s] for s in LIVE_STATES))


def ask_batch(study: Any, dims: list[SearchDim], batch: int, total: int) -> list[Any]:
    """Ask up to ``batch`` trials without taking the study past ``total`` live trials.

    The count is checked before asking; a trial that another worker's concurrent ask pushed past the total
    (trial numbers are assigned atomically, so the first ``total`` live numbers win) is told FAIL, never run.
    """
    from optuna.trial import TrialState

    need = min(batch, total - len(live_trials(study)))
    dists = {d.key: d.distribution() for d in dims}
    asked = []
    for _ in range(max(0, need)):
        with warnings.catch_warnings():  # we record heartbeats ourselves (Optuna expects Study.optimize)
            warnings.filterwarnings("ignore", "Heartbeat of storage", UserWarning)
            t = study.ask(dists)
        before = sum(1 for x in live_trials(study) if x.number < t.number)
        if before >= total:
            t.set_user_attr("surplus", True)
            study.tell(t, state=TrialState.FAIL)
            break
        asked.append(t)
    return asked


# -- CLI -----------------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        error_class=SweepError,
        prog="somtd-sweep",
        description="Hyperparameter sweeps of somtd configs, run as batched populations (grid or Optuna).",
    )
    p.add_argument("--config", help="base YAML config (required)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...", help="grid values (repeatable)")
    p.add_argument(
        "--search",
        action="append",
        default=[],
        metavar="KEY=LOW:HIGH[:log]",
        help="Optuna search range, or KEY=A,B,C for a categorical key (repeatable)",
    )
    p.add_argument("--seeds", type=int, default=None, help="seeds per configuration, seed + j (default: agents)")
    p.add_argument(
        "--objective",
        default=None,
        help=f"one of {', '.join(OBJECTIVES)} (default: episodes_to_optimal)",
    )
    p.add_argument("--trials", type=int, default=None, help="--search: the study's total trials over all workers")
    p.add_argument(
        "--batch",
        type=int,
        default=None,
        help="--search: trials asked at once and trained as one population (default 8); "
        "--grid: the most members per population (default: all)",
    )
    p.add_argument("--storage", default=None, help="Optuna storage: sqlite:///F, postgresql://..., journal:PATH")
    p.add_argument("--study", default=None, help="Optuna study name (default: <config stem>_sweep)")
    p.add_argument("--sampler-seed", type=int, default=None, help="seed of Optuna's TPE sampler")
    add_run_flags(p, "sweep", "config stem + _sweep_ + timestamp")
    p.add_argument("--quiet", action="store_true", help="no progress bars or final table")
    return p


@dataclass
class _Plan:
    args: argparse.Namespace
    base: dict[str, Any]
    base_cfg: Config
    objective: Objective
    seeds: int
    keys: list[str]
    sweep_dir: Path
    grid: list[tuple[str, list[Any]]] = field(default_factory=list)
    dims: list[SearchDim] = field(default_factory=list)
    study_name: str | None = None
    resumed: bool = False  # --search re-run into its existing sweep directory: earlier rows are kept
    prior: dict[str, list[str]] = field(default_factory=dict)  # file name -> earlier csv lines (no header)


SWEEP_SECTION = ("grid", "search", "seeds", "objective", "trials", "batch")


def _sweep_section(base: dict[str, Any], args: argparse.Namespace) -> tuple[list, list]:
    """Pop the optional ``sweep:`` section of the base YAML: defaults for the flags (the flags win; any --grid or
    --search replaces the file's whole space). Returns the file's (grid, search dims)."""
    sec = base.pop("sweep", None)
    if sec is None:
        return [], []
    if not isinstance(sec, dict):
        raise SweepError("sweep: expected a mapping (grid, search, seeds, objective, trials, batch)")
    for k in sec:
        if k not in SWEEP_SECTION:
            raise SweepError(f"sweep.{k}: unknown key (expected one of {', '.join(SWEEP_SECTION)})")
    for k in ("seeds", "objective", "trials", "batch"):
        if k in sec and getattr(args, k) is None:
            v = sec[k]
            if (k == "objective") != isinstance(v, str) or isinstance(v, bool):
                raise SweepError(f"sweep.{k}: expected {'a name' if k == 'objective' else 'an int'}, got {v!r}")
            setattr(args, k, v)
    grid, dims = [], []
    if args.grid or args.search:
        return grid, dims
    for key, values in (sec.get("grid") or {}).items():
        _check_key("sweep.grid", str(key), str(key))
        if not isinstance(values, list) or not values:
            raise SweepError(f"sweep.grid.{key}: expected a list of values, e.g. [0.25, 0.5]")
        grid.append((str(key), values))
    for key, spec in (sec.get("search") or {}).items():
        if isinstance(spec, list):  # categorical: a list of choices
            _check_key("sweep.search", str(key), str(key))
            dims.append(SearchDim(str(key), "categorical", choices=tuple(spec)))
        else:  # "LOW:HIGH[:log]"
            dims.append(parse_search(f"{key}={spec}"))
    return grid, dims


def _plan(args: argparse.Namespace) -> _Plan:
    if not args.config:
        raise SweepError("the following arguments are required: --config")
    base = read_yaml(args.config)
    file_grid, file_dims = _sweep_section(base, args)
    if args.objective is None:
        args.objective = "episodes_to_optimal"
    if bool(args.grid or file_grid) == bool(args.search or file_dims):
        raise SweepError("give either --grid KEY=V1,V2,... or --search KEY=LOW:HIGH (with --trials N)")
    if args.objective not in OBJECTIVES:
        raise SweepError(f"--objective {args.objective}: unknown; expected one of {', '.join(OBJECTIVES)}")
    for flag, v in (
        ("--seeds", args.seeds),
        ("--trials", args.trials),
        ("--batch", args.batch),
        ("--threads", args.threads),
    ):
        if v is not None and v < 1:
            raise SweepError(f"{flag}: must be >= 1, got {v}")
    grid = [parse_grid(s) for s in args.grid] or file_grid
    dims = [parse_search(s) for s in args.search] or file_dims
    if grid and (args.trials is not None or args.storage or args.study):
        raise SweepError("--trials, --storage and --study go with --search, not --grid")
    if dims and args.trials is None:
        raise SweepError("--search needs --trials N (the study's total number of trials)")
    for assignment in args.overrides:
        apply_override(base, assignment)
    base_cfg = config_from_dict(copy.deepcopy(base))
    seeds = args.seeds or base_cfg.agents
    keys = [k for k, _ in grid] + [d.key for d in dims]
    dup = {k for k in keys if keys.count(k) > 1}
    if dup:
        raise SweepError(f"{'--grid' if grid else '--search'}: key {sorted(dup)[0]} given twice")
    # every value must make a valid config: check each grid value and each search bound up front
    for flag, key, values in [("--grid", k, v) for k, v in grid] + [("--search", d.key, d.corners()) for d in dims]:
        for v in values:
            try:
                member_config(base, {key: v})
            except ConfigError as exc:
                raise SweepError(f"{flag} {key}={v}: {exc}") from None
    name = args.run_name or f"{Path(args.config).stem}_sweep_{time.strftime('%Y%m%d-%H%M%S')}"
    if not name or "/" in name or name in (".", ".."):
        raise SweepError(f"--run-name {name!r}: must be a plain directory name")
    sweep_dir = Path(args.logdir) / name
    plan = _Plan(args, base, base_cfg, OBJECTIVES[args.objective], seeds, keys, sweep_dir, grid, dims)
    if dims:
        # not the run name: workers with their own --run-name must land in one study by default
        plan.study_name = args.study or f"{Path(args.config).stem}_sweep"
    if sweep_dir.exists():
        if not _can_resume_dir(plan):
            raise SweepError(f"sweep directory {sweep_dir} already exists (pick another --run-name)")
        plan.resumed = True
        for fname in ("sweep.csv", "episodes.csv"):
            f = sweep_dir / fname
            plan.prior[fname] = f.read_text().splitlines()[1:] if f.is_file() else []
    return plan


def _can_resume_dir(plan: _Plan) -> bool:
    """A --search with a persistent storage may re-run into its own sweep directory (same study and keys)."""
    if not plan.dims or not plan.args.storage:
        return False
    try:
        meta = json.loads((plan.sweep_dir / "meta.json").read_text())
        head = (plan.sweep_dir / "sweep.csv").read_text().splitlines()[0].split(",")
    except (OSError, ValueError, IndexError):
        return False
    return meta.get("mode") == "search" and meta.get("study") == plan.study_name and head[3:-7] == plan.keys


def _start_dir(plan: _Plan, extra: dict[str, Any]) -> Any:
    """Create (or, for a resumed --search, reopen and lock) the sweep directory; write config.yaml, meta.json."""
    from somtd.train import _git_commit, _versions

    try:
        plan.sweep_dir.mkdir(parents=True, exist_ok=plan.resumed)
    except FileExistsError:
        raise SweepError(f"sweep directory {plan.sweep_dir} already exists (pick another --run-name)") from None
    lock = _lock_dir(plan) if plan.dims else None
    _atomic_write(plan.sweep_dir / "config.yaml", dump_config(plan.base_cfg))
    meta = {
        **_versions(),
        "git_commit": _git_commit(),
        "argv": [safe_url(a) if "://" in a else a for a in plan.args.argv],
        "objective": plan.objective.name,
        "direction": plan.objective.direction,
        "seeds": plan.seeds,
        "start_time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "resumed": plan.resumed,
        **extra,
    }
    _atomic_write(plan.sweep_dir / "meta.json", json.dumps(meta, indent=2, default=str))
    return lock


def _write_outputs(plan: _Plan, results: list[MemberResult]) -> None:
    for fname, text in (("sweep.csv", sweep_csv(results, plan.keys)), ("episodes.csv", member_episodes_csv(results))):
        head, *rows = text.splitlines()
        _atomic_write(plan.sweep_dir / fname, "\n".join([head, *plan.prior.get(fname, []), *rows]) + "\n")


def _lock_dir(plan: _Plan) -> Any:
    """Hold an exclusive lock on the sweep directory while this process writes it (released when it exits)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    f = open(plan.sweep_dir / ".lock", "w")  # noqa: SIM115 - held for the process's run
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise SweepError(
            f"sweep directory {plan.sweep_dir} is in use by another worker; give each worker on one machine its "
            "own --run-name"
        ) from None
    return f


class _Interrupt:
    """Ctrl-C raises a flag; training stops at the next step boundary and what finished is written."""

    def __init__(self) -> None:
        self.hit = False
        self.previous: Any = None

    def __enter__(self) -> _Interrupt:
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self._on)
        return self

    def _on(self, signum: int, frame: Any) -> None:
        if not self.hit:
            print("somtd-sweep: interrupted; finishing the current step ...", file=sys.stderr)
        self.hit = True

    def __exit__(self, *exc: Any) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


def _command(plan: _Plan) -> str:
    return "somtd-sweep " + " ".join(plan.args.argv)


def run_grid(plan: _Plan, stop: _Interrupt, inject: Any = None) -> int:
    args = plan.args
    configs = expand_grid(plan.grid)
    try:
        members = make_members(configs, plan.base, plan.seeds)
    except ConfigError as exc:
        raise SweepError(str(exc)) from None
    _start_dir(plan, {"mode": "grid", "configurations": len(configs), "members": len(members)})
    if not args.quiet:
        npop = len(group_members(members, args.batch))
        print(
            f"somtd-sweep: {len(configs)} configurations x {plan.seeds} seeds = {len(members)} members "
            f"in {npop} population(s)",
            file=sys.stderr,
        )
    results = run_members(
        members,
        plan.objective,
        device=args.device,
        sweep_dir=plan.sweep_dir,
        tensorboard=plan.base_cfg.logging.tensorboard,
        should_stop=lambda: stop.hit,
        max_population=args.batch,
        progress=not args.quiet,
        inject=inject,
    )
    _write_outputs(plan, results)
    ranked = rank(config_stats(results), plan.objective)
    best = next((s for s in ranked if s.mean is not None and s.interrupted == 0), None)
    if best is not None:
        _atomic_write(
            plan.sweep_dir / "best.yaml",
            best_yaml(plan.base, best, plan.seeds, plan.objective, _command(plan)),
        )
    if not args.quiet:
        print(format_table(ranked, plan.keys, plan.objective))
        print(f"sweep directory: {plan.sweep_dir}")
    return 130 if stop.hit else 0


def _trial_stats(study: Any) -> list[ConfigStats]:
    from optuna.trial import TrialState

    out = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        vals = [float(v) for v in t.user_attrs.get("objectives", [t.value])]
        out.append(ConfigStats(t.number, dict(t.params), vals, int(t.user_attrs.get("failed", 0))))
    return out


def run_search(plan: _Plan, stop: _Interrupt, inject: Any = None) -> int:
    import optuna
    from optuna.trial import TrialState

    args = plan.args
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study_name = plan.study_name
    sampler = optuna.samplers.TPESampler(seed=args.sampler_seed, constant_liar=True)
    for attempt in range(4):
        try:
            storage = open_storage(args.storage)
            study = optuna.create_study(
                study_name=study_name,
                storage=storage,
                sampler=sampler,
                direction=plan.objective.direction,
                load_if_exists=True,
            )
            break
        except SweepError:
            raise
        except Exception as exc:  # unreachable database, bad URL, locked file: one line, no traceback
            # workers started together on a fresh database race to create Optuna's tables: retry
            if attempt < 3 and not isinstance(exc, ImportError):
                time.sleep(0.5 * (attempt + 1) + 0.1 * (os.getpid() % 5))
                continue
            raise SweepError(
                f"--storage {safe_url(args.storage)}: cannot open study {study_name!r}: "
                f"{exc.__class__.__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            ) from None
    fp = study_fingerprint(plan.base, plan.dims, plan.objective, plan.seeds)
    old = study.user_attrs.get("somtd")
    if old is None:
        study.set_user_attr("somtd", json.loads(json.dumps(fp, default=str)))
    elif old != json.loads(json.dumps(fp, default=str)):
        diff = [k for k in fp if json.loads(json.dumps(fp[k], default=str)) != old.get(k)]
        raise SweepError(
            f"--study {study_name}: the stored study differs in {', '.join(diff)} "
            "(use the same base config, --search, --objective and --seeds, or another --study)"
        )
    meta = {"mode": "search", "study": study_name, "storage": safe_url(args.storage), "trials": args.trials}
    lock = _start_dir(plan, meta)  # noqa: F841 - the directory lock is held until this function returns
    batch = args.batch or 8
    results: list[MemberResult] = []
    enabled = getattr(storage, "is_heartbeat_enabled", None)
    beat = storage.record_heartbeat if enabled is not None and enabled() else None
    while not stop.hit:
        if beat is not None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                optuna.storages.fail_stale_trials(study)  # RUNNING trials of a worker that died
        trials = ask_batch(study, plan.dims, batch, args.trials)
        if not trials:
            break
        if beat is not None:
            for t in trials:
                beat(t._trial_id)
        told: set[int] = set()
        try:
            configs = [dict(t.params) for t in trials]
            start = len(plan.prior.get("sweep.csv", [])) + len(results)
            members = make_members(configs, plan.base, plan.seeds, [t.number for t in trials], start=start)
            if not args.quiet:
                done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
                print(
                    f"somtd-sweep: trials {', '.join(str(t.number) for t in trials)} ({len(members)} members); "
                    f"{done}/{args.trials} complete",
                    file=sys.stderr,
                )
            batch_results = run_members(
                members,
                plan.objective,
                device=args.device,
                sweep_dir=plan.sweep_dir,
                tensorboard=plan.base_cfg.logging.tensorboard,
                should_stop=lambda: stop.hit,
                progress=not args.quiet,
                inject=inject,
                heartbeat=(lambda ts=trials: [beat(t._trial_id) for t in ts]) if beat is not None else None,
            )
            results.extend(batch_results)
            for t in trials:
                mine = [r for r in batch_results if r.member.trial == t.number]
                if any(r.status == "interrupted" for r in mine):
                    t.set_user_attr("interrupted", True)
                    study.tell(t, state=TrialState.FAIL)  # not counted: a re-run asks it again
                    told.add(t.number)
                    continue
                vals = [float(r.objective) for r in mine]
                t.set_user_attr("objectives", vals)
                t.set_user_attr("seeds", [r.member.cfg.seed for r in mine])
                t.set_user_attr("failed", sum(r.status == "failed" for r in mine))
                study.tell(t, sum(vals) / len(vals))
                told.add(t.number)
        finally:  # an error mid-batch must not leave trials RUNNING in a shared study
            for t in trials:
                if t.number not in told:
                    study.tell(t, state=TrialState.FAIL)
        _write_outputs(plan, results)
    _write_outputs(plan, results)
    ranked = rank(_trial_stats(study), plan.objective)
    if ranked and ranked[0].mean is not None:
        _atomic_write(
            plan.sweep_dir / "best.yaml",
            best_yaml(plan.base, ranked[0], plan.seeds, plan.objective, _command(plan)),
        )
    if not args.quiet:
        print(f"study {study_name}: {len(ranked)} complete trials (all workers), best first")
        print(format_table(ranked, plan.keys, plan.objective))
        print(f"sweep directory: {plan.sweep_dir}")
    return 130 if stop.hit else 0


def main(argv: list[str] | None = None, *, _inject: Any = None) -> int:
    """Entry point of ``somtd-sweep``; returns the exit status (0, 2 bad input, 130 interrupted)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        args.argv = argv
        if args.device == "cuda" and not torch.cuda.is_available():
            raise SweepError("--device cuda: CUDA is not available on this machine")
        if args.search:
            try:
                import optuna  # noqa: F401
            except ImportError:
                raise SweepError("--search needs Optuna: pip install 'somtd[sweep]'") from None
        plan = _plan(args)
        if not args.quiet and "online.sigma" in plan.keys:
            for line in config_warnings(plan.base_cfg):
                print(f"somtd-sweep: warning: {line}", file=sys.stderr)
        threads = args.threads or (1 if args.device == "cpu" else torch.get_num_threads())
        torch.set_num_threads(threads)
        with _Interrupt() as stop:
            if plan.dims:
                return run_search(plan, stop, _inject)
            return run_grid(plan, stop, _inject)
    except (SweepError, ConfigError) as exc:
        print(f"somtd-sweep: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
