"""Re-derive the PID gains (controllers/presets.py ``PID_GAINS``) by pm_mujoco.tuning's procedure.

The same procedure as the NDOBC preset: stable (spectral radius < 0.95) on all 64 corners of
the +-10 % coefficient box first, then the lowest worst-case sine RMS over C, C1, C2. The PID
has the set-C gravity-holding pressure as a constant offset and uses the measured velocity for
its derivative. Usage: ``python scripts/tune_pid.py`` (about 2.5 minutes on a 2-core machine).
"""

from __future__ import annotations

import sys

from controllers import PID
from pm_mujoco.tuning import tune


def main() -> int:
    def factory(g):
        return PID(dt_s=0.01, **g)

    # Start: a slow, stable PID (about 1/5 of the set-C-only tuning in docs/design.md, "Tuning procedure").
    start = {"kp": 1.0e6, "ki": 1.0e8, "kd": 2.0e4}
    result = tune(factory, start, max_evaluations=100, log=lambda s: print(s, flush=True))
    print("\n" + result.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
