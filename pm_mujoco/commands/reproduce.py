"""``pm-mujoco reproduce``: the seed's Section 5, headless (see :mod:`pm_mujoco.reproduce`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``reproduce`` and its options."""
    parser = subparsers.add_parser(
        "reproduce",
        help="run every seed scenario and write figures, metrics tables and REPORT.md",
        description=(
            "Run NDOBC (with/without observer) and PID against plants C, C1, C2 on the seed's step and "
            "sine, plus the seed's gains at 100 Hz and 1 kHz; write Figures 2-10 and extras, a metrics "
            "table (Markdown, CSV, JSON) and REPORT.md into --out. Progress goes to stderr, the report's "
            "path to stdout."
        ),
    )
    parser.add_argument(
        "--out", type=Path, default=Path("results"), metavar="DIR", help="output folder (default: results)"
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=10.0,
        metavar="S",
        help="simulated time of every run [s], >= 1.1 (default: 10)",
    )
    parser.add_argument(
        "--formats",
        default="png,svg",
        metavar="LIST",
        help="figure formats, comma-separated, of png, svg, pdf (default: png,svg)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.set_defaults(run=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the job; print the report's path. Bad values raise ValueError (exit 2 in the CLI)."""
    from pm_mujoco.reproduce import reproduce

    summary = reproduce(args.out, args.duration, formats=args.formats, quiet=args.quiet)
    sys.stdout.write(f"{summary.report}\n")
    return 0
