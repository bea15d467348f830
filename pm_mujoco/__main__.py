"""``python -m pm_mujoco``: the ``pm-mujoco`` command line (:func:`pm_mujoco.cli.main`)."""

from __future__ import annotations

from pm_mujoco.cli import main

__all__: list[str] = []

if __name__ == "__main__":
    raise SystemExit(main())
