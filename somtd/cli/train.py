"""``somtd-train``: train a population of SOM (or table) TD(0) agents from a YAML config."""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import torch

from somtd.cli.args import OneLineParser, UsageError, add_run_flags, error_boundary
from somtd.config import (
    Config,
    apply_override,
    builtin_configs,
    config_from_dict,
    describe_config,
    dump_config,
    load_config,
    normalise_config_dict,
    read_yaml,
)
from somtd.population import build_population, solo_configs
from somtd.run.rundir import EXTENDABLE_KEYS, RunLock, atomic_write
from somtd.run.training import run_training


class CliError(UsageError):
    """Bad command-line input: reported as one ``somtd-train: error: ...`` line, exit 2."""


def build_parser() -> argparse.ArgumentParser:
    """The somtd-train parser."""
    p = OneLineParser(
        error_class=CliError,
        prog="somtd-train",
        description="Train SOM value-function agents (TD(0) with a model) from a YAML config.",
    )
    p.add_argument("--config", help="YAML config file, or the name of a built-in config (see --list-configs)")
    add_run_flags(p, "run", "config stem + timestamp")
    p.add_argument(
        "--resume",
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR from its checkpoint (with --set episodes=N: extend a finished run)",
    )
    p.add_argument(
        "--quiet", action="store_true", help="no progress or final table (the run directory line stays, on stdout)"
    )
    p.add_argument("--list-configs", action="store_true", help="list the built-in configs and exit")
    p.add_argument("--print-config", action="store_true", help="print the resolved config (YAML) and exit")
    return p


def _resolve(args: argparse.Namespace) -> tuple[Config, Path, bool]:
    if args.resume:
        run_dir = Path(args.resume)
        if not (run_dir / "config.yaml").is_file():
            raise CliError(f"--resume {run_dir}: no config.yaml there (not a run directory)")
        if args.config:
            raise CliError("--resume takes the run's own config.yaml; do not pass --config")
        data = normalise_config_dict(read_yaml(run_dir / "config.yaml"))
        before = config_from_dict(data)
        for assignment in args.overrides:
            key = assignment.split("=", 1)[0].strip()
            if key not in EXTENDABLE_KEYS or not hasattr(before, key):
                allowed = " or ".join(k for k in EXTENDABLE_KEYS if hasattr(before, k))
                raise CliError(f"--resume --set {key}: only the budget ({allowed}) may change when resuming")
            apply_override(data, assignment)
        cfg = config_from_dict(data)
        for key in EXTENDABLE_KEYS:
            old, new = getattr(before, key, None), getattr(cfg, key, None)
            if old is not None and new is not None and old != 0 and (new < old or new == 0):
                raise CliError(f"--resume --set {key}={new}: may only raise the budget ({key} was {old})")
        return cfg, run_dir, True
    if not args.config:
        raise CliError("the following arguments are required: --config (or --resume RUN_DIR)")
    cfg = load_config(args.config, args.overrides, max_memory=args.max_memory)
    name = args.run_name or f"{Path(str(args.config)).stem}_{time.strftime('%Y%m%d-%H%M%S')}"
    if not name or "/" in name or name in (".", ".."):
        raise CliError(f"--run-name {name!r}: must be a plain directory name")
    run_dir = Path(args.logdir) / name
    if run_dir.exists():
        raise CliError(f"run directory {run_dir} already exists (pick another --run-name, or --resume it)")
    return cfg, run_dir, False


def _print_table(summary: dict) -> None:
    agents = summary.get("agents", [])
    if not agents:
        return
    cols = ["agent", "seed", "episodes_to_optimal", "greedy_length", "return_last10", "collisions_last10"]
    cols = [c for c in cols if any(a.get(c) is not None for a in agents) or c in ("agent", "seed")]
    print("  ".join(f"{c:>19}" for c in cols))
    for a in agents:
        vals = []
        for c in cols:
            v = a.get(c)
            vals.append(f"{v:>19.3f}" if isinstance(v, float) else f"{'-' if v is None else v:>19}")
        print("  ".join(vals))


def main(argv: list[str] | None = None) -> int:
    """Entry point of somtd-train: 0 done, 2 bad input, 130 interrupted, 1 a bug.

    Every failure is one line on stderr (a bug's names the file holding its traceback).
    """
    where: list[Path | None] = [None]

    def body() -> int:
        args = build_parser().parse_args(argv)
        if args.threads is not None and args.threads < 1:
            raise CliError(f"--threads: must be >= 1, got {args.threads}")
        if args.device == "cuda" and not torch.cuda.is_available():
            raise CliError("--device cuda: CUDA is not available on this machine")
        if args.list_configs:
            for name, path in builtin_configs().items():
                print(f"{name:<24} {describe_config(path)}")
            return 0
        if args.print_config:
            if not args.config:
                raise CliError("--print-config needs --config")
            print(dump_config(load_config(args.config, args.overrides, max_memory=args.max_memory)), end="")
            return 0
        cfg, run_dir, resume = _resolve(args)
        threads = args.threads or (1 if args.device == "cpu" else torch.get_num_threads())
        torch.set_num_threads(threads)
        # claim (new run: mkdir, the atomic claim of the name) or lock (resume) before the pre-classification
        lock = RunLock.acquire(run_dir) if resume else RunLock.claim(run_dir)
        where[0] = run_dir
        try:
            if resume and args.overrides:  # an extended budget: the run's config says what it trains to now
                atomic_write(run_dir / "config.yaml", dump_config(cfg))
            try:
                pop = build_population(solo_configs(cfg), device=args.device)
            except BaseException:
                if not resume:  # nothing trained: leave nothing behind
                    shutil.rmtree(run_dir, ignore_errors=True)
                raise
            result = run_training(
                cfg,
                run_dir,
                device=args.device,
                threads=threads,
                resume=resume,
                progress=not args.quiet,
                pop=pop,
                lock=lock,
            )
        finally:
            lock.release()
        if result.interrupted:
            print(f"somtd-train: interrupted; resume with: somtd-train --resume {run_dir}", file=sys.stderr)
            return 130
        if not args.quiet:
            _print_table(result.summary)
        print(f"run directory: {run_dir}")  # even with --quiet: the one line a script needs
        return 0

    return error_boundary("somtd-train", body, (CliError,), lambda: where[0])


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
