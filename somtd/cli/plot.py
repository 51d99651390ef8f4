"""``somtd-plot``: learning curves of runs overlaid (``somtd.run.plot``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from somtd import viz
from somtd.cli.args import OneLineParser, one_line_errors
from somtd.run.plot import METRICS, PlotError, plot_runs


def build_parser() -> argparse.ArgumentParser:
    """The somtd-plot parser."""
    p = OneLineParser(
        error_class=PlotError,
        prog="somtd-plot",
        description="Overlay the learning curves of somtd runs (episodes.csv).",
    )
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--metric", choices=tuple(METRICS), default="return", help="what to plot (default return)")
    p.add_argument("--out", default=None, help="PNG to write (default plot_<metric>.png)")
    p.add_argument("--smooth", type=int, default=1, metavar="W", help="moving average over W episodes")
    p.add_argument(
        "--label",
        dest="labels",
        nargs="+",
        default=None,
        metavar="NAME",
        help="legend names, one per run in order (default the run directories' names)",
    )
    p.add_argument("--band", choices=("iqr", "minmax", "none"), default="iqr", help="spread over agents (default iqr)")
    p.add_argument("--title", default=None)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of somtd-plot: 0 on success, 2 on bad input (one line on stderr)."""

    def body() -> int:
        args = build_parser().parse_args(argv)
        out = Path(args.out or f"plot_{args.metric}.png")
        if out.suffix.lower() != ".png":
            raise PlotError(f"--out {out}: expected a .png file")
        fig = plot_runs(args.run_dirs, args.metric, args.labels, args.smooth, args.band, args.title)
        viz.save_png(fig, out)
        print(f"wrote {out}")
        return 0

    return one_line_errors("somtd-plot", body, (PlotError,))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
