"""Derive the ``rig`` presets (controllers/presets.py, ``RIG_PRESETS``) by pm_mujoco.design.tuning's procedure.

Usage: ``python scripts/design_rig_presets.py [--robust] [ndobc|pid]`` (both by default). Every step of the
procedure runs on the rig profile (:data:`pm_mujoco.core.rig_profile.RIG`): the sampled-data radius includes
the sensor's delay and differencing, the valve and the estimator; the cost and the 64-corner
verification are rollouts on the rig. The tuned values are the inner law's gains, the
estimator's two bandwidths and the share of the valve-lag lead; the soft start (0.5 s; the search ran with 0.3 s) is
fixed. The radius limits start at 1.0 (stable on every corner, no margin): no design of this
family reached 0.95 on all 64 corners with the rig's delay and lag (see docs/design.md,
"The rig"). Afterwards the result is also rolled out on the 64 corners with a 15 ms valve lag
and 4 N Coulomb friction, the issue's robustness check.

That procedure finds no passing candidate on the rig (docs/decisions.md, section 18). ``--robust``
runs the search the shipped ``rig`` presets come from instead: Nelder-Mead on the log-gains
minimising the worst sine RMS over the 64 corners on the rig (6 s runs, metrics over
t >= 1 s), any safety stop on a corner (sine or step) penalised out, from ``ROBUST_STARTS``
(the radius-limited candidates closest to stable). The shipped gains are the best of such a
run stopped after about 50 evaluations per controller (it takes about 10 s per evaluation on 2
cores, with a 0.3 s soft start). Then, by hand: NDOBC's estimator bandwidth x1.1 brought its
sine RMS on C1 from 0.152 to 0.1475 mm but put the hardest corner into the lower end stop during
the start; a 0.5 s soft start removed that, with every corner free of safety stops again (rig
and 15 ms / 4 N), which is what was shipped. The PID keeps 0.3 s (with 0.5 s three of its
corners reach the lower end stop).

The rig NDOBC's preset with friction in the controller's model (``RIG_FRICTION_PRESETS``) and the
rig PID's preset are not searched: ``pm-mujoco tune --controller ndobc --rig --friction-comp`` and
``pm-mujoco tune --controller pid --rig`` design them, to the bit. The PID's search here is kept
for comparison.
"""

from __future__ import annotations

import sys

from controllers import make_controller
from pm_mujoco.core.params import PlantConfig
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.design.tuning import corner_rollouts, tune

#: Radius limits of the rig procedure (see the module docstring).
RIG_RADIUS_LIMITS = (1.0, 0.98, 0.96)

STARTS = {
    "ndobc": {
        "Kp": 1000.0,
        "K": 150.0,
        "bandwidth_rad_s": 250.0,
        "disturbance_bandwidth_rad_s": 100.0,
        "valve_compensation": 0.5,
    },
    "pid": {
        "kp": 5.0e5,
        "ki": 1.0e7,
        "kd": 2.0e4,
        "bandwidth_rad_s": 220.0,
        "disturbance_bandwidth_rad_s": 220.0,
        "valve_compensation": 0.5,
    },
}


def design(kind: str) -> None:
    def factory(gains):
        return make_controller(kind, preset="rig", gains=gains, rig=RIG)

    result = tune(
        factory,
        STARTS[kind],
        fixed={"start_blend_s": 0.5},
        max_evaluations=80,
        radius_limits=RIG_RADIUS_LIMITS,
        rig=RIG,
        log=lambda s: print(s, flush=True),
    )
    print("\n" + result.summary(), flush=True)
    harsh = RIG.replace(valve_time_constant_s=0.015)
    runs = corner_rollouts(
        lambda: make_controller(kind, preset="rig", gains=result.gains, rig=RIG),
        references=(Sine(), Step()),
        rig=harsh,
        config=PlantConfig(coulomb_friction_n=4.0),
    )
    failed = [f"{name} on {label}" for name, label, diverged, _ in runs if diverged]
    worst = max(r[3] for r in runs if not r[2]) if len(failed) < len(runs) else float("nan")
    print(
        f"15 ms valve lag + 4 N Coulomb on the 64 corners: {len(failed)} safety stops {failed[:3]}; "
        f"worst RMS {worst:.4f} mm",
        flush=True,
    )


ROBUST_STARTS = {
    "ndobc": {
        "Kp": 1504.0,
        "K": 185.9,
        "bandwidth_rad_s": 138.2,
        "disturbance_bandwidth_rad_s": 113.3,
        "valve_compensation": 0.4969,
    },
    "pid": {
        "kp": 7.501e5,
        "ki": 2.227e7,
        "kd": 1.357e4,
        "bandwidth_rad_s": 277.5,
        "disturbance_bandwidth_rad_s": 237.1,
        "valve_compensation": 0.5112,
    },
}


def robust(kind: str, max_evaluations: int = 70) -> None:
    import math

    import numpy as np
    from scipy.optimize import minimize

    names = list(ROBUST_STARTS[kind])
    best = [math.inf, None]

    def cost(z):
        gains = {**dict(zip(names, np.exp(z), strict=True)), "start_blend_s": 0.3}
        try:
            make = lambda: make_controller(kind, preset="rig", gains=gains, rig=RIG)  # noqa: E731
            runs = corner_rollouts(make, duration_s=6.0, references=(Sine(), Step()), rig=RIG)
        except ValueError:
            return 1e4
        failed = sum(r[2] for r in runs)
        if failed:
            return 1e3 + failed
        worst = max(r[3] for r in runs if r[0] == "sine")
        if worst < best[0]:
            best[:] = [worst, gains]
            print(f"worst corner sine RMS {worst:.4f} mm: {gains}", flush=True)
        return worst

    start = np.log([ROBUST_STARTS[kind][n] for n in names])
    minimize(cost, start, method="Nelder-Mead", options={"maxfev": max_evaluations, "xatol": 0.01, "fatol": 1e-4})
    print(f"best: {best}", flush=True)


def main(argv: list[str]) -> int:
    run = robust if "--robust" in argv else design
    for kind in [a for a in argv if a != "--robust"] or ["ndobc", "pid"]:
        run(kind)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
