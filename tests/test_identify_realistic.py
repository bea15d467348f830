"""The three-element fit on excitation logs of the realistic physics (pm_mujoco.design.identify_physics).

A 10 s, 1 kHz excitation of set C on the chamber alone and on the realistic profile (chamber +
12 N force hysteresis). The chamber's dynamics are in the logged (transducer) pressure, so the
fit on the chamber-only log explains the motion about as well as on the seed's physics; the
hysteresis is not in the three-element model, and what it leaves unexplained shows as a held-out
residual several times larger. Measured (10 s logs): held-out 0.060 mm (chamber only), 0.220 mm
(realistic); scripts/identify_realistic.py gives the 30 s figures (0.073 and 0.158 mm).
"""

from __future__ import annotations

import pytest

from pm_mujoco.core.hysteresis import HysteresisParams
from pm_mujoco.core.params import PlantConfig
from pm_mujoco.design.identify_physics import PHYSICS_CASES, fit_on_physics

DURATION_S = 10.0
#: Held-out output-error residual [mm] the fit on the chamber-only log stays below (measured 0.060).
CHAMBER_HELD_OUT_MM = 0.10
#: ... and on the realistic log (measured 0.220).
REALISTIC_HELD_OUT_MM = 0.35
#: The realistic log's held-out residual over the chamber-only one at least (measured 3.7): the hysteresis.
HYSTERESIS_FACTOR = 2.0


@pytest.fixture(scope="module")
def fits():
    return {name: fit_on_physics(name, DURATION_S) for name in ("chamber", "realistic")}


def test_the_cases_name_profiles():
    assert set(PHYSICS_CASES.values()) >= {"seed", "chamber", "realistic"}


def test_chamber_only_log_is_explained(fits):
    r = fits["chamber"]
    assert r.validation_rms_mm < CHAMBER_HELD_OUT_MM, r.validation_rms_mm
    assert r.train_rms_mm < CHAMBER_HELD_OUT_MM, r.train_rms_mm
    assert abs(r.coulomb_n - 2.0) < 0.5, r.coulomb_n  # the plant's 2 N Coulomb friction
    truth = PlantConfig().muscle.coefficients()
    fitted = r.muscle.coefficients()
    for name in ("F0", "K0"):  # the static force law at low pressure, to 10 %
        assert abs(fitted[name] / truth[name] - 1.0) < 0.10, (name, fitted[name], truth[name])


def test_hysteresis_leaves_a_residual(fits):
    assert DURATION_S == 10.0  # docs/model.md: "On 10 s logs of set C"
    assert HysteresisParams().width_n == 12.0  # "what the 12 N hysteresis leaves unexplained"
    chamber, realistic = fits["chamber"].validation_rms_mm, fits["realistic"].validation_rms_mm
    print(f"identify held-out residual, 10 s logs: chamber only {chamber:.4f} mm, realistic {realistic:.4f} mm")
    assert realistic < REALISTIC_HELD_OUT_MM, realistic
    assert realistic > HYSTERESIS_FACTOR * chamber, (realistic, chamber)
