"""MuJoCo's open-loop solution of the seed's eq. 1 against an independent scipy solution.

The pressure is held piecewise constant over 10 ms (a zero-order hold, as a 100 Hz controller
would apply it); scipy integrates every hold interval separately with that constant pressure,
so the reference has no error from the discontinuities of P.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pm_mujoco.core import force_law
from pm_mujoco.core.params import SLIDER_RANGE_M, MuscleParams, PlantConfig
from pm_mujoco.sim.plant import Plant

HOLD_S = 0.01
DT = 1e-3
DURATION_S = 2.0
N_HOLDS = round(DURATION_S / HOLD_S)
SUB = round(HOLD_S / DT)


def profile(t: float) -> float:
    """185..215 kPa: the mass moves between 0 and 20 mm, never touching an end stop."""
    return 2.0e5 + 1.5e4 * math.sin(3 * t) + 0.8e4 * math.sin(11 * t)


def mujoco_run(integrator: str, viscous: float) -> np.ndarray:
    """x [m] after every 1 ms physics step (native path, no Coulomb friction)."""
    cfg = PlantConfig(coulomb_friction_n=0.0, viscous_friction_ns_per_m=viscous, integrator=integrator)
    plant = Plant(cfg, "native")
    xs = [plant.x_m]
    for k in range(N_HOLDS):
        plant.set_pressure(profile(k * HOLD_S))
        for _ in range(SUB):
            plant.step()
            xs.append(plant.x_m)
    assert plant.time_s == pytest.approx(DURATION_S, abs=1e-9)
    return np.array(xs)


def reference_run(viscous: float, mp: MuscleParams | None = None) -> np.ndarray:
    """Eq. 1 plus viscous friction, solved by DOP853 hold by hold; x at every 1 ms."""
    mp = mp or MuscleParams()
    y = np.array([0.0, 0.0])
    xs = [0.0]
    for k in range(N_HOLDS):
        p = profile(k * HOLD_S)

        def rhs(_t, s, p=p):
            f = force_law.muscle_force(mp, p, s[0], s[1])
            return [s[1], (f - mp.weight_n - viscous * s[1]) / mp.mass_kg]

        t0, t1 = k * HOLD_S, (k + 1) * HOLD_S
        t_eval = t0 + DT * np.arange(1, SUB + 1)
        t_eval[-1] = t1
        sol = solve_ivp(rhs, (t0, t1), y, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t_eval)
        assert sol.success
        xs.extend(sol.y[0])
        y = sol.y[:, -1]
    return np.array(xs)


@pytest.fixture(scope="module", params=[0.0, 5.0], ids=["no-friction", "viscous-5"])
def case(request):
    viscous = request.param
    return viscous, reference_run(viscous)


def test_reference_stays_inside_the_rig(case):
    _, ref = case
    lo, hi = SLIDER_RANGE_M
    assert lo + 0.005 < ref.min() and ref.max() < hi - 0.005  # no end-stop contact to model
    assert np.ptp(ref) > 0.015  # and a motion of ~20 mm to get right


def test_rk4_matches_exact_solution(case):
    viscous, ref = case
    err = float(np.max(np.abs(mujoco_run("RK4", viscous) - ref)))
    print(f"viscous {viscous}: RK4 1 ms max |x error| over 2 s = {err:.2e} m")
    # docs/model.md: "the error is 2e-9 m with RK4" (measured 2.0e-9 m, 1.7e-9 m with viscous 5)
    assert 1.5e-9 <= err < 2.5e-9


@pytest.mark.parametrize("integrator", ["Euler", "implicitfast"])
def test_first_order_integrators_are_much_worse(case, integrator):
    viscous, ref = case
    err = float(np.max(np.abs(mujoco_run(integrator, viscous) - ref)))
    rk4 = float(np.max(np.abs(mujoco_run("RK4", viscous) - ref)))
    print(f"viscous {viscous}: {integrator} 1 ms max |x error| over 2 s = {err:.2e} m")
    assert err > 1e-5
    assert err > 1000 * rk4
    if integrator == "Euler":  # docs/model.md: "3e-4 m with Euler" (measured 2.9e-4 m, 2.6e-4 m)
        assert 2.5e-4 <= err < 3.5e-4


def test_reference_is_sensitive_to_the_model():
    """Guard: a 1 % change of one coefficient moves the reference far more than the RK4 tolerance."""
    ref = reference_run(0.0)
    other = reference_run(0.0, MuscleParams().scaled(K1=1.01))
    assert float(np.max(np.abs(other - ref))) > 1e-5
