"""Tests of controllers.ndobc against the equations of docs/design.md, "The NDOBC controller" (seed eq. 9-25).

The closed-loop tests use a tiny RK4 integration of the seed's eq. 1 written here (no MuJoCo),
with the pressure held by a zero-order hold over each control period:

    M*xdd = P*(F1 - K1*x - B1*xd) + (F0 - K0*x - B0*xd) - M*g + w
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import NDOBC, eq25_zdot
from pm_mujoco.core.params import MuscleParams, muscle_set

C = muscle_set("C")
M = C.mass_kg
KP, KV = 500.0, 700.0  # the seed's Kp [N/m] and K [N*s/m]


# -- a test plant, independent of the controller code ------------------------------------
def plant_force_n(p: MuscleParams, pressure_pa: float, x: float, xd: float) -> float:
    return pressure_pa * (p.F1 - p.K1 * x - p.B1 * xd) + (p.F0 - p.K0 * x - p.B0 * xd)


def rk4_hold(p: MuscleParams, x: float, xd: float, pressure_pa: float, w_n: float, dt: float, n: int = 10):
    """Integrate the plant over ``dt`` with a held pressure (``n`` RK4 substeps)."""
    h = dt / n

    def acc(xx, vv):
        return (plant_force_n(p, pressure_pa, xx, vv) - p.weight_n + w_n) / p.mass_kg

    for _ in range(n):
        k1x, k1v = xd, acc(x, xd)
        k2x, k2v = xd + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, xd + 0.5 * h * k1v)
        k3x, k3v = xd + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, xd + 0.5 * h * k2v)
        k4x, k4v = xd + h * k3v, acc(x + h * k3x, xd + h * k3v)
        x += h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        xd += h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return x, xd


def step_ref(t):
    return 0.015, 0.0, 0.0


def sine_ref(t):
    return 0.015 * math.sin(3 * t) + 0.015, 0.045 * math.cos(3 * t), -0.135 * math.sin(3 * t)


def closed_loop(ctrl, plant, ref, t_end_s, w_n=0.0, x0_m=0.0, plant_limits=None, notify=True):
    """Rows (t, x, xd, xr, xrd, P_applied, w_hat) at every control sample."""
    dt = ctrl.dt_s
    x, xd = x0_m, 0.0
    rows = []
    for k in range(round(t_end_s / dt)):
        t = k * dt
        xr, xrd, xrdd = ref(t)
        p = ctrl.compute(t, x, xd, xr, xrd, xrdd)
        if plant_limits is not None:
            p = min(max(p, plant_limits[0]), plant_limits[1])
        if notify:
            ctrl.notify_applied(p)
        rows.append((t, x, xd, xr, xrd, p, ctrl.disturbance_estimate_n))
        x, xd = rk4_hold(plant, x, xd, p, w_n, dt)
    return rows


def designed_error_m(t, e0, ed0):
    """Solution of M*edd + (B0 + K)*ed + (K0 + Kp)*e = 0 (two real poles for the seed gains)."""
    a, b = C.B0 + KV, C.K0 + KP
    disc = math.sqrt(a * a - 4 * M * b)
    r1, r2 = (-a + disc) / (2 * M), (-a - disc) / (2 * M)
    c1 = (ed0 - r2 * e0) / (r1 - r2)
    return c1 * math.exp(r1 * t) + (e0 - c1) * math.exp(r2 * t)


def max_deviation_from_design(ref, dt):
    ctrl = NDOBC(Kp=KP, K=KV, dt_s=dt, use_observer=False)
    rows = closed_loop(ctrl, C, ref, 0.5)
    assert ctrl.flags == {"saturated": 0, "h1_clamped": 0}
    _, x0, xd0, xr0, xrd0, _, _ = rows[0]
    return max(abs((x - xr) - designed_error_m(t, x0 - xr0, xd0 - xrd0)) for t, x, _, xr, *_ in rows)


# -- the law without observer: the designed error dynamics ------------------------------
@pytest.mark.parametrize("ref", [step_ref, sine_ref], ids=["step", "sine"])
def test_no_observer_follows_designed_error_ode(ref):
    dev_1k = max_deviation_from_design(ref, 1e-3)
    dev_2k = max_deviation_from_design(ref, 5e-4)
    # 15 mm initial error; the sampled loop deviates from the continuous design by < 0.25 mm
    # at 1 kHz, and the deviation is a first-order sampling effect: it halves with dt.
    assert dev_1k < 2.5e-4
    assert 0.4 < dev_2k / dev_1k < 0.6


def test_no_observer_steady_state_error_is_w_over_beta():
    w = 3.0  # [N], up
    ctrl = NDOBC(Kp=KP, K=KV, dt_s=1e-3, use_observer=False)
    rows = closed_loop(ctrl, C, step_ref, 1.0, w_n=w)
    _, x, xd, xr, *_ = rows[-1]
    # M*edd + (B0+K)*ed + (K0+Kp)*e = w  =>  e_ss = w/(K0 + Kp) > 0 (mass above the reference)
    assert x - xr == pytest.approx(w / (C.K0 + KP), rel=1e-4)
    assert abs(xd) < 1e-8
    assert math.isnan(ctrl.disturbance_estimate_n)


# -- the observer ------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [1e-3, 5e-4])
def test_observer_tracks_constant_disturbance_with_time_constant_m_over_c2(dt):
    w, c2 = 3.0, 20.0
    tau = M / c2
    ctrl = NDOBC(Kp=KP, K=KV, c1=1.0, c2=c2, dt_s=dt)
    assert ctrl.observer_time_constant_s == pytest.approx(tau)
    # Start at rest on the reference so that only the disturbance excites the loop.
    rows = closed_loop(ctrl, C, step_ref, 0.5, w_n=w, x0_m=0.015)
    for k, (t, *_, w_hat) in enumerate(rows):
        # continuous-time design: w_hat = w*(1 - exp(-t/tau))
        assert abs(w_hat - w * (1.0 - math.exp(-t / tau))) < 0.02 * w
        # forward Euler at dt: w~_k = (1 - c2*dt/M)^k * w, to 0.1 % of w (a one-sample
        # timing error would be c2*dt/M = 2.4 % at 1 kHz)
        assert abs(w_hat - w * (1.0 - (1.0 - c2 * dt / M) ** k)) < 1e-3 * w
    k_tau = round(tau / dt)
    assert rows[k_tau][6] == pytest.approx(w * (1 - math.exp(-1)), abs=0.01 * w)
    assert rows[-1][6] == pytest.approx(w, rel=1e-4)
    _, x, _, xr, *_ = rows[-1]
    assert abs(x - xr) < 1e-7  # the disturbance is compensated: no steady-state error


@pytest.mark.parametrize("plant_name", ["C1", "C2"])
def test_observer_estimates_lumped_model_error_and_removes_it(plant_name):
    plant = muscle_set(plant_name)
    w = -2.0
    ctrl = NDOBC(Kp=KP, K=KV, c1=1.0, c2=60.0, dt_s=1e-3)
    rows = closed_loop(ctrl, plant, step_ref, 1.0, w_n=w)
    _, x, xd, xr, _, p, w_hat = rows[-1]
    assert abs(x - xr) < 1e-8 and abs(xd) < 1e-8
    # At rest on the reference: plant force + w = model force + w_hat.
    expected = w + plant_force_n(plant, p, xr, 0.0) - plant_force_n(C, p, xr, 0.0)
    assert w_hat == pytest.approx(expected, rel=1e-6)
    # ... while without the observer the model error leaves a steady-state error.
    ctrl0 = NDOBC(Kp=KP, K=KV, dt_s=1e-3, use_observer=False)
    rows0 = closed_loop(ctrl0, plant, step_ref, 1.0, w_n=w)
    _, x0, _, xr0, _, p0, _ = rows0[-1]
    # there: model net force = -beta*e, plant net force = 0  =>  beta*e = lumped disturbance
    lumped = w + plant_force_n(plant, p0, x0, 0.0) - plant_force_n(C, p0, x0, 0.0)
    assert x0 - xr0 == pytest.approx(lumped / (C.K0 + KP), rel=1e-5)
    assert abs(x0 - xr0) > 5e-5


def _zd_by_hand(p, kp, kv, c1, c2, x, xd, xr, xrd, xrdd, w_hat, pressure):
    """docs/design.md, "The NDOBC controller", general form (eq. 17), written out independently of the package."""
    m = p.mass_kg
    beta = p.K0 + kp
    e, ed = x - xr, xd - xrd
    x1, x2 = e, ed + e
    h0 = m * xrdd + p.B0 * xrd + p.K0 * xr + (m * p.gravity_m_per_s2 - p.F0) - kp * e
    h1 = p.F1 - p.B1 * xd - p.K1 * x
    a2 = ((p.B0 - beta - m) * x1 - (p.B0 - m) * x2 - h0 + h1 * pressure) / m
    return -c1 * ed - c2 * (a2 + w_hat / m)


SAMPLES = [  # (x, xd, xr, xrd, xrdd)
    (0.001, 0.02, 0.012, 0.03, -0.5),
    (0.016, -0.01, 0.015, 0.0, 0.0),
    (0.02, 0.05, 0.025, 0.04, 0.3),
    (0.019, 0.0, 0.02, 0.01, -0.1),
]


def test_observer_timing_uses_previous_sample_and_applied_pressure():
    c1, c2, dt = 3.0, 40.0, 0.01
    ctrl = NDOBC(Kp=KP, K=KV, c1=c1, c2=c2, dt_s=dt)
    s0, s1, s2 = SAMPLES[:3]

    ctrl.compute(0.0, *s0)
    e0, ed0 = s0[0] - s0[2], s0[1] - s0[3]
    assert ctrl.disturbance_estimate_n == 0.0  # initialised so that w_hat starts at 0
    assert ctrl.observer_state == pytest.approx(-(c1 * e0 + c2 * (ed0 + e0)), rel=1e-12)
    z0 = ctrl.observer_state
    p_applied = 2.0e5  # differs from the command: the plant clamped or lagged
    ctrl.notify_applied(p_applied)

    p1 = ctrl.compute(dt, *s1)
    z1 = z0 + dt * _zd_by_hand(C, KP, KV, c1, c2, *s0, 0.0, p_applied)
    assert ctrl.observer_state == pytest.approx(z1, rel=1e-12)
    e1, ed1 = s1[0] - s1[2], s1[1] - s1[3]
    w1 = z1 + c1 * e1 + c2 * (ed1 + e1)
    assert ctrl.disturbance_estimate_n == pytest.approx(w1, rel=1e-9, abs=1e-9)
    x, xd, xr, xrd, xrdd = s1
    h0 = M * xrdd + C.B0 * xrd + C.K0 * xr + (C.weight_n - C.F0) - KP * (x - xr)
    h1 = C.F1 - C.B1 * xd - C.K1 * x
    assert p1 == pytest.approx((h0 - KV * (xd - xrd) - w1) / h1, rel=1e-12)
    assert 0.0 < p1 < 6.0e5

    # No notify_applied() after this compute(): its own output counts as applied.
    ctrl.compute(2 * dt, *s2)
    z2 = z1 + dt * _zd_by_hand(C, KP, KV, c1, c2, *s1, w1, p1)
    assert ctrl.observer_state == pytest.approx(z2, rel=1e-12)

    # The applied pressure matters: a different notify gives a different next estimate.
    other = NDOBC(Kp=KP, K=KV, c1=c1, c2=c2, dt_s=dt)
    other.compute(0.0, *s0)
    other.compute(dt, *s1)
    other.compute(2 * dt, *s2)
    assert other.observer_state != pytest.approx(z2, rel=1e-6)


def test_general_form_equals_eq25_when_applied_equals_law_output():
    c1, c2 = 5.0, 60.0
    ctrl = NDOBC(Kp=KP, K=KV, c1=c1, c2=c2)
    for s in SAMPLES:
        for w_hat in (-4.0, 0.0, 2.5):
            p_law = ctrl.law_pressure_pa(*s, w_hat)
            e, ed = s[0] - s[2], s[1] - s[3]
            eq25 = eq25_zdot(e, ed, mass_kg=M, B0=C.B0, K=KV, beta=C.K0 + KP, c1=c1, c2=c2)
            assert ctrl.eq25_zdot(e, ed) == eq25
            # the sum cancels terms of ~c2/M*H0 ~ 3e4 N/s
            assert ctrl.general_zdot(*s, w_hat, p_law) == pytest.approx(eq25, abs=1e-6)
            assert ctrl.general_zdot(*s, w_hat, p_law) == pytest.approx(
                _zd_by_hand(C, KP, KV, c1, c2, *s, w_hat, p_law), rel=1e-12, abs=1e-9
            )
            # clamped: differs by exactly -(c2/M)*H1*(P_applied - P_law)
            h1 = C.F1 - C.B1 * s[1] - C.K1 * s[0]
            delta = 6.0e5 - p_law
            assert ctrl.general_zdot(*s, w_hat, 6.0e5) - eq25 == pytest.approx(-(c2 / M) * h1 * delta, rel=1e-6)
            assert abs(ctrl.general_zdot(*s, w_hat, 6.0e5) - eq25) > 1.0


def test_observer_steps_by_eq25_unless_the_pressure_is_clamped():
    c1, c2, dt = 5.0, 60.0, 0.005
    ctrl = NDOBC(Kp=KP, K=KV, c1=c1, c2=c2, dt_s=dt)
    # unclamped sample, applied == output: the Euler step is eq. 25
    s = SAMPLES[1]
    p = ctrl.compute(0.0, *s)
    assert 0.0 < p < 6.0e5
    ctrl.notify_applied(p)
    z0 = ctrl.observer_state
    ctrl.compute(dt, *SAMPLES[2])
    e, ed = s[0] - s[2], s[1] - s[3]
    assert ctrl.observer_state - z0 == pytest.approx(dt * ctrl.eq25_zdot(e, ed), abs=1e-8)

    # a sample far below the reference saturates the command at 600 kPa
    ctrl.reset()
    s = (0.0, -0.2, 0.04, 0.0, 0.0)
    p = ctrl.compute(0.0, *s)
    assert p == 6.0e5 and ctrl.flags["saturated"] == 1
    z0 = ctrl.observer_state
    ctrl.compute(dt, *SAMPLES[0])
    e, ed = s[0] - s[2], s[1] - s[3]
    step = ctrl.observer_state - z0
    assert step == pytest.approx(dt * ctrl.general_zdot(*s, 0.0, 6.0e5), rel=1e-9)
    assert abs(step - dt * ctrl.eq25_zdot(e, ed)) > 1.0


def test_plant_clamp_reported_through_notify_keeps_estimate_consistent():
    """A plant clamp tighter than the controller's limits: the observer sees what acted."""
    ctrl = NDOBC(Kp=KP, K=KV, c1=1.0, c2=20.0, dt_s=1e-3)
    rows = closed_loop(ctrl, C, step_ref, 1.0, plant_limits=(0.0, 3.0e5))
    # No model error, no disturbance: the estimate stays small although the plant clamped
    # (what remains is the Euler error of the observer during the fast transient) ...
    assert max(r[5] for r in rows) == 3.0e5
    assert max(abs(r[6]) for r in rows) < 0.5
    assert abs(rows[-1][6]) < 1e-6
    assert abs(rows[-1][1] - rows[-1][3]) < 1e-6
    # ... while an observer that assumes its own command acted (no notify_applied) reads the
    # missing H1*(P_cmd - P_applied) force as a disturbance, an order of magnitude more.
    blind = NDOBC(Kp=KP, K=KV, c1=1.0, c2=20.0, dt_s=1e-3)
    rows_blind = closed_loop(blind, C, step_ref, 1.0, plant_limits=(0.0, 3.0e5), notify=False)
    assert max(abs(r[6]) for r in rows_blind) > 10 * max(abs(r[6]) for r in rows)


# -- H1 clamp, limits, finiteness ------------------------------------------------------------
def test_h1_clamp_far_outside_the_model_range():
    ctrl = NDOBC(Kp=KP, K=KV, c1=1.0, c2=60.0)
    assert ctrl.h1_min == pytest.approx(0.25 * C.F1)
    for x, xd in ((-1.0, 0.0), (-0.02, -5.0), (-1.0, -50.0)):
        p = ctrl.compute(0.0, x, xd, 0.015, 0.0, 0.0)
        assert math.isfinite(p) and 0.0 <= p <= 6.0e5
    assert ctrl.flags["h1_clamped"] == 3
    p = ctrl.compute(0.0, 1.0, 0.0, 0.015, 0.0, 0.0)  # H1 large and positive here
    assert math.isfinite(p) and 0.0 <= p <= 6.0e5
    assert ctrl.flags["h1_clamped"] == 3


def test_h1_clamp_value():
    ctrl = NDOBC(Kp=KP, K=KV, use_observer=False)
    x, xr = -0.011, -0.005  # H1 = 0.13*F1 < 0.25*F1
    p = ctrl.compute(0.0, x, 0.0, xr, 0.0, 0.0)
    h0 = C.K0 * xr + C.weight_n - C.F0 - KP * (x - xr)
    assert p == pytest.approx(h0 / (0.25 * C.F1), rel=1e-12)
    assert 0.0 < p < 6.0e5
    assert ctrl.flags == {"saturated": 0, "h1_clamped": 1}


def test_observer_uses_the_unclamped_h1():
    """The clamp only protects the law's division; the observer's model keeps the true H1."""
    dt = 0.01
    ctrl = NDOBC(Kp=KP, K=KV, c1=1.0, c2=60.0, dt_s=dt)
    s = (-0.011, 0.0, -0.005, 0.0, 0.0)  # H1 = 0.13*F1 < h1_min
    p = ctrl.compute(0.0, *s)
    assert ctrl.flags["h1_clamped"] == 1 and 0.0 < p < 6.0e5
    z0 = ctrl.observer_state
    ctrl.compute(dt, *SAMPLES[0])
    expected = dt * _zd_by_hand(C, KP, KV, 1.0, 60.0, *s, 0.0, p)
    assert ctrl.observer_state - z0 == pytest.approx(expected, rel=1e-9)


def test_custom_h1_min_and_limits():
    ctrl = NDOBC(Kp=KP, K=KV, use_observer=False, h1_min=0.5 * C.F1, pressure_limits_pa=(1.0e4, 4.0e5))
    assert ctrl.pressure_limits_pa == (1.0e4, 4.0e5)
    assert ctrl.compute(0.0, 0.0, 0.0, 0.045, 0.0, 0.0) == 4.0e5
    assert ctrl.compute(0.0, 0.045, 0.5, 0.0, 0.0, 0.0) == 1.0e4
    assert ctrl.flags["saturated"] == 2
    ctrl.compute(0.0, -0.007, 0.0, 0.0, 0.0, 0.0)  # H1 = 0.45*F1
    assert ctrl.flags["h1_clamped"] == 1


finite = {"allow_nan": False, "allow_infinity": False}
states = st.tuples(
    st.floats(-0.01, 0.05, **finite),
    st.floats(-0.5, 0.5, **finite),
    st.floats(0.0, 0.045, **finite),
    st.floats(-0.1, 0.1, **finite),
    st.floats(-1.0, 1.0, **finite),
)


@settings(max_examples=200, deadline=None)
@given(st.lists(states, min_size=1, max_size=20), st.booleans(), st.floats(1.0, 160.0))
def test_property_finite_and_within_limits(seq, use_observer, c2):
    ctrl = NDOBC(Kp=KP, K=KV, c1=2.0, c2=c2, use_observer=use_observer)
    for k, s in enumerate(seq):
        p = ctrl.compute(k * ctrl.dt_s, *s)
        assert math.isfinite(p) and 0.0 <= p <= 6.0e5
        assert math.isfinite(ctrl.disturbance_estimate_n) == use_observer


@settings(max_examples=200, deadline=None)
@given(states.filter(lambda s: s[0] >= 0.0))
def test_property_no_h1_clamp_in_the_working_range(s):
    ctrl = NDOBC(Kp=KP, K=KV, use_observer=False)
    ctrl.compute(0.0, *s)
    assert ctrl.flags["h1_clamped"] == 0


# -- state handling -------------------------------------------------------------------------
def test_reset_and_determinism():
    ctrl = NDOBC(Kp=KP, K=KV, c1=1.0, c2=60.0, dt_s=1e-3)
    first = [r[5] for r in closed_loop(ctrl, muscle_set("C2"), sine_ref, 0.2, w_n=1.0)]
    assert ctrl.observer_state == ctrl.observer_state  # not nan
    ctrl.reset()
    assert math.isnan(ctrl.observer_state) and ctrl.disturbance_estimate_n == 0.0
    assert all(v == 0 for v in ctrl.flags.values())
    again = [r[5] for r in closed_loop(ctrl, muscle_set("C2"), sine_ref, 0.2, w_n=1.0)]
    assert again == first
    fresh = NDOBC(Kp=KP, K=KV, c1=1.0, c2=60.0, dt_s=1e-3)
    assert [r[5] for r in closed_loop(fresh, muscle_set("C2"), sine_ref, 0.2, w_n=1.0)] == first


def test_defaults_and_names():
    ctrl = NDOBC(Kp=KP, K=KV, c1=1.0, c2=60.0)
    assert ctrl.model == C and ctrl.dt_s == 0.01 and ctrl.pressure_limits_pa == (0.0, 6.0e5)
    assert ctrl.beta == C.K0 + KP
    assert ctrl.name == "NDOBC"
    assert NDOBC(Kp=KP, K=KV, use_observer=False).name == "NDOBC without observer"
    assert NDOBC(Kp=KP, K=KV, c1=1, c2=1, name="mine").name == "mine"
    # the same law: without observer == with observer at its first sample (w_hat = 0)
    s = SAMPLES[0]
    assert NDOBC(Kp=KP, K=KV, use_observer=False).compute(0.0, *s) == ctrl.compute(0.0, *s)


# -- validation -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"Kp": -1.0}, "`Kp`"),
        ({"K": -1.0}, "`K`"),
        ({"K": math.nan}, "`K`"),
        ({"c1": 0.0}, "`c1`"),
        ({"c1": None}, "`c1`"),
        ({"c2": 0.0}, "`c2`"),
        ({"c2": -3.0}, "`c2`"),
        ({"c2": 2.0 * M / 0.01}, "c2.*< 2"),
        ({"c2": 170.0}, "stable only"),
        ({"dt_s": 0.0}, "`dt_s`"),
        ({"dt_s": 2.0}, "`dt_s`"),
        ({"h1_min": 0.0}, "`h1_min`"),
        ({"h1_min": math.inf}, "`h1_min`"),
        ({"pressure_limits_pa": (6.0e5, 0.0)}, "pressure_limits_pa"),
        ({"pressure_limits_pa": (0.0,)}, "pressure_limits_pa"),
        ({"use_observer": 1}, "use_observer"),
    ],
)
def test_validation_names_the_parameter(kwargs, match):
    args = {"Kp": KP, "K": KV, "c1": 1.0, "c2": 60.0} | kwargs
    with pytest.raises(ValueError, match=match):
        NDOBC(**args)


def test_stability_limit_boundary_and_model_check():
    NDOBC(Kp=KP, K=KV, c1=1.0, c2=0.99 * 2.0 * M / 0.01)  # just inside
    NDOBC(Kp=KP, K=KV, c1=1.0, c2=1000.0, dt_s=1e-3)  # fine at 1 kHz
    with pytest.raises(ValueError, match="`model`"):
        NDOBC("C", Kp=KP, K=KV, c1=1.0, c2=60.0)
    NDOBC(Kp=KP, K=KV, use_observer=False)  # c1, c2 optional without observer


@pytest.mark.parametrize("index", range(6))
def test_non_finite_inputs_raise(index):
    from controllers.base import INPUT_NAMES

    ctrl = NDOBC(Kp=KP, K=KV, c1=1.0, c2=60.0)
    args = [0.0, 0.01, 0.0, 0.015, 0.0, 0.0]
    args[index] = math.nan if index % 2 else math.inf
    with pytest.raises(ValueError, match=INPUT_NAMES[index]):
        ctrl.compute(*args)
    with pytest.raises(ValueError, match="pressure_pa"):
        ctrl.notify_applied(math.nan)
