"""Re-derive the NDOBC ``100hz`` preset (controllers/presets.py) by pm_mujoco.design.tuning's procedure.

Usage: ``python scripts/design_100hz_preset.py [DIR]``. It runs the code of
``pm-mujoco tune --controller ndobc --model C --method search --out DIR`` (:func:`pm_mujoco.jobs.tune.run_tuning`
from the documented start ``K = 100, Kp = 500, c2 = 60``, ``c1`` held at 10: in continuous time
it cancels out of the estimate's dynamics, d(w_hat)/dt = c2/M (w - w_hat); only the
discretisation sees it). Prints every evaluation, the chosen gains, the worst corner radius
and the 64-corner rollouts; with ``DIR`` it is resumable and writes ``DIR/gains.json`` and
``DIR/report.md`` as the command does. About 4 minutes on a 2-core machine.
"""

from __future__ import annotations

import sys

from pm_mujoco.cli import main as cli_main
from pm_mujoco.jobs.tune import run_tuning


def main(argv: list[str]) -> int:
    if argv:
        return cli_main(["tune", "--controller", "ndobc", "--model", "C", "--out", argv[0], "--verbose"])
    result, _ = run_tuning("ndobc", model_name="C", method="search", log=lambda s: print(s, flush=True))
    print("\n" + result.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
