"""Re-derive the PID gains (controllers/presets.py ``PID_GAINS``) by pm_mujoco.design.tuning's procedure.

The same procedure as the NDOBC preset: stable (spectral radius below the limit) on all 64
corners of the +-10 % coefficient box first, then the lowest worst-case sine RMS over C, C1,
C2, then verified by rollouts. The PID has the set-C gravity-holding pressure as a constant
offset and uses the measured velocity for its derivative. Usage:
``python scripts/tune_pid.py [DIR]``; it runs the code of
``pm-mujoco tune --controller pid-plain --model C --method search --out DIR`` (:func:`pm_mujoco.jobs.tune.run_tuning`
from the documented start ``kp = 1e6, ki = 1e8, kd = 2e4``). About 2.5 minutes on a 2-core machine.
"""

from __future__ import annotations

import sys

from pm_mujoco.cli import main as cli_main
from pm_mujoco.jobs.tune import run_tuning


def main(argv: list[str]) -> int:
    if argv:
        return cli_main(["tune", "--controller", "pid-plain", "--model", "C", "--out", argv[0], "--verbose"])
    result, _ = run_tuning("pid-plain", model_name="C", method="search", log=lambda s: print(s, flush=True))
    print("\n" + result.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
