"""Subcommands of the ``pm-mujoco`` CLI, one module each (see :mod:`pm_mujoco.cli`)."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_muscle_arguments", "muscle_arg", "prepare_out"]


def muscle_arg(text: str):
    """argparse type of ``--plant``/``--model``: ``C``, ``C1``, ``C2`` or a muscle JSON file.

    Returns a :class:`pm_mujoco.core.muscle_files.MuscleSpec`; a bad value is one argparse error
    line (exit 2) naming the flag and, for a file, the key.
    """
    from pm_mujoco.core.muscle_files import resolve_muscle

    try:
        return resolve_muscle(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_muscle_arguments(parser: argparse.ArgumentParser, *, plant: bool = True, model: bool = True) -> None:
    """Add ``--plant`` (the simulated muscle) and ``--model`` (the controller's), both default C."""
    if plant:
        parser.add_argument(
            "--plant",
            type=muscle_arg,
            default="C",
            metavar="{C,C1,C2,FILE.json}",
            help="plant muscle: a seed set or a muscle JSON file (default C)",
        )
    if model:
        parser.add_argument(
            "--model",
            type=muscle_arg,
            default="C",
            metavar="{C,C1,C2,FILE.json}",
            help="the controller's model of the muscle: a seed set or a muscle JSON file (default C)",
        )


def prepare_out(out: Path, flag: str = "--out") -> Path:
    """Create the output folder up front, so a bad path fails before any work is done.

    Raises
    ------
    ValueError
        One line naming ``flag`` and the path when the folder cannot be created or written.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".pm-mujoco-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"{flag} {str(out)!r}: cannot create or write the directory ({exc.strerror or exc})") from None
    return out
