"""Subcommands of the ``pm-mujoco`` CLI, one module each (see :mod:`pm_mujoco.cli`)."""
