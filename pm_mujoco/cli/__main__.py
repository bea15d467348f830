"""``python -m pm_mujoco.cli``: the ``pm-mujoco`` command line."""

from pm_mujoco.cli import main

raise SystemExit(main())
