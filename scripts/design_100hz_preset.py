"""Re-derive the NDOBC ``100hz`` preset (controllers/presets.py) by pm_mujoco.tuning's procedure.

Usage: ``python scripts/design_100hz_preset.py`` (about 4 minutes on a 2-core machine; 14 minutes
before the batched procedure). Prints every evaluation, the chosen gains, the worst corner
radius, and the 64-corner sine rollouts.
``c1`` is held at 10: in continuous time it cancels out of the estimate's dynamics
(d(w_hat)/dt = c2/M (w - w_hat)); only the discretisation sees it.
"""

from __future__ import annotations

import sys

from controllers import NDOBC
from pm_mujoco.tuning import tune


def main() -> int:
    def factory(g):
        return NDOBC(dt_s=0.01, **g)

    # Start: the seed-like damping and stiffness scaled for 100 Hz (see docs/design.md, "Tuning procedure").
    start = {"K": 100.0, "Kp": 500.0, "c2": 60.0}
    result = tune(factory, start, fixed={"c1": 10.0}, max_evaluations=100, log=lambda s: print(s, flush=True))
    print("\n" + result.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
