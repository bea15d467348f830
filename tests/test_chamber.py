"""The chamber model (pm_mujoco.core.chamber): ISO 6358 flow, volume, energy equation, regulator.

The step-time reference is an independent one-variable quadrature of the ISO 6358 flow at
constant volume, written here from the formula (not from the module).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

from pm_mujoco.core import chamber
from pm_mujoco.core.chamber import ChamberParams

DT_S = 1.0e-3  # the physics step
RHO0 = 1.185  # kg/m^3, ISO 6358 reference density
T0 = 293.15  # K, ISO 6358 reference temperature
FRACTION = 1.0 - math.exp(-1.0)  # the "63 %" of a step


def reference_mass_flow(p_up: float, p_down: float, c: float, b: float) -> float:
    """ISO 6358 mass flow [kg/s] at the reference temperature, from the textbook formula."""
    r = p_down / p_up
    phi = 1.0 if r <= b else math.sqrt(1.0 - ((r - b) / (1.0 - b)) ** 2)
    return c * RHO0 * p_up * phi


def quadrature_step_time(params: ChamberParams, x_m: float, filling: bool) -> float:
    """63 % time [s] of a full-open fill (vent) at constant volume: integral of V/(n*R*T*m_dot(p)) dp."""
    v = chamber_volume_reference(params, x_m)
    nrt = params.polytropic_index * params.gas_constant_j_per_kg_k * params.temperature_k
    ps, pa, b = params.supply_pa, params.atmosphere_pa, params.critical_ratio
    if filling:
        c = params.supply_conductance_m3_per_s_pa
        target = pa + FRACTION * (ps - pa)
        choke_end = b * ps  # choked while p/ps <= b
        pieces = [(pa, min(choke_end, target)), (min(choke_end, target), target)]

        def dt_dp(p):
            return v / (nrt * reference_mass_flow(ps, p, c, b))
    else:
        c = params.exhaust_conductance_m3_per_s_pa
        target = ps - FRACTION * (ps - pa)
        choke_end = pa / b  # choked while pa/p <= b
        pieces = [(max(choke_end, target), ps), (target, max(choke_end, target))]

        def dt_dp(p):
            return v / (nrt * reference_mass_flow(p, pa, c, b))

    return sum(quad(dt_dp, lo, hi, epsabs=0.0, epsrel=1e-12, limit=200)[0] for lo, hi in pieces if hi > lo)


def chamber_volume_reference(params: ChamberParams, x_m: float) -> float:
    """McKibben volume from Chou and Hannaford's formula plus the dead volume [m^3]."""
    length = params.rest_length_m - x_m
    return params.dead_volume_m3 + length * (params.thread_length_m**2 - length**2) / (4 * math.pi * params.turns**2)


def integrated_step_time(params: ChamberParams, x_m: float, filling: bool, dt_s: float = DT_S) -> float:
    """63 % time [s] of a full-open fill (vent) with the module's RK4 step, crossing interpolated linearly."""
    ps, pa = params.supply_pa, params.atmosphere_pa
    p = pa if filling else ps
    target = pa + FRACTION * (ps - pa) if filling else ps - FRACTION * (ps - pa)
    opening = 1.0 if filling else -1.0
    t = 0.0
    for _ in range(100000):
        p_next = chamber.step_pressure(params, p, opening, x_m, 0.0, dt_s)
        if (p_next - target) * (p - target) <= 0.0:
            return t + dt_s * (target - p) / (p_next - p)
        p, t = p_next, t + dt_s
    raise AssertionError("the step never reached 63 %")


# -- step times ---------------------------------------------------------------------------


@pytest.mark.parametrize("x_m", [0.002, 0.015, 0.030])
@pytest.mark.parametrize("filling", [True, False], ids=["fill", "vent"])
def test_step_time_matches_quadrature_at_constant_contraction(x_m, filling):
    params = ChamberParams()
    reference = quadrature_step_time(params, x_m, filling)
    measured = integrated_step_time(params, x_m, filling)
    assert abs(measured - reference) <= 0.02 * reference, (measured, reference)
    # The reference is a real number of the right size: tens of milliseconds at ~100 mL.
    assert 0.03 < reference < 0.1


def test_step_times_at_100_ml_match_the_iso6358_estimate():
    """V = 100 mL exactly (all dead volume), C = 1e-8, b = 0.3, n = 1.2: about 47 ms to fill, 65 ms to vent."""
    muscle_only = ChamberParams(dead_volume_m3=0.0)
    params = ChamberParams(dead_volume_m3=1.0e-4 - chamber.volume_m3(muscle_only, 0.0))
    assert chamber.volume_m3(params, 0.0) == pytest.approx(1.0e-4, rel=1e-12)
    fill = integrated_step_time(params, 0.0, True)
    vent = integrated_step_time(params, 0.0, False)
    assert fill == pytest.approx(quadrature_step_time(params, 0.0, True), rel=0.02)
    assert vent == pytest.approx(quadrature_step_time(params, 0.0, False), rel=0.02)
    assert 0.045 < fill < 0.049
    assert 0.063 < vent < 0.067
    assert vent > fill  # venting is slower than filling


def test_step_time_scales_with_volume_and_conductance():
    """At constant volume t ~ V/C exactly (the flow is linear in C, the pressure equation in 1/V)."""
    base = ChamberParams()
    slow = dataclasses.replace(base, supply_conductance_m3_per_s_pa=0.5e-8, exhaust_conductance_m3_per_s_pa=0.5e-8)
    for filling in (True, False):
        ratio = quadrature_step_time(slow, 0.015, filling) / quadrature_step_time(base, 0.015, filling)
        assert ratio == pytest.approx(2.0, rel=1e-9)
    assert quadrature_step_time(base, 0.030, True) > quadrature_step_time(base, 0.002, True)


# -- flow law -----------------------------------------------------------------------------


def test_flow_function_branches_and_continuity():
    b = 0.3
    assert chamber.flow_function(0.0, b) == 1.0
    assert chamber.flow_function(b, b) == 1.0
    assert chamber.flow_function(1.0, b) == 0.0
    assert chamber.flow_function(0.65, b) == pytest.approx(math.sqrt(1 - (0.35 / 0.7) ** 2), rel=1e-15)
    # The laminar continuation joins the ISO branch at laminar_ratio and is linear to 0 at 1.
    lam = 0.999
    at = chamber.flow_function(lam, b, lam)
    assert at == chamber.flow_function(lam, b)
    assert chamber.flow_function(0.9995, b, lam) == pytest.approx(0.5 * at, rel=1e-9)
    assert chamber.flow_function(1.0, b, lam) == 0.0
    # Below laminar_ratio the two are the same function.
    r = np.linspace(0.0, lam, 101)
    assert np.array_equal(chamber.flow_function(r, b, lam), chamber.flow_function(r, b))


def test_choked_flow_does_not_depend_on_downstream():
    m1 = chamber.iso6358_mass_flow(7e5, 1e5, 1e-8, 0.3)
    m2 = chamber.iso6358_mass_flow(7e5, 2.1e5, 1e-8, 0.3)
    assert m1 == m2 == pytest.approx(1e-8 * RHO0 * 7e5, rel=1e-15)
    assert chamber.iso6358_mass_flow(7e5, 3e5, 1e-8, 0.3) < m1


def test_flow_is_signed_and_reverses():
    params = ChamberParams()
    ps, pa = params.supply_pa, params.atmosphere_pa
    assert chamber.valve_mass_flow(params, 1.0, 3e5) > 0.0  # filling
    assert chamber.valve_mass_flow(params, -1.0, 3e5) < 0.0  # venting
    assert chamber.valve_mass_flow(params, 0.0, 3e5) == 0.0  # closed
    assert chamber.valve_mass_flow(params, 1.0, ps + 1e4) < 0.0  # above supply: back to the supply
    assert chamber.valve_mass_flow(params, -1.0, pa - 1e3) > 0.0  # below atmosphere: air comes in
    # Half open is half the conductance.
    assert chamber.valve_mass_flow(params, 0.5, 3e5) == pytest.approx(0.5 * chamber.valve_mass_flow(params, 1.0, 3e5))


def test_volume_slope_is_the_derivative_of_the_volume():
    params = ChamberParams()
    for x in (-0.01, 0.0, 0.015, 0.03):
        h = 1e-6
        numeric = (chamber.volume_m3(params, x + h) - chamber.volume_m3(params, x - h)) / (2 * h)
        assert chamber.volume_slope_m3_per_m(params, x) == pytest.approx(numeric, rel=1e-7)
    # The default geometry: about 100 mL at rest; its ideal force per pressure at rest is set C's F1.
    assert chamber.volume_m3(params, 0.0) == pytest.approx(1.0e-4, rel=0.002)
    assert chamber.volume_slope_m3_per_m(params, 0.0) == pytest.approx(7.1975e-4, rel=0.01)
    assert chamber.volume_m3(params, 0.03) > chamber.volume_m3(params, 0.015) > chamber.volume_m3(params, 0.002)


# -- bounds and conservation ----------------------------------------------------------------


def test_pressure_stays_between_atmosphere_and_supply():
    """Full-open fills and vents held long, random openings and out-of-range commands, muscle held."""
    params = ChamberParams()
    ps, pa = params.supply_pa, params.atmosphere_pa
    rng = np.random.default_rng(5)
    p, integral = pa, 0.0
    lowest, highest = p, p
    for x in (-0.01, 0.002, 0.015, 0.03, 0.05):
        for opening in (1.0, -1.0, *rng.uniform(-1, 1, 8)):
            for _ in range(200):
                p = chamber.step_pressure(params, p, opening, x, 0.0, DT_S)
                lowest, highest = min(lowest, p), max(highest, p)
        for command in (7e5, -1e5, 6e5, 0.0, *rng.uniform(0, 6e5, 4)):
            for _ in range(200):
                p, integral, _ = chamber.regulated_step(params, command, p, integral, x, 0.0, DT_S)
                lowest, highest = min(lowest, p), max(highest, p)
    assert highest <= ps
    assert lowest >= pa
    # The end pressures are reached (it is not a bound that holds because nothing moves).
    assert highest > ps - 1.0
    assert lowest < pa + 1.0


def _rk4_with_mass(params, p, opening, x, xd, dt):
    """RK4 of (p, mass through the valve) with the module's right-hand sides."""

    def rhs(pp, xx):
        return (
            chamber.pressure_rate_pa_per_s(params, pp, opening, xx, xd),
            chamber.valve_mass_flow(params, opening, pp),
        )

    k1p, k1m = rhs(p, x)
    k2p, k2m = rhs(p + 0.5 * dt * k1p, x + 0.5 * dt * xd)
    k3p, k3m = rhs(p + 0.5 * dt * k2p, x + 0.5 * dt * xd)
    k4p, k4m = rhs(p + dt * k3p, x + dt * xd)
    return p + dt / 6 * (k1p + 2 * k2p + 2 * k3p + k4p), dt / 6 * (k1m + 2 * k2m + 2 * k3m + k4m)


@pytest.mark.parametrize("moving", [False, True], ids=["held", "moving"])
def test_mass_is_conserved_through_the_valve(moving):
    """Isothermal (n = 1): the mass through the valve equals the change of p*V/(R*T) in the chamber."""
    params = ChamberParams(polytropic_index=1.0)
    rt = params.gas_constant_j_per_kg_k * params.temperature_k
    p, x, integral, through = params.atmosphere_pa, 0.015, 0.0, 0.0
    m_start = p * chamber.volume_m3(params, x) / rt
    m_min = m_max = m_start
    commands = [4e5, 1e5, 5.5e5, 2e5, 6e5, 0.0, 3e5]
    for k in range(2800):  # 2.8 s
        t = k * DT_S
        command = commands[k // 400]
        xd = 0.02 * 2 * math.pi * math.cos(2 * math.pi * t) if moving else 0.0  # +-20 mm at 1 Hz
        opening, integral = chamber.regulator_opening(params, command, p, integral, DT_S)
        p_next, dm = _rk4_with_mass(params, p, opening, x, xd, DT_S)
        assert p_next == chamber.step_pressure(params, p, opening, x, xd, DT_S)
        p, x, through = p_next, x + DT_S * xd, through + dm
        m = p * chamber.volume_m3(params, x) / rt
        m_min, m_max = min(m_min, m), max(m_max, m)
    change = p * chamber.volume_m3(params, x) / rt - m_start
    assert m_max - m_min > 3e-4  # about 0.4 g of air went in and out
    tolerance = 1e-12 if not moving else 1e-9
    assert abs(through - change) <= tolerance * (m_max - m_min), (through, change)


def test_volume_change_at_closed_valve_is_polytropic():
    """Valve closed, muscle moving: p*V**n stays constant (the energy equation's invariant)."""
    params = ChamberParams()
    n = params.polytropic_index
    p, x = 3e5, 0.0
    invariant0 = p * chamber.volume_m3(params, x) ** n
    for _ in range(500):
        p = chamber.step_pressure(params, p, 0.0, x, 0.06, DT_S)  # 30 mm in 0.5 s
        x += 0.06 * DT_S
    assert x == pytest.approx(0.03)
    assert p < 3e5  # the chamber grew
    assert p * chamber.volume_m3(params, x) ** n == pytest.approx(invariant0, rel=1e-9)


# -- regulator ------------------------------------------------------------------------------


def test_regulator_tracks_a_command_and_holds_it():
    params = ChamberParams()
    p, integral = params.atmosphere_pa, 0.0
    history = []
    for k in range(400):
        command = 2.0e5 if k < 200 else 3.5e5
        p, integral, _ = chamber.regulated_step(params, command, p, integral, 0.015, 0.0, DT_S)
        history.append(p - params.atmosphere_pa)
    history = np.array(history)
    assert abs(history[199] - 2.0e5) < 1e3  # the PI's slow tail (its zero at 10 rad/s) within 0.5 %
    assert abs(history[-1] - 3.5e5) < 1e3
    assert history[:200].max() < 2.0e5 + 0.02 * 2.0e5  # overshoot below 2 % of the step
    assert history.max() < 3.5e5 + 0.02 * 1.5e5
    # The 2 % settling of the 0 -> 200 kPa step is valve-limited, then the 6.6 ms fill: within 40 ms.
    assert np.all(np.abs(history[40:200] - 2.0e5) < 0.02 * 2.0e5)


@pytest.mark.parametrize("pressure_pa, x_m", [(1.5e5, 0.0), (2.0e5, 0.015), (2.2e5, 0.03)])
def test_regulator_small_signal_time_constants(pressure_pa, x_m):
    """The default gains: a 10 ms geometric mean of the fill and vent time constants on set C's band,
    and a small step of the proportional loop has the 63 % time the linearisation gives."""
    params = ChamberParams()
    tau_fill, tau_vent = chamber.small_signal_time_constants_s(params, pressure_pa, x_m)
    assert 0.0095 <= math.sqrt(tau_fill * tau_vent) <= 0.0105, (tau_fill, tau_vent)
    assert tau_fill < 0.008 < 0.013 < tau_vent  # venting is slower through the same conductance
    p_only = ChamberParams(regulator_ki_per_pa_s=0.0)
    dt = 1e-5  # fine steps: the 63 % time of the continuous loop
    for step_pa, tau in ((1e3, tau_fill), (-1e3, tau_vent)):
        p, integral, t = params.atmosphere_pa + pressure_pa, 0.0, 0.0
        target = params.atmosphere_pa + pressure_pa + (1.0 - math.exp(-1.0)) * step_pa
        while (p - target) * step_pa < 0.0:
            p, integral, _ = chamber.regulated_step(p_only, pressure_pa + step_pa, p, integral, x_m, 0.0, dt)
            t += dt
        assert t == pytest.approx(tau, rel=0.02), (step_pa, t, tau)


def test_small_signal_time_constants_check_their_inputs():
    with pytest.raises(ValueError, match="pressure_gauge_pa"):
        chamber.small_signal_time_constants_s(ChamberParams(), 0.0, 0.0)
    with pytest.raises(ValueError, match="regulator_kp_per_pa"):
        chamber.small_signal_time_constants_s(ChamberParams(regulator_kp_per_pa=0.0), 1e5, 0.0)


def test_regulator_integral_holds_a_moving_muscle():
    """The muscle contracts at constant speed: the integrator supplies the flow the growing volume needs."""
    params = ChamberParams()
    p, integral = params.atmosphere_pa + 2e5, 0.0
    errors = []
    for k in range(1000):
        x = 0.005 + 0.02 * k * DT_S
        p, integral, _ = chamber.regulated_step(params, 2e5, p, integral, x, 0.02, DT_S)
        errors.append(p - params.atmosphere_pa - 2e5)
    assert integral > 0.0
    assert abs(errors[-1]) < 0.1 * abs(errors[20])
    assert abs(errors[-1]) < 50.0


def test_regulator_opening_saturates_and_does_not_wind_up():
    params = ChamberParams()
    opening, integral = chamber.regulator_opening(params, 6e5, params.atmosphere_pa, 0.0, DT_S)
    assert opening == 1.0 and integral == 0.0
    opening, integral = chamber.regulator_opening(params, 0.0, params.supply_pa, 0.0, DT_S)
    assert opening == -1.0 and integral == 0.0
    # Inside the linear band the integrator moves by ki*e*dt.
    opening, integral = chamber.regulator_opening(params, 1000.0, params.atmosphere_pa, 0.0, DT_S)
    assert opening == pytest.approx(params.regulator_kp_per_pa * 1000.0)
    assert integral == pytest.approx(params.regulator_ki_per_pa_s * DT_S * 1000.0)


# -- lanes ---------------------------------------------------------------------------------


def test_arrays_equal_floats_to_the_bit():
    params = ChamberParams()
    rng = np.random.default_rng(3)
    n = 7
    p = rng.uniform(params.atmosphere_pa, params.supply_pa, n)
    commands = rng.uniform(-5e4, 6.5e5, n)
    x = rng.uniform(-0.01, 0.05, n)
    xd = rng.uniform(-0.1, 0.1, n)
    integral = np.zeros(n)
    p_arr, i_arr = p.copy(), integral.copy()
    p_flt, i_flt = [float(v) for v in p], [0.0] * n
    for _ in range(50):
        p_arr, i_arr, _ = chamber.regulated_step(params, commands, p_arr, i_arr, x, xd, DT_S)
        for j in range(n):
            p_flt[j], i_flt[j], _ = chamber.regulated_step(
                params, float(commands[j]), p_flt[j], i_flt[j], float(x[j]), float(xd[j]), DT_S
            )
            assert type(p_flt[j]) is float
    assert np.array_equal(p_arr, np.array(p_flt))
    assert np.array_equal(i_arr, np.array(i_flt))


# -- parameters ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("supply_gauge_pa", 0.0),
        ("supply_conductance_m3_per_s_pa", -1e-8),
        ("critical_ratio", 1.0),
        ("laminar_ratio", 0.2),
        ("polytropic_index", 1.5),
        ("thread_length_m", 0.205),
        ("turns", 0.0),
        ("dead_volume_m3", -1e-6),
        ("regulator_kp_per_pa", math.nan),
    ],
)
def test_params_are_checked_by_name(name, value):
    with pytest.raises(ValueError, match=f"Parameter `{name}`"):
        ChamberParams(**{name: value})


def test_params_are_frozen_and_supply_is_absolute():
    params = ChamberParams()
    assert params.supply_pa == 6.0e5 + 101325.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.turns = 3.0  # type: ignore[misc]
