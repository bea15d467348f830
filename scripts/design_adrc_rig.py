"""Search ADRC gains for the rig profile that survive the seed's and the realistic physics.

``make_controller("adrc", preset="rig")`` used the ideal loop's ADRC gains, which
hits the safety stop on the rig (:data:`pm_mujoco.core.rig_profile.RIG`: position only, 10 um
encoder, 5 um noise, one-sample delay, 10 ms valve lag, equilibrium start) on both physics
profiles. This script evaluates a grid of ``(w_cl, k_eso, b0)``: each candidate runs on C, C1
and C2, on the sine and the step (10 s), on the rig, with the seed's physics and with the
realistic profile (:mod:`pm_mujoco.core.physics`). A candidate is admissible if no run hits a
safety stop; among those the lowest worst-case sine RMS over the six sine runs wins (ties: the
lower worst step RMS). The grid is fixed and the runs deterministic, so the result is
reproducible. Usage: ``python scripts/design_adrc_rig.py [--quick]`` (``--quick``: a 2 x 2 grid).
The grid: ``w_cl`` in 12-60 rad/s, ``k_eso`` 2-6, ``b0`` = 2.35506e-3 (m/s^2)/Pa, that of the ideal
loop's searched gains (``w_cl`` 71 rad/s) the rig preset was made from.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys

from controllers.adrc import ADRC
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.sim.batch import run_closed_loop_batch

SETS = ("C", "C1", "C2")
W_CL_RAD_S = (12.0, 16.0, 22.0, 30.0, 40.0, 50.0, 60.0)
K_ESO = (2.0, 3.0, 4.0, 6.0)
B0 = (2.35506e-3,)


def evaluate(gains: dict) -> tuple[bool, float, float]:
    """``(admissible, worst sine RMS [mm], worst step RMS [mm])`` of one gain set."""
    configs = [PlantConfig(muscle=muscle_set(s)) for s in SETS]
    worst = {"sine": 0.0, "step": 0.0}
    for physics in ("seed", "realistic"):
        for ref in (Sine(), Step()):
            result = run_closed_loop_batch(ADRC(dt_s=0.01, **gains), ref, configs, rig=RIG, physics=physics)
            if result.diverged.any():
                return False, math.inf, math.inf
            for i in range(len(SETS)):
                worst[ref.name] = max(worst[ref.name], result.metrics(i).rms_mm)
    return True, worst["sine"], worst["step"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 2 x 2 grid (a smoke test)")
    args = parser.parse_args(argv)
    grid = (
        itertools.product(W_CL_RAD_S[:2], K_ESO[:2], B0[:1]) if args.quick else itertools.product(W_CL_RAD_S, K_ESO, B0)
    )
    best = None
    for w_cl, k_eso, b0 in grid:
        gains = {"w_cl": w_cl, "k_eso": k_eso, "b0": b0}
        ok, sine, step = evaluate(gains)
        print(
            f"w_cl={w_cl:5.1f} k_eso={k_eso:3.1f} b0={b0:.4g}: "
            + (f"sine {sine:.3f} mm, step {step:.3f} mm" if ok else "safety stop"),
            flush=True,
        )
        if ok and (best is None or (sine, step) < best[0]):
            best = ((sine, step), gains)
    if best is None:
        print("no admissible candidate")
        return 1
    print(f"best: {best[1]} (worst sine RMS {best[0][0]:.3f} mm, worst step RMS {best[0][1]:.3f} mm)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
