"""``somtd-eval``: the greedy policy of a trained run on fresh seeds (``somtd.run.evaluate``).

somtd-eval RUN_DIR [--episodes N] [--render png|gif|mp4|none] [--out PATH] [--set K=V ...] [--seed S]
"""

from __future__ import annotations

import argparse
import sys

import torch

from somtd.cli.args import OneLineParser, add_allow_import_flag, add_set_flag, one_line_errors
from somtd.run.agents import RunLoadError
from somtd.run.evaluate import EVAL_SEED_OFFSET, EvalError, evaluate, format_table, setting


def build_parser() -> argparse.ArgumentParser:
    """The somtd-eval parser."""
    p = OneLineParser(
        error_class=EvalError, prog="somtd-eval", description="Evaluate the greedy policy of a trained somtd run."
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="run directory (config.yaml + checkpoint.pt)")
    p.add_argument(
        "--episodes",
        type=int,
        default=1,
        help="greedy episodes per agent, one per env (default 1); on a deterministic env (the gridworld: fixed start, "
        "greedy ties to the lowest action) they are all the same episode",
    )
    p.add_argument(
        "--render",
        choices=("png", "gif", "mp4", "none"),
        default="png",
        help="what to write of each agent's first episode (default png)",
    )
    p.add_argument(
        "--out",
        help="output file (default RUN_DIR/eval/<overrides>_seed<S>/eval.<ext>; one per agent with several agents)",
    )
    add_set_flag(p, "evaluate on another setting, e.g. --set env.map=open17 (repeatable)")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help=f"env seed of agent 0 (agent k: S + k; default the run's seed + {EVAL_SEED_OFFSET})",
    )
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    add_allow_import_flag(p)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of somtd-eval: 0 on success, 2 on bad input (one line on stderr)."""

    def body() -> int:
        args = build_parser().parse_args(argv)
        if args.device == "cuda" and not torch.cuda.is_available():
            raise EvalError("--device cuda: CUDA is not available on this machine")
        result = evaluate(
            args.run_dir,
            args.episodes,
            args.overrides,
            args.seed,
            args.render,
            args.out,
            args.device,
            allow_import=args.allow_import,
        )
        cfg = result.run.config
        where = setting(cfg).partition(" ")[2]  # "paper17", "office", "" (the map or arena name)
        print(f"{result.run.run_dir}: greedy policy on {cfg.env.name} {where}".rstrip())
        print(format_table(result.table()))
        if args.episodes > 1 and result.run.pop.env.deterministic:
            n = args.episodes
            print(f"note: {cfg.env.name} is deterministic: the {n} greedy episodes of an agent are identical")
        if all(not r.terminated for recs in result.records for r in recs) and cfg.env.name == "khepera":
            print("note: khepera episodes end by truncation at env.max_steps (no terminal state): truncated is normal")
        for p in result.outputs:
            print(f"wrote {p}")
        return 0

    return one_line_errors("somtd-eval", body, (EvalError, RunLoadError))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
