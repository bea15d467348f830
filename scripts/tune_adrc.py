"""Derive the ADRC bandwidths (controllers/adrc.py ``ADRC_GAINS``) by pm_mujoco.design.tuning's procedure.

The same procedure as the NDOBC preset and the PID: stable (spectral radius below the limit,
first 0.95) on all 64 corners of the +-10 % coefficient box at 2, 15 and 30 mm, then the
lowest worst-case sine RMS over C, C1, C2, then rollouts with friction on all 64 corners
(sine and step). The tuned values are pyadrc's closed-loop bandwidth ``w_cl`` [rad/s], its
relative observer bandwidth ``k_eso`` and the assumed input gain ``b0`` [(m/s^2)/Pa].
The start comes from a coarse grid (w_cl 20/40/60, k_eso 2/4, b0 0.8e-3/1.6e-3/3e-3): the
best point whose worst corner radius was below 0.96. Usage: ``python scripts/tune_adrc.py``.
"""

from __future__ import annotations

import sys

from controllers import ADRC
from pm_mujoco.design.tuning import tune


def main() -> int:
    def factory(g):
        return ADRC(dt_s=0.01, **g)

    start = {"w_cl": 60.0, "k_eso": 4.0, "b0": 3.0e-3}
    # The 10 best candidates (default max_verifications) all sit where the loop has a period-2
    # limit cycle of +-0.06 mm on some corners under the step (b0 ~ 2.3e-3): verify further down the ranking.
    result = tune(factory, start, max_evaluations=60, max_verifications=60, log=lambda s: print(s, flush=True))
    print("\n" + result.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
