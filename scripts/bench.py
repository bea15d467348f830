"""Benchmark of the simulation paths: ``python scripts/bench.py [--n 1000] [--json out.json]``.

The same as ``pm-mujoco bench`` (see :mod:`pm_mujoco.sim.bench`).
"""

from __future__ import annotations

from pm_mujoco.sim.bench import main

if __name__ == "__main__":
    raise SystemExit(main())
