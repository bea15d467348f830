"""The rig NDOBC with and without the estimator's stiffness term: C/C1/C2 and the 64 corners.

Each row is one controller: the ``rig`` NDOBC behind the rig estimator with friction in its model
(``make_controller("ndobc", preset="rig", friction=True)``'s gains), the stiffness term of
:mod:`controllers.estimator` off or at the rates given (the shipped preset has 1e4), optionally
with ``Kp`` and ``K`` scaled. Columns: the rig sine RMS [mm] on C, C1, C2 (the cost's plants, with
the plant's friction), then :func:`pm_mujoco.design.tuning.verify_corners` (the tuning procedure's
own verification: the 64 corners of +-10 %, sine and 15 mm step, on the rig with plant friction):
the worst and median RMS of each reference, the safety stops, and whether it passes (no stop and
the spread rule). Usage::

    python scripts/rig_stiffness_term.py [--rates 1e4 ...] [--gain-scale 1.0] [--seed 0]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from controllers.estimated import Estimated
from controllers.presets import RIG_PRESETS, make_controller
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import Sine
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.design.tuning import cost_plants, verify_corners
from pm_mujoco.sim.batch import run_closed_loop_batch


def rig_ndobc(stiffness_rate: float = 0.0, gain_scale: float = 1.0, rig=RIG) -> Estimated:
    """The rig NDOBC preset with friction in its model and the stiffness term at ``stiffness_rate``."""
    gains = {key: RIG_PRESETS["ndobc"][key] * gain_scale for key in ("Kp", "K")}
    return make_controller(
        "ndobc", preset="rig", rig=rig, friction=True, gains={**gains, "stiffness_rate": stiffness_rate}
    )


def row(stiffness_rate: float, gain_scale: float, rig=RIG) -> str:
    """One Markdown table row (see the module docstring)."""
    plants = [PlantConfig(muscle=p) for p in cost_plants(muscle_set("C"))]
    res = run_closed_loop_batch(rig_ndobc(stiffness_rate, gain_scale, rig), Sine(), plants, rig=rig, duration_s=10.0)
    ccc = ["stop" if res.diverged[i] else f"{res.metrics(i).rms_mm:.4f}" for i in range(len(plants))]
    passed, _verdict, runs = verify_corners(
        lambda: rig_ndobc(stiffness_rate, gain_scale, rig), stop_at_divergence=False, rig=rig
    )
    cells = []
    for name in ("sine", "step"):
        mine = [r for r in runs if r[0] == name]
        finite = [r[3] for r in mine if not r[2] and math.isfinite(r[3])]
        stops = sum(1 for r in mine if r[2])
        cells += [f"{max(finite):.3f}", f"{float(np.median(finite)):.3f}", str(stops)]
    rate = "off" if stiffness_rate == 0.0 else f"{stiffness_rate:g}"
    return f"| {rate} | {gain_scale:g} | {' | '.join(ccc)} | {' | '.join(cells)} | {'yes' if passed else 'no'} |"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[1e4], help="stiffness rates [1/(m^2*s)]")
    parser.add_argument("--gain-scale", type=float, default=1.0, help="factor on the preset's Kp and K")
    parser.add_argument("--seed", type=int, default=0, help="the rig's position-noise seed")
    args = parser.parse_args(argv)
    rig = RIG.replace(sensor_seed=args.seed)
    print(
        "| stiffness rate [1/(m^2*s)] | Kp, K x | C | C1 | C2 | sine worst | sine median | sine stops "
        "| step worst | step median | step stops | verification |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    print(row(0.0, 1.0, rig), flush=True)
    for rate in args.rates:
        print(row(rate, args.gain_scale, rig), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
