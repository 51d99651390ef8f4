"""``somtd-sweep``: hyperparameter sweeps run as batched populations (grid search, or Optuna ask/tell).

The flags, the exit codes and the error boundary; the sweep itself is ``somtd.sweep`` (see its package
docstring and docs/sweeps.md). Exit 0 done, 2 bad input (one ``somtd-sweep: error: ...`` line), 130
interrupted (what finished is written).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import torch

from somtd.cli.args import OneLineParser, add_run_flags, one_line_errors
from somtd.config import ConfigError
from somtd.run.interrupt import Interrupt
from somtd.sweep.driver import SweepOptions, make_plan, run_sweep
from somtd.sweep.members import OBJECTIVES
from somtd.sweep.space import SweepError
from somtd.sweep.study import DEFAULT_HEARTBEAT, require_optuna

INTERRUPTED = "somtd-sweep: interrupted; finishing the current step ..."
"""Printed at the first Ctrl-C."""


def build_parser() -> argparse.ArgumentParser:
    """The somtd-sweep parser; its errors raise ``SweepError``."""
    p = OneLineParser(
        error_class=SweepError,
        prog="somtd-sweep",
        description="Hyperparameter sweeps of somtd configs, run as batched populations (grid or Optuna).",
    )
    p.add_argument("--config", help="base YAML config file, or a built-in config name (required)")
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
    p.add_argument(
        "--heartbeat",
        type=int,
        default=DEFAULT_HEARTBEAT,
        metavar="SECONDS",
        help=f"--search: seconds between trial heartbeats (default {DEFAULT_HEARTBEAT}); a trial whose worker "
        "stopped beating for twice that is failed and asked again",
    )
    add_run_flags(p, "sweep", "config stem + _sweep_ + timestamp")
    p.add_argument("--quiet", action="store_true", help="no progress bars or final table")
    return p


def sweep_options(args: argparse.Namespace, argv: list[str]) -> SweepOptions:
    """The parsed flags as the driver's plain ``SweepOptions`` (``argv`` recorded for meta.json/best.yaml)."""
    return SweepOptions(
        config=args.config,
        grid=list(args.grid),
        search=list(args.search),
        seeds=args.seeds,
        objective=args.objective,
        trials=args.trials,
        batch=args.batch,
        storage=args.storage,
        study=args.study,
        sampler_seed=args.sampler_seed,
        overrides=list(args.overrides),
        logdir=args.logdir,
        run_name=args.run_name,
        device=args.device,
        threads=args.threads,
        quiet=args.quiet,
        heartbeat=args.heartbeat,
        argv=list(argv),
    )


def _main(argv: list[str], inject: Any) -> int:
    args = build_parser().parse_args(argv)
    if args.heartbeat < 1:
        raise SweepError(f"--heartbeat: must be >= 1 second, got {args.heartbeat}")
    if args.device == "cuda" and not torch.cuda.is_available():
        raise SweepError("--device cuda: CUDA is not available on this machine")
    if args.search:
        require_optuna()
    plan = make_plan(sweep_options(args, argv))
    threads = args.threads or (1 if args.device == "cpu" else torch.get_num_threads())
    torch.set_num_threads(threads)
    with Interrupt(INTERRUPTED) as stop:
        run_sweep(plan, stop, inject)
        return 130 if stop.hit else 0


def main(argv: list[str] | None = None, *, _inject: Any = None) -> int:
    """Entry point of ``somtd-sweep``; returns the exit status (0, 2 bad input, 130 interrupted)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    return one_line_errors("somtd-sweep", lambda: _main(argv, _inject), (SweepError, ConfigError))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
