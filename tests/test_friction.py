"""Coulomb friction on the slider: true stick below the level, ideal Coulomb sliding above it.

The MJCF uses ``solreffriction="0.002 1"``, ``solimpfriction`` d0 = 0.9999 and
``noslip_iterations="3"``; with MuJoCo's defaults a stuck mass creeps (1.8 mm/s after 0.1 s
under a 1.9 N net force) and sliding friction is far below the Coulomb level at low speed
(1.0 N at 20 mm/s, tests/test_readme_claims.py); see docs/design.md, "Friction".
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pm_mujoco.core import force_law
from pm_mujoco.core.params import MuscleParams, PlantConfig
from pm_mujoco.sim.plant import Plant

FC = 2.0  # Coulomb level [N], the default
MP = MuscleParams()
CFG = PlantConfig(coulomb_friction_n=FC, viscous_friction_ns_per_m=0.0)


def pressure_for_net_force(x_m: float, net_n: float) -> float:
    """Pressure at which the static muscle force minus the weight is ``net_n`` at ``x_m`` [Pa]."""
    return (MP.weight_n + net_n - MP.F0 + MP.K0 * x_m) / (MP.F1 - MP.K1 * x_m)


def coulomb_ode(pressure_pa: float, direction: float):
    """Ideal Coulomb ODE ``M*xdd = f_muscle(P, x, xd) - M*g - Fc*direction`` (while sliding)."""

    def rhs(_t, y):
        f = force_law.muscle_force(MP, pressure_pa, y[0], y[1])
        return [y[1], (f - MP.weight_n - FC * direction) / MP.mass_kg]

    return rhs


def solve(rhs, t_end: float, y0: list[float]):
    """Reference solution: DOP853 at rtol 1e-10."""
    sol = solve_ivp(rhs, (0.0, t_end), y0, method="DOP853", rtol=1e-10, atol=1e-13)
    assert sol.success
    return sol


def test_friction_settings_in_model():
    m = Plant(CFG).model
    assert tuple(m.dof_solref[0]) == (0.002, 1.0)
    assert m.dof_solimp[0, 0] == 0.9999
    assert m.opt.noslip_iterations == 3
    assert m.dof_frictionloss[0] == FC and m.dof_damping[0] == 0.0


@pytest.mark.parametrize("x0", [0.0, 0.015])
@pytest.mark.parametrize("net", [1.9, -1.9])
def test_below_coulomb_level_the_mass_stays_put(x0, net):
    p = pressure_for_net_force(x0, net)
    plant = Plant(CFG)
    plant.reset(x0_m=x0, pressure0_pa=p)
    assert force_law.muscle_force(MP, p, x0, 0.0) - MP.weight_n == pytest.approx(net, abs=1e-9)
    vmax = 0.0
    for _ in range(100):
        plant.step(10)
        vmax = max(vmax, abs(plant.xd_m_per_s))
    assert plant.time_s == pytest.approx(1.0, abs=1e-9)
    print(f"x0={x0 * 1e3:.0f} mm net={net:+.1f} N: creep max |v| = {vmax:.2e} m/s, |dx| = {abs(plant.x_m - x0):.2e} m")
    # docs/model.md: "a stuck mass stays put (creep < 1e-18 m/s)"; measured 2e-19..7e-19 m/s.
    assert vmax < 1e-18
    assert abs(plant.xd_m_per_s) < 1e-18
    assert abs(plant.x_m - x0) < 1e-15
    # Control: without friction the same net force moves the mass by far more than the threshold.
    free = Plant(CFG.replace(coulomb_friction_n=0.0))
    free.reset(x0_m=x0, pressure0_pa=p)
    free.step(1000)
    assert abs(free.x_m - x0) > 1e-4


def test_sliding_mass_decelerates_as_ideal_coulomb():
    x0, v0 = 0.015, 0.02
    p = MP.holding_pressure_pa(x0)  # net static force 0: only friction and muscle damping brake
    plant = Plant(CFG)
    plant.reset(x0_m=x0, xd0_m_per_s=v0, pressure0_pa=p)
    plant.step(5)
    sol = solve(coulomb_ode(p, +1.0), 0.005, [x0, v0])
    assert sol.y[1, -1] > 0.0  # still sliding up at 5 ms
    loss_mj = v0 - plant.xd_m_per_s
    loss_ode = v0 - sol.y[1, -1]
    rel = abs(loss_mj / loss_ode - 1.0)
    print(f"Coulomb deceleration: velocity loss MuJoCo {loss_mj:.6e}, ODE {loss_ode:.6e}, rel err {rel:.1e}")
    assert loss_ode > 0.01  # friction (2 N) dominates the loss, not the muscle damping (~0.5 N)
    # docs/model.md: "decelerates as ideal Coulomb friction predicts (3.6e-8 relative)".
    assert 3.55e-8 <= rel < 3.65e-8
    # Without the tuned solref the friction would be a soft damper: check it is not "just damping"
    # by comparing with the loss the muscle damping alone would give.
    no_fc = solve(coulomb_ode(p, 0.0), 0.005, [x0, v0])
    assert v0 - no_fc.y[1, -1] < 0.3 * loss_mj


@pytest.mark.parametrize("net", [3.0, -3.0])
def test_above_coulomb_level_the_mass_slides(net):
    x0 = 0.015
    p = pressure_for_net_force(x0, net)
    direction = float(np.sign(net))
    plant = Plant(CFG)
    plant.reset(x0_m=x0, pressure0_pa=p)
    expected = (abs(net) - FC) / MP.mass_kg * direction
    a0 = plant.data.qacc[0]  # reset() runs mj_forward: the acceleration at rest
    rel0 = abs(a0 / expected - 1.0)
    assert rel0 <= 0.01
    # Over the first step the muscle's damping and stiffness already act: compare with the ODE.
    plant.step()
    sol = solve(coulomb_ode(p, direction), 1e-3, [x0, 0.0])
    mean_a_mj = plant.xd_m_per_s / 1e-3
    mean_a_ode = sol.y[1, -1] / 1e-3
    print(
        f"net {net:+.0f} N: a0 = {a0:.6f} m/s^2 vs (net-Fc)/M = {expected:.6f}; "
        f"first-step mean a {mean_a_mj:.6f} vs ODE {mean_a_ode:.6f}"
    )
    assert mean_a_mj * direction > 0.0
    assert abs(mean_a_mj / mean_a_ode - 1.0) <= 0.01
    # It keeps sliding: after 20 ms it has moved by more than 0.1 mm in the direction of the force.
    plant.step(19)
    assert (plant.x_m - x0) * direction > 1e-4
