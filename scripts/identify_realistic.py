"""The three-element fit (pm_mujoco.design.identify) on excitation logs of the realistic physics profile.

The excitation of :mod:`pm_mujoco.design.excite` (30 s, 1 kHz, seed 0, 5 um noise, 10 um
encoder, 500 Pa pressure noise, equilibrium start) is played on set C with the seed's physics,
the chamber alone, the realistic profile (chamber + 12 N hysteresis) and a 24 N hysteresis. On
the realistic profile the command is the regulator's set point; the log holds what a pressure
transducer at the muscle reads: the chamber pressure over each 1 ms sample
(:func:`pm_mujoco.design.excite.run_excitation` with ``physics``; with one physics step per
sample it is the pressure that acted over it, so ``identify(pressure="hold")`` takes it as it
acted). The script prints the fit and its train and held-out output-error residuals, against
set C's true coefficients. Usage: ``python scripts/identify_realistic.py``.
"""

from __future__ import annotations

import sys

from pm_mujoco.core.hysteresis import HysteresisParams
from pm_mujoco.core.params import PlantConfig
from pm_mujoco.core.physics import RealisticPhysics
from pm_mujoco.design.excite import run_excitation
from pm_mujoco.design.identify import identify


def excitation_log(physics):
    """The 30 s, 1 kHz excitation log of set C on the physics profile ``physics``."""
    return run_excitation(PlantConfig(), duration_s=30.0, physics=physics).log


def main() -> int:
    truth = PlantConfig().muscle.coefficients()
    print(
        "set C (B0 fitted includes the 5 N*s/m viscous friction): " + " ".join(f"{k}={v:.4g}" for k, v in truth.items())
    )
    cases = {
        "seed": "seed",
        "chamber only": RealisticPhysics(hysteresis=None),
        "realistic (chamber + 12 N hysteresis)": "realistic",
        "chamber + 24 N hysteresis": RealisticPhysics(hysteresis=HysteresisParams(width_n=24.0)),
    }
    for name, physics in cases.items():
        r = identify(excitation_log(physics), pressure="hold")
        coefficients = " ".join(f"{k}={v:.4g}" for k, v in r.muscle.coefficients().items())
        print(
            f"{name:40s} train {r.train_rms_mm:.4f} mm, held-out {r.validation_rms_mm:.4f} mm, "
            f"Coulomb {r.coulomb_n:.2f} N, {coefficients}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
