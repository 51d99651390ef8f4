"""Planning and running a sweep: options, plan, sweep directory, and the grid and search drivers.

The plan is the checked base config, space, objective and sweep directory; the sweep directory gets
``config.yaml``, ``meta.json`` and (search) a lock.

``somtd.cli.sweep`` parses the command line into ``SweepOptions``; ``make_plan`` checks them (with the base
YAML's optional ``sweep:`` section as defaults) into a ``SweepPlan``; ``run_sweep`` runs it. A bad input raises
``SweepError`` (or ``ConfigError``) with one line.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from somtd.config import (
    Config,
    ConfigError,
    apply_override,
    config_from_dict,
    config_warnings,
    dump_config,
    read_yaml,
    rename_aliases,
    resolve_config_path,
)
from somtd.run.rundir import atomic_write, git_commit, versions
from somtd.sweep.members import (
    OBJECTIVES,
    Member,
    MemberResult,
    Objective,
    group_members,
    make_members,
    run_members,
)
from somtd.sweep.report import config_stats, format_table, rank, write_best, write_outputs
from somtd.sweep.space import SearchDim, SweepError, expand_grid, member_config, parse_grid, parse_search, section_space
from somtd.sweep.study import (
    DEFAULT_HEARTBEAT,
    Beater,
    Leases,
    ask_batch,
    check_fingerprint,
    complete_trials,
    fail_stale_trials,
    heartbeat,
    open_study,
    running_trials,
    safe_url,
    study_fingerprint,
    tell_batch,
    told_or_failed,
    trial_stats,
)

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

SWEEP_SECTION = ("grid", "search", "seeds", "objective", "trials", "batch")
"""The keys of a base YAML's optional ``sweep:`` section."""


@dataclass
class SweepOptions:
    """What the command line asked for (``somtd-sweep``'s flags); None where a flag was not given."""

    config: str | None = None
    """Base YAML config."""
    grid: list[str] = field(default_factory=list)
    """``--grid KEY=V1,V2,...`` specifications."""
    search: list[str] = field(default_factory=list)
    """``--search KEY=LOW:HIGH[:log]`` (or ``KEY=A,B,C``) specifications."""
    seeds: int | None = None
    """Seeds per configuration."""
    objective: str | None = None
    """Name of the objective (``OBJECTIVES``)."""
    trials: int | None = None
    """The study's total trials over all workers (search)."""
    batch: int | None = None
    """Search: trials asked at once; grid: the most members per population."""
    storage: str | None = None
    """Optuna storage URL (search)."""
    study: str | None = None
    """Optuna study name (search)."""
    sampler_seed: int | None = None
    """Seed of Optuna's TPE sampler."""
    overrides: list[str] = field(default_factory=list)
    """``--set KEY=VALUE`` assignments on the base config."""
    logdir: str = "runs"
    """Parent directory of the sweep directory."""
    run_name: str | None = None
    """Sweep directory name."""
    device: str = "cpu"
    """Torch device."""
    threads: int | None = None
    """Torch CPU threads."""
    quiet: bool = False
    """No progress bars or final table."""
    heartbeat: int = DEFAULT_HEARTBEAT
    """Seconds between trial heartbeats (search); a trial whose worker missed two is failed and asked again."""
    argv: list[str] = field(default_factory=list)
    """The command line, for ``meta.json`` and ``best.yaml``."""


@dataclass
class SweepPlan:
    """A checked sweep: the options (with the ``sweep:`` section's defaults), base config, space, directory."""

    opts: SweepOptions
    """The options, defaults from the base YAML's ``sweep:`` section filled in."""
    base: dict[str, Any]
    """The base raw config dict (``--set`` applied, no ``sweep:`` section)."""
    base_cfg: Config
    """The base config."""
    objective: Objective
    """What the sweep optimises."""
    seeds: int
    """Seeds per configuration."""
    keys: list[str]
    """The swept keys, in column order."""
    sweep_dir: Path
    """The sweep directory."""
    grid: list[tuple[str, list[Any]]] = field(default_factory=list)
    """Grid keys and values (grid mode)."""
    dims: list[SearchDim] = field(default_factory=list)
    """Search dimensions (search mode)."""
    study_name: str | None = None
    """The Optuna study (search mode)."""
    resumed: bool = False
    """A --search re-run into its existing sweep directory: earlier rows are kept."""
    prior: dict[str, list[str]] = field(default_factory=dict)
    """File name -> earlier csv lines (no header)."""


def _sweep_section(base: dict[str, Any], opts: SweepOptions) -> tuple[SweepOptions, list, list]:
    """Pop the optional ``sweep:`` section of the base YAML: defaults for the flags.

    The flags win; any --grid or --search replaces the file's whole space. Returns the options with the
    defaults and the file's (grid, search dims).
    """
    sec = base.pop("sweep", None)
    if sec is None:
        return opts, [], []
    if not isinstance(sec, dict):
        raise SweepError("sweep: expected a mapping (grid, search, seeds, objective, trials, batch)")
    for k in sec:
        if k not in SWEEP_SECTION:
            raise SweepError(f"sweep.{k}: unknown key (expected one of {', '.join(SWEEP_SECTION)})")
    defaults = {}
    for k in ("seeds", "objective", "trials", "batch"):
        if k in sec and getattr(opts, k) is None:
            v = sec[k]
            if (k == "objective") != isinstance(v, str) or isinstance(v, bool):
                raise SweepError(f"sweep.{k}: expected {'a name' if k == 'objective' else 'an int'}, got {v!r}")
            defaults[k] = v
    opts = dataclasses.replace(opts, **defaults)
    if opts.grid or opts.search:
        return opts, [], []
    return (opts, *section_space(sec))


def make_plan(opts: SweepOptions) -> SweepPlan:
    """Check the options against the base config and the sweep directory.

    Every grid value and search bound must make a valid config; an existing sweep directory is refused, except
    for a ``--search`` with a persistent storage re-run into its own directory (same study and keys), which
    resumes it.

    Raises:
        SweepError: one line naming the bad input.
        ConfigError: a bad base config or ``--set``.
    """
    if not opts.config:
        raise SweepError("the following arguments are required: --config")
    path = resolve_config_path(opts.config)  # a file, or a built-in config name, exactly as somtd-train
    base = read_yaml(path)
    opts, file_grid, file_dims = _sweep_section(base, opts)
    rename_aliases(base, str(path))  # the 0.2 layout from here on (config.yaml, best.yaml, members)
    if opts.objective is None:
        opts = dataclasses.replace(opts, objective="episodes_to_optimal")
    if bool(opts.grid or file_grid) == bool(opts.search or file_dims):
        raise SweepError("give either --grid KEY=V1,V2,... or --search KEY=LOW:HIGH (with --trials N)")
    if opts.objective not in OBJECTIVES:
        raise SweepError(f"--objective {opts.objective}: unknown; expected one of {', '.join(OBJECTIVES)}")
    for flag, v in (
        ("--seeds", opts.seeds),
        ("--trials", opts.trials),
        ("--batch", opts.batch),
        ("--threads", opts.threads),
    ):
        if v is not None and v < 1:
            raise SweepError(f"{flag}: must be >= 1, got {v}")
    grid = [parse_grid(s) for s in opts.grid] or file_grid
    dims = [parse_search(s) for s in opts.search] or file_dims
    if grid and (opts.trials is not None or opts.storage or opts.study):
        raise SweepError("--trials, --storage and --study go with --search, not --grid")
    if dims and opts.trials is None:
        raise SweepError("--search needs --trials N (the study's total number of trials)")
    for assignment in opts.overrides:
        apply_override(base, assignment)
    base_cfg = config_from_dict(copy.deepcopy(base))
    seeds = opts.seeds or base_cfg.agents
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
    name = opts.run_name or f"{Path(opts.config).stem}_sweep_{time.strftime('%Y%m%d-%H%M%S')}"
    if not name or "/" in name or name in (".", ".."):
        raise SweepError(f"--run-name {name!r}: must be a plain directory name")
    sweep_dir = Path(opts.logdir) / name
    plan = SweepPlan(opts, base, base_cfg, OBJECTIVES[opts.objective], seeds, keys, sweep_dir, grid, dims)
    if dims:
        # not the run name: workers with their own --run-name must land in one study by default
        plan.study_name = opts.study or f"{Path(opts.config).stem}_sweep"
    if sweep_dir.exists():
        if not _can_resume_dir(plan):
            raise SweepError(f"sweep directory {sweep_dir} already exists (pick another --run-name)")
        plan.resumed = True
        for fname in ("sweep.csv", "episodes.csv"):
            f = sweep_dir / fname
            plan.prior[fname] = f.read_text().splitlines()[1:] if f.is_file() else []
    return plan


def _can_resume_dir(plan: SweepPlan) -> bool:
    """A --search with a persistent storage may re-run into its own sweep directory (same study and keys)."""
    if not plan.dims or not plan.opts.storage:
        return False
    try:
        meta = json.loads((plan.sweep_dir / "meta.json").read_text())
    except (OSError, ValueError):
        return False
    try:
        head = (plan.sweep_dir / "sweep.csv").read_text().splitlines()[0].split(",")
    except FileNotFoundError:  # killed before its first batch was told: nothing of it to keep
        return meta.get("mode") == "search" and meta.get("study") == plan.study_name
    except (OSError, ValueError, IndexError):
        return False
    keys = head[3 : head.index("objective")] if "objective" in head else None  # the swept keys' columns
    return meta.get("mode") == "search" and meta.get("study") == plan.study_name and keys == plan.keys


def _start_dir(plan: SweepPlan, extra: dict[str, Any]) -> Any:
    """Create (or, for a resumed --search, reopen and lock) the sweep directory; write config.yaml, meta.json."""
    try:
        plan.sweep_dir.mkdir(parents=True, exist_ok=plan.resumed)
    except FileExistsError:
        raise SweepError(f"sweep directory {plan.sweep_dir} already exists (pick another --run-name)") from None
    lock = _lock_dir(plan) if plan.dims else None
    atomic_write(plan.sweep_dir / "config.yaml", dump_config(plan.base_cfg))
    meta = {
        **versions(),
        "git_commit": git_commit(),
        "argv": [safe_url(a) if "://" in a else a for a in plan.opts.argv],
        "objective": plan.objective.name,
        "direction": plan.objective.direction,
        "seeds": plan.seeds,
        "start_time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "resumed": plan.resumed,
        **extra,
    }
    atomic_write(plan.sweep_dir / "meta.json", json.dumps(meta, indent=2, default=str))
    return lock


def _lock_dir(plan: SweepPlan) -> Any:
    """Hold an exclusive lock on the sweep directory while this process writes it (released when it exits)."""
    if fcntl is None:  # pragma: no cover - not POSIX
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


def _write_outputs(plan: SweepPlan, results: list[MemberResult]) -> None:
    write_outputs(plan.sweep_dir, results, plan.keys, plan.prior)


def _command(plan: SweepPlan) -> str:
    return "somtd-sweep " + " ".join(plan.opts.argv)


def _train(
    plan: SweepPlan,
    members: list[Member],
    should_stop: Callable[[], bool],
    inject: Any,
    max_population: int | None = None,
) -> list[MemberResult]:
    """Train ``members`` as population(s) with the plan's objective, device, directory and logging."""
    return run_members(
        members,
        plan.objective,
        device=plan.opts.device,
        sweep_dir=plan.sweep_dir,
        tensorboard=plan.base_cfg.logging.tensorboard,
        should_stop=should_stop,
        max_population=max_population,
        progress=not plan.opts.quiet,
        inject=inject,
    )


def run_grid(plan: SweepPlan, should_stop: Callable[[], bool], inject: Any = None) -> None:
    """Run every grid configuration times the seeds; write the outputs, ``best.yaml`` and print the table.

    ``should_stop`` (Ctrl-C) ends training at the next step: what finished is written.
    """
    opts = plan.opts
    configs = expand_grid(plan.grid)
    try:
        members = make_members(configs, plan.base, plan.seeds)
    except ConfigError as exc:
        raise SweepError(str(exc)) from None
    _start_dir(plan, {"mode": "grid", "configurations": len(configs), "members": len(members)})
    if not opts.quiet:
        npop = len(group_members(members, opts.batch))
        print(
            f"somtd-sweep: {len(configs)} configurations x {plan.seeds} seeds = {len(members)} members "
            f"in {npop} population(s)",
            file=sys.stderr,
        )
    results = _train(plan, members, should_stop, inject, max_population=opts.batch)
    _write_outputs(plan, results)
    ranked = rank(config_stats(results), plan.objective)
    best = next((s for s in ranked if s.mean is not None and s.interrupted == 0), None)
    if best is not None:
        write_best(plan.sweep_dir, plan.base, best, plan.seeds, plan.objective, _command(plan))
    if not opts.quiet:
        print(format_table(ranked, plan.keys, plan.objective))
        print(f"sweep directory: {plan.sweep_dir}")


def run_search(plan: SweepPlan, should_stop: Callable[[], bool], inject: Any = None) -> None:
    """Run the Optuna study; write the outputs, ``best.yaml`` and print the table.

    Asks ``--batch`` trials at a time, trains them as one population and tells them back, until the study has
    ``--trials`` (over all workers).

    ``should_stop`` (Ctrl-C) ends training at the next step: unfinished trials are told FAIL (a re-run asks
    them again) and what finished is written.
    """
    opts = plan.opts
    study_name = plan.study_name
    hb = opts.heartbeat
    study, storage = open_study(opts.storage, study_name, opts.sampler_seed, plan.objective.direction, hb)
    check_fingerprint(study, study_fingerprint(plan.base, plan.dims, plan.objective, plan.seeds), study_name)
    meta = {"mode": "search", "study": study_name, "storage": safe_url(opts.storage), "trials": opts.trials}
    lock = _start_dir(plan, meta)  # noqa: F841 - the directory lock is held until this function returns
    batch = opts.batch or 8
    results: list[MemberResult] = []
    journal = opts.storage[len("journal:") :] if opts.storage and opts.storage.startswith("journal:") else None
    leases = Leases(journal, hb) if journal else None  # journals have no Optuna heartbeat: lease files instead
    beat = heartbeat(study, leases)
    while not should_stop():
        fail_stale_trials(study, leases)  # RUNNING trials of a worker that died: failed, so they are asked again
        trials = ask_batch(study, plan.dims, batch, opts.trials, leases.worker if leases else None)
        if not trials:
            if complete_trials(study) < opts.trials and running_trials(study):
                # trials of other workers still run (or died less than a grace period ago): wait for them
                time.sleep(min(5.0, hb / 2))
                continue
            break
        # beats every heartbeat interval from a thread, through the pre-classification and training alike
        with Beater(beat, trials, hb / 2), told_or_failed(study, trials) as told:
            configs = [dict(t.params) for t in trials]
            start = len(plan.prior.get("sweep.csv", [])) + len(results)
            members = make_members(configs, plan.base, plan.seeds, [t.number for t in trials], start=start)
            if not opts.quiet:
                print(
                    f"somtd-sweep: trials {', '.join(str(t.number) for t in trials)} ({len(members)} members); "
                    f"{complete_trials(study)}/{opts.trials} complete",
                    file=sys.stderr,
                )
            batch_results = _train(plan, members, should_stop, inject)
            results.extend(batch_results)
            tell_batch(study, trials, batch_results, told)
        _write_outputs(plan, results)
    _write_outputs(plan, results)
    if leases is not None:
        leases.release()
    ranked = rank(trial_stats(study), plan.objective)
    if ranked and ranked[0].mean is not None:
        write_best(plan.sweep_dir, plan.base, ranked[0], plan.seeds, plan.objective, _command(plan))
    if not opts.quiet:
        print(f"study {study_name}: {len(ranked)} complete trials (all workers), best first")
        print(format_table(ranked, plan.keys, plan.objective))
        print(f"sweep directory: {plan.sweep_dir}")


def run_sweep(plan: SweepPlan, should_stop: Callable[[], bool], inject: Any = None) -> None:
    """Run a plan: warn about swept keys that do nothing, then ``run_search`` or ``run_grid``.

    Args:
        plan: from ``make_plan``.
        should_stop: asked before every training step (Ctrl-C).
        inject: ``inject(pop, members)`` after building each population (tests).
    """
    if not plan.opts.quiet and "online.sigma" in plan.keys:
        for line in config_warnings(plan.base_cfg):
            print(f"somtd-sweep: warning: {line}", file=sys.stderr)
    if plan.dims:
        run_search(plan, should_stop, inject)
    else:
        run_grid(plan, should_stop, inject)


__all__ = ["SWEEP_SECTION", "SweepOptions", "SweepPlan", "make_plan", "run_grid", "run_search", "run_sweep"]
