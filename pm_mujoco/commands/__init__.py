"""Subcommands of the ``pm-mujoco`` CLI, one module each (see :mod:`pm_mujoco.cli`)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["prepare_out"]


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
