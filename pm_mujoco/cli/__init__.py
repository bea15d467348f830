"""The ``pm-mujoco`` command line.

Each subcommand lives in its own module of :mod:`pm_mujoco.cli.common` with two functions:
``add_parser(subparsers)`` registers its arguments and ``run(args) -> int`` executes it.
Bad arguments exit with code 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

__all__ = ["COMMANDS", "main"]

#: Subcommand modules under pm_mujoco.cli.common, in help order.
COMMANDS = (
    "rollout",
    "reproduce",
    "compare",
    "sweep",
    "tune",
    "margins",
    "identify",
    "excite",
    "bench",
    "render",
)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2)."""

    def error(self, message: str) -> None:  # pragma: no cover - exercised via main()
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every subcommand registered."""
    from pm_mujoco import __version__

    parser = _Parser(prog="pm-mujoco", description="Pneumatic-muscle control testbed on MuJoCo.")
    parser.add_argument("--version", action="version", version=f"pm-mujoco {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"pm_mujoco.cli.{name}").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pm-mujoco`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except ValueError as exc:  # bad input found past argparse: one line naming the flag, exit 2
        from pm_mujoco.cli.common import flag_message

        sys.stderr.write(f"pm-mujoco {args.command}: error: {flag_message(exc)}\n")
        return 2
    except OSError as exc:  # e.g. an --out folder that cannot be created: one line, exit 2
        sys.stderr.write(f"pm-mujoco {args.command}: error: cannot write output: {exc}\n")
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
