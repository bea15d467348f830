"""The three-element fit (pm_mujoco.design.identify) on excitation logs of the realistic physics profile.

A 30 s excitation of set C with the seed's physics, the chamber alone, the realistic profile
(chamber + 12 N hysteresis) and a 24 N hysteresis (:data:`pm_mujoco.design.identify_physics.PHYSICS_CASES`,
:func:`~pm_mujoco.design.identify_physics.fit_on_physics`, where the method is described).
The script prints the fit and its train and held-out output-error residuals, against set C's
true coefficients. Usage: ``python scripts/identify_realistic.py``.
"""

from __future__ import annotations

import sys

from pm_mujoco.core.params import PlantConfig
from pm_mujoco.design.identify_physics import PHYSICS_CASES, fit_on_physics


def main() -> int:
    truth = PlantConfig().muscle.coefficients()
    print(
        "set C (B0 fitted includes the 5 N*s/m viscous friction): " + " ".join(f"{k}={v:.4g}" for k, v in truth.items())
    )
    for name, physics in PHYSICS_CASES.items():
        r = fit_on_physics(physics, duration_s=30.0)
        coefficients = " ".join(f"{k}={v:.4g}" for k, v in r.muscle.coefficients().items())
        print(
            f"{name:40s} train {r.train_rms_mm:.4f} mm, held-out {r.validation_rms_mm:.4f} mm, "
            f"Coulomb {r.coulomb_n:.2f} N, {coefficients}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
