"""Tests of controllers.pid: bias, integral rule, anti-windup, derivative modes, reset."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import PID, make_controller
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import Step
from pm_mujoco.sim.rollout import run_closed_loop

C = muscle_set("C")


def test_zero_error_gives_the_gravity_holding_offset():
    pid = PID(kp=1e6, ki=5e7, kd=3e4)
    assert pid.p_offset_pa == C.holding_pressure_pa(0.0)
    assert pid.p_offset_pa == pytest.approx(154.9e3, abs=0.1e3)
    for k in range(5):
        assert pid.compute(k * 0.01, 0.02, 0.1, 0.02, 0.1, 3.0) == pid.p_offset_pa
    assert pid.integral_m_s == 0.0
    custom = PID(kp=1e6, ki=0.0, kd=0.0, p_offset_pa=2.0e5)
    assert custom.compute(0.0, 0.0, 0.0, 0.0, 0.0, 0.0) == 2.0e5
    other_model = PID(kp=1.0, ki=0.0, kd=0.0, model=muscle_set("C2"))
    assert other_model.p_offset_pa == muscle_set("C2").holding_pressure_pa(0.0)


def test_proportional_sign_convention():
    pid = PID(kp=1e6, ki=0.0, kd=0.0)
    # e = xr - x = +1 mm: more pressure
    assert pid.compute(0.0, 0.0, 0.0, 0.001, 0.0, 0.0) == pytest.approx(pid.p_offset_pa + 1e3)


def test_backward_rectangle_integral():
    dt, e = 0.01, 0.002
    pid = PID(kp=0.0, ki=1e6, kd=0.0, dt_s=dt)
    for k in range(1, 11):
        p = pid.compute(k * dt, 0.0, 0.0, e, 0.0, 0.0)
        # the current sample's error is already included
        assert pid.integral_m_s == pytest.approx(k * dt * e, rel=1e-12)
        assert p == pytest.approx(pid.p_offset_pa + 1e6 * k * dt * e, rel=1e-12)


def test_measured_derivative_uses_velocities():
    pid = PID(kp=0.0, ki=0.0, kd=2e4)
    p = pid.compute(0.0, 0.01, 0.03, 0.01, 0.05, 0.0)
    assert pid.derivative_m_per_s == pytest.approx(0.02)
    assert p == pytest.approx(pid.p_offset_pa + 2e4 * 0.02)


def test_filtered_derivative_of_a_ramp_error_equals_the_slope():
    dt, tf, slope = 0.01, 0.02, 0.05  # s, s, m/s
    pid = PID(kp=0.0, ki=0.0, kd=1e6, dt_s=dt, derivative="filtered", derivative_filter_s=tf)
    p0 = pid.compute(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert p0 == pid.p_offset_pa and pid.derivative_m_per_s == 0.0  # no kick at the first sample
    d = []
    for k in range(1, 40):
        # xr ramps, the position stays; velocities are deliberately wrong: not used here
        p = pid.compute(k * dt, 0.0, 9.0, slope * k * dt, -9.0, 0.0)
        d.append(pid.derivative_m_per_s)
    # D_k = (Tf*D_{k-1} + slope*dt)/(Tf + dt): D_k = slope*(1 - (Tf/(Tf+dt))^k)
    r = tf / (tf + dt)
    for k, dk in enumerate(d, start=1):
        assert dk == pytest.approx(slope * (1 - r**k), rel=1e-9)
    assert d[-1] == pytest.approx(slope, rel=1e-6)
    assert p == pytest.approx(pid.p_offset_pa + 1e6 * slope, rel=1e-6)


def test_measured_derivative_with_low_pass():
    dt, tf = 0.01, 0.03
    pid = PID(kp=0.0, ki=0.0, kd=1e4, dt_s=dt, derivative_filter_s=tf)
    pid.compute(0.0, 0.0, 0.0, 0.0, 0.1, 0.0)
    assert pid.derivative_m_per_s == pytest.approx(0.1)  # starts at the measured value
    pid.compute(dt, 0.0, 0.0, 0.0, 0.0, 0.0)  # velocity error drops to 0
    assert pid.derivative_m_per_s == pytest.approx(0.1 * tf / (tf + dt))


def test_anti_windup_conditional_integration():
    dt, kp, ki, e = 0.01, 1e6, 1e8, 0.01
    pid = PID(kp=kp, ki=ki, kd=0.0, dt_s=dt)
    outputs, integrals = [], []
    for k in range(200):  # large positive error: saturates at the max after ~43 samples
        outputs.append(pid.compute(k * dt, 0.0, 0.0, e, 0.0, 0.0))
        integrals.append(pid.integral_m_s)
    assert outputs[-1] == 6.0e5
    frozen = pid.flags["integral_frozen"]
    assert 150 < frozen < 160 and pid.flags["saturated"] == frozen + 1
    # the integral stopped growing once saturated: it passed the limit by at most one step
    assert integrals[-1] == integrals[-frozen - 1]
    assert integrals[-frozen - 2] < integrals[-frozen - 1]
    assert 6.0e5 <= pid.p_offset_pa + kp * e + ki * integrals[-1] <= 6.0e5 + ki * dt * e
    # Error reverses: the output leaves saturation at once (a wound-up integral would
    # hold it at 600 kPa for many samples).
    p = pid.compute(2.0, 0.0, 0.0, -0.002, 0.0, 0.0)
    assert p < 6.0e5
    assert pid.integral_m_s == pytest.approx(integrals[-1] - dt * 0.002)
    # Without anti-windup the integral would be 200*dt*e: the output would stay saturated.
    assert pid.p_offset_pa + kp * -0.002 + ki * (200 * dt * e) > 6.0e5


def test_anti_windup_lower_limit_and_unfrozen_when_error_pulls_back():
    dt = 0.01
    pid = PID(kp=1e6, ki=1e8, kd=0.0, dt_s=dt)
    outputs = [pid.compute(k * dt, 0.01, 0.0, 0.0, 0.0, 0.0) for k in range(60)]  # e = -10 mm
    assert outputs[-1] == 0.0 and outputs[0] > 0.0
    assert pid.flags["integral_frozen"] > 40
    frozen_at = pid.integral_m_s
    pid.compute(0.6, 0.01, 0.0, 0.0, 0.0, 0.0)
    assert pid.integral_m_s == frozen_at
    # Saturated below by the derivative term, but the error pulls *up*: keep integrating.
    pid = PID(kp=1e8, ki=1e6, kd=1e8, dt_s=dt)
    p = pid.compute(0.0, 0.0, 0.01, 0.001, 0.0, 0.0)  # e > 0 but D = -0.01 m/s dominates
    assert p == 0.0 and pid.flags["saturated"] == 1 and pid.flags["integral_frozen"] == 0
    assert pid.integral_m_s == pytest.approx(dt * 0.001)


def test_reset_restores_the_initial_output():
    args = [(k * 0.01, 0.001 * k, 0.01, 0.015, 0.0, 0.0) for k in range(20)]
    pid = PID(kp=4e7, ki=2e8, kd=5e4, derivative="filtered", derivative_filter_s=0.02)
    fresh = PID(kp=4e7, ki=2e8, kd=5e4, derivative="filtered", derivative_filter_s=0.02)
    first = [pid.compute(*a) for a in args]
    assert pid.flags["saturated"] > 0
    pid.reset()
    assert pid.integral_m_s == 0.0 and pid.derivative_m_per_s == 0.0
    assert all(v == 0 for v in pid.flags.values())
    assert math.isnan(pid.last_command_pa)
    assert [pid.compute(*a) for a in args] == first == [fresh.compute(*a) for a in args]
    assert math.isnan(pid.disturbance_estimate_n)


def _plant_step(x, xd, p, w, dt, n=10):
    h = dt / n

    def acc(xx, vv):
        f = p * (C.F1 - C.K1 * xx - C.B1 * vv) + (C.F0 - C.K0 * xx - C.B0 * vv)
        return (f - C.weight_n + w) / C.mass_kg

    for _ in range(n):
        k1x, k1v = xd, acc(x, xd)
        k2x, k2v = xd + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, xd + 0.5 * h * k1v)
        k3x, k3v = xd + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, xd + 0.5 * h * k2v)
        k4x, k4v = xd + h * k3v, acc(x + h * k3x, xd + h * k3v)
        x += h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        xd += h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return x, xd


def test_closed_loop_integral_rejects_a_constant_disturbance():
    dt, w, xr = 1e-3, 3.0, 0.015
    pid = PID(kp=1e6, ki=5e7, kd=3e4, dt_s=dt)
    x, xd = xr, 0.0
    for k in range(3000):
        p = pid.compute(k * dt, x, xd, xr, 0.0, 0.0)
        pid.notify_applied(p)
        x, xd = _plant_step(x, xd, p, w, dt)
    assert abs(x - xr) < 1e-9
    # the integral supplies the pressure that holds the mass against gravity and w
    p_hold = (C.weight_n - w - C.F0 + C.K0 * xr) / (C.F1 - C.K1 * xr)
    assert p == pytest.approx(p_hold, rel=1e-6)
    assert pid.p_offset_pa + pid.ki * pid.integral_m_s == pytest.approx(p_hold, rel=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kp": -1.0}, "`kp`"),
        ({"ki": -1.0}, "`ki`"),
        ({"kd": math.inf}, "`kd`"),
        ({"dt_s": -0.01}, "`dt_s`"),
        ({"derivative": "forward"}, "`derivative`"),
        ({"derivative": "filtered"}, "`derivative_filter_s`"),
        ({"derivative_filter_s": -1.0}, "`derivative_filter_s`"),
        ({"p_offset_pa": math.nan}, "`p_offset_pa`"),
        ({"pressure_limits_pa": (1.0, 1.0)}, "pressure_limits_pa"),
        ({"model": "C"}, "`model`"),
    ],
)
def test_validation_names_the_parameter(kwargs, match):
    args = {"kp": 1e6, "ki": 1e7, "kd": 1e4} | kwargs
    with pytest.raises(ValueError, match=match):
        PID(**args)


def test_non_finite_input_raises():
    pid = PID(kp=1e6, ki=1e7, kd=1e4)
    with pytest.raises(ValueError, match="xr_m"):
        pid.compute(0.0, 0.0, 0.0, math.nan, 0.0, 0.0)
    with pytest.raises(ValueError, match="xrdd_m_per_s2"):
        pid.compute(0.0, 0.0, 0.0, 0.0, 0.0, math.inf)


finite = {"allow_nan": False, "allow_infinity": False}
states = st.tuples(
    st.floats(-0.01, 0.05, **finite),
    st.floats(-0.5, 0.5, **finite),
    st.floats(0.0, 0.045, **finite),
    st.floats(-0.1, 0.1, **finite),
    st.floats(-1.0, 1.0, **finite),
)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(states, min_size=1, max_size=30),
    st.sampled_from(["measured", "filtered"]),
    st.floats(0.0, 1e8, **finite),
    st.floats(0.0, 1e10, **finite),
    st.floats(0.0, 1e6, **finite),
)
def test_property_finite_and_within_limits(seq, derivative, kp, ki, kd):
    pid = PID(kp=kp, ki=ki, kd=kd, derivative=derivative, derivative_filter_s=0.01)
    for k, s in enumerate(seq):
        p = pid.compute(k * pid.dt_s, *s)
        assert math.isfinite(p) and 0.0 <= p <= 6.0e5


def test_pid_anti_windup_sees_a_tighter_plant_supply():
    """PID limits 0..600 kPa, plant supply 0..240 kPa: the plant's clamp must stop the integral.

    Before, the integral wound up while the plant held 240 kPa, and the step to 40 mm
    overshot into the end stop; now it settles on the reference.
    """
    pid = make_controller("pid-plain")  # the anti-windup case as found (the fair pid jumps its feedforward)
    traj = run_closed_loop(pid, Step(amplitude_m=0.040), PlantConfig(pressure_max_pa=2.4e5), duration_s=3.0)
    assert not traj.diverged
    assert abs(traj.x_m[-1] - 0.040) < 1e-4
    assert pid.flags["integral_frozen"] > 0 and pid.flags["saturated"] == 0  # held by the plant, not itself
    assert pid.p_offset_pa + pid.ki * pid.integral_m_s < 2.4e5


def test_pid_anti_windup_unchanged_when_the_plant_applies_the_command():
    a, b = make_controller("pid-plain"), make_controller("pid-plain")
    for k in range(300):
        x, xd = 0.001 * math.sin(0.05 * k), 0.0
        pa = a.compute(0.01 * k, x, xd, 0.045, 0.0, 0.0)
        a.notify_applied(pa)
        pb = b.compute(0.01 * k, x, xd, 0.045, 0.0, 0.0)  # never told: assumes its command
        assert pa == pb
    assert a.flags == b.flags and a.flags["integral_frozen"] > 0
