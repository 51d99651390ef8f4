"""``somtd-export``: one agent's SOM value map as a numpy ``.npz`` (``somtd.run.export``)."""

from __future__ import annotations

import argparse
import sys

from somtd.cli.args import OneLineParser, add_allow_import_flag, one_line_errors
from somtd.run.agents import RunLoadError
from somtd.run.export import ExportError, export


def build_parser() -> argparse.ArgumentParser:
    """The somtd-export parser."""
    p = OneLineParser(
        error_class=ExportError,
        prog="somtd-export",
        description="Export one agent's SOM value map as a numpy .npz file.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--out", required=True, help="the .npz file to write")
    p.add_argument("--agent", type=int, default=0, help="which agent of the run (default 0)")
    add_allow_import_flag(p)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of somtd-export: 0 on success, 2 on bad input (one line on stderr)."""

    def body() -> int:
        args = build_parser().parse_args(argv)
        path = export(args.run_dir, args.out, args.agent, allow_import=args.allow_import)
        print(f"wrote {path}")
        return 0

    return one_line_errors("somtd-export", body, (ExportError, RunLoadError))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
