"""The rig profile, the estimator, the fair PID and the start transient (issue "A real rig")."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest
from scipy.linalg import expm

from controllers import NDOBC, PID, make_controller
from controllers.estimated import Estimated
from controllers.estimator import estimator_params, predict_hold
from controllers.estimator_design import POLE_SPREAD, _one_step_jacobian
from pm_mujoco import PlantConfig, muscle_set
from pm_mujoco.core.metrics import transient_metrics
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.core.rig_profile import IDEAL, RIG, Rig, add_rig_arguments, equilibrium_position_m, rig_from_args
from pm_mujoco.core.sensing import Sensor
from pm_mujoco.design.stability import lane_spectral_radii
from pm_mujoco.sim.batch import run_closed_loop_batch
from pm_mujoco.sim.rollout import run_closed_loop

SETS = ("C", "C1", "C2")


# -- the profile -------------------------------------------------------------------------
def _args(*argv):
    parser = argparse.ArgumentParser()
    add_rig_arguments(parser)
    return rig_from_args(parser.parse_args(list(argv)))


def test_rig_flag_gives_the_rig_profile_and_each_knob_overrides_it():
    assert _args() == IDEAL
    assert _args("--rig") == RIG
    assert _args("--rig", "--delay", "2").delay_samples == 2
    assert _args("--rig", "--valve-lag", "0.015") == RIG.replace(valve_time_constant_s=0.015)
    assert (
        _args("--rig", "--noise", "0", "--encoder", "0").sensor().describe()
        == "delay 1 sample, velocity differenced, seed 0"
    )
    alone = _args("--encoder", "1e-5")  # a knob alone: the ideal loop with that one change, position only
    assert alone == IDEAL.replace(encoder_resolution_m=1e-5, position_only=True)
    assert _args("--valve-lag", "0.01") == IDEAL.replace(valve_time_constant_s=0.01)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("delay_samples", 11, "Parameter `delay_samples`: must be in [0, 10], got 11"),
        ("valve_time_constant_s", 0.5, "Parameter `valve_time_constant_s`: must be in [0, 0.2] s, got 0.5"),
        ("position_noise_std_m", -1e-6, "Parameter `position_noise_std_m`"),
        ("equilibrium_start", 1, "Parameter `equilibrium_start`: must be a bool"),
    ],
)
def test_bad_rig_fields_are_named(field, value, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        Rig(**{field: value})


def test_equilibrium_start_holds_the_model_at_x0_and_each_plant_at_its_own_balance():
    model = muscle_set("C")
    p0 = model.holding_pressure_pa(0.0)
    assert equilibrium_position_m(model, p0) == pytest.approx(0.0, abs=1e-15)
    for name in ("C1", "C2"):
        plant = muscle_set(name)
        x = equilibrium_position_m(plant, p0)
        force = plant.F0 + plant.F1 * p0 - (plant.K0 + plant.K1 * p0) * x - plant.weight_n
        assert abs(force) < 1e-9  # the seed's eq. 1 at rest
    # held by a constant pressure, a frictionless plant started there stays put
    cfg = PlantConfig(muscle=muscle_set("C1"), coulomb_friction_n=0.0, viscous_friction_ns_per_m=0.0)
    ctrl = make_controller("constant")
    traj = run_closed_loop(ctrl, Step(amplitude_m=0.0), cfg, rig=IDEAL.replace(equilibrium_start=True), duration_s=1.0)
    assert np.ptp(traj.x_m) < 1e-9
    assert traj.x_m[0] == pytest.approx(equilibrium_position_m(muscle_set("C1"), p0), abs=1e-15)


def test_a_delay_of_n_samples_delivers_the_reading_n_samples_late():
    stream = Sensor(delay_samples=3, velocity="exact").make_stream(0.01)
    xs = [0.001 * k for k in range(8)]
    out = [stream.measure(x, 0.0)[0] for x in xs]
    assert out == [0.0, 0.0, 0.0, 0.0, 0.001, 0.002, 0.003, 0.004]


# -- the estimator -------------------------------------------------------------------------
def test_prediction_matches_the_exact_solution_of_the_linear_ode():
    """One hold at constant pressure is a linear ODE: RK4 with 5 steps against expm."""
    m = muscle_set("C")
    g = estimator_params(m, dt_s=0.01, bandwidth_rad_s=100.0)
    p, w, x0, v0 = 2.1e5, 1.5, 0.012, 0.02
    a = np.array(
        [[0.0, 1.0, 0.0], [-(m.K0 + m.K1 * p) / m.mass_kg, -(m.B0 + m.B1 * p) / m.mass_kg, 1.0], [0.0, 0.0, 0.0]]
    )
    const = (m.F0 + m.F1 * p - m.weight_n + w) / m.mass_kg
    exact = expm(a * 0.01) @ np.array([x0, v0, const])
    x, xd = predict_hold(g, x0, v0, w, p)
    assert abs(x - exact[0]) < 5e-9  # RK4 at h = 2 ms: 1.5e-9 m
    assert abs(xd - exact[1]) < 1e-6
    fine = estimator_params(m, dt_s=0.01, bandwidth_rad_s=100.0, substeps=10)
    x10, _ = predict_hold(fine, x0, v0, w, p)
    assert abs(x10 - exact[0]) < abs(x - exact[0]) / 10.0  # fourth order: 16x per halving


def test_estimator_error_has_the_designed_eigenvalues():
    g = estimator_params(muscle_set("C"), dt_s=0.01, bandwidth_rad_s=120.0)
    x_op = 0.015
    p_op = muscle_set("C").holding_pressure_pa(x_op)
    phi = _one_step_jacobian(lambda x, xd, w: predict_hold(g, x, xd, w, p_op), x_op)
    err = (np.eye(3) - np.outer([g.l1, g.l2, g.l3], [1.0, 0.0, 0.0])) @ phi
    got = np.sort(np.abs(np.linalg.eigvals(err)))
    want = np.sort([math.exp(-120.0 * 0.01 * r) for r in POLE_SPREAD])
    assert np.allclose(got, want, rtol=1e-4)  # near-repeated poles: placement to ~1e-6


def test_estimator_finds_the_lumped_disturbance_of_a_mismatched_plant():
    """C1 held at 15 mm by the rig NDOBC: the estimate converges to the true w (to 2 %)."""
    ctrl = make_controller("ndobc", preset="rig")
    cfg = PlantConfig(muscle=muscle_set("C1"), coulomb_friction_n=0.0)
    traj = run_closed_loop(
        ctrl, Step(initial_m=0.015, amplitude_m=0.0), cfg, rig=RIG, record_true_disturbance=True, x0_m=0.015
    )
    w_true = traj.disturbance_true_n[-100:].mean()
    w_hat = traj.disturbance_estimate_n[-100:].mean()
    assert abs(w_true) > 0.5  # C1 lacks 10 % of the muscle force, which holds the 8.1 N weight
    assert abs(w_hat - w_true) < 0.02 * abs(w_true)


def test_estimated_lanes_equal_the_scalar_runs_bit_for_bit():
    configs = [PlantConfig(muscle=muscle_set(n)) for n in SETS]
    for kind in ("ndobc", "pid"):
        batch = run_closed_loop_batch(make_controller(kind, preset="rig"), Sine(), configs, rig=RIG, duration_s=2.0)
        for i, cfg in enumerate(configs):
            one = run_closed_loop(make_controller(kind, preset="rig"), Sine(), cfg, rig=RIG, duration_s=2.0)
            assert np.array_equal(batch.x_m[i], one.x_m)
            assert np.array_equal(batch.pressure_cmd_pa[i], one.pressure_cmd_pa)


def test_the_estimator_refuses_an_ndobc_with_its_own_observer_fed_twice():
    with pytest.raises(ValueError, match="Parameter `use_disturbance`"):
        Estimated(NDOBC(Kp=500.0, K=100.0, c1=10.0, c2=60.0), bandwidth_rad_s=100.0, use_disturbance=True)
    with pytest.raises(ValueError, match="Parameter `bandwidth_rad_s`"):
        Estimated(NDOBC(Kp=500.0, K=100.0, use_observer=False), bandwidth_rad_s=-1.0)


# -- stability sees the sensor -------------------------------------------------------------
def test_the_period_map_sees_delay_differencing_and_valve_lag():
    """The 100hz NDOBC is stable in the ideal loop and unstable with each rig effect alone,
    as the rollouts show (the sensing finding of docs/rig.md)."""
    configs = [PlantConfig(muscle=muscle_set(n)) for n in SETS]
    ndobc = make_controller("ndobc")
    ideal = lane_spectral_radii(ndobc, configs, [0.015] * 3)
    assert np.allclose(ideal, [0.3887, 0.6350, 0.7644], atol=1e-4)  # docs/results.md's radii
    late = lane_spectral_radii(ndobc, configs, [0.015] * 3, sensor=Sensor(delay_samples=1))
    differenced = lane_spectral_radii(ndobc, configs, [0.015] * 3, sensor=Sensor(velocity="difference"))
    lagged = lane_spectral_radii(ndobc, [c.replace(valve_time_constant_s=0.01) for c in configs], [0.015] * 3)
    assert (late > 1.5).all() and (differenced > 1.3).all() and (lagged > 1.05).all()
    traj = run_closed_loop(
        make_controller("ndobc"), Sine(), configs[0], sensor=Sensor(delay_samples=1), on_divergence="return"
    )
    assert traj.diverged


def test_the_rig_presets_are_stable_on_c_c1_c2_with_the_rig():
    configs = [RIG.plant_config(PlantConfig(muscle=muscle_set(n))) for n in SETS]
    for kind in ("ndobc", "pid"):
        radii = lane_spectral_radii(make_controller(kind, preset="rig"), configs, [0.015] * 3, sensor=RIG.sensor())
        assert (radii < 1.0).all(), (kind, radii)


# -- the fair PID ---------------------------------------------------------------------------
def test_fair_pid_feedforward_is_the_inverse_model():
    pid = PID(kp=0.0, ki=0.0, kd=0.0, feedforward="model")
    m = muscle_set("C")
    xr, xrd, xrdd = 0.02, 0.03, -0.1
    want = (m.mass_kg * xrdd + m.B0 * xrd + m.K0 * xr + m.weight_n - m.F0) / (m.F1 - m.B1 * xrd - m.K1 * xr)
    assert pid.compute(0.0, xr, xrd, xr, xrd, xrdd) == pytest.approx(want, rel=1e-12)
    with pytest.raises(ValueError, match="Parameter `feedforward`"):
        PID(kp=1.0, ki=0.0, kd=0.0, feedforward="inverse")


def test_fair_pid_tracks_the_sine_to_the_acceptance_floor_and_the_plain_one_is_unchanged():
    configs = [PlantConfig(muscle=muscle_set(n)) for n in SETS]
    fair = run_closed_loop_batch(make_controller("pid"), Sine(), configs)
    plain = run_closed_loop_batch(make_controller("pid-plain"), Sine(), configs)
    fair_rms = [fair.metrics(i).rms_mm for i in range(3)]
    plain_rms = [plain.metrics(i).rms_mm for i in range(3)]
    assert max(fair_rms) <= 0.06  # the floor; measured 0.036-0.044 mm
    assert np.allclose(plain_rms, [0.2365, 0.2353, 0.2376], atol=5e-5)  # PID_GAINS around the constant bias


# -- the start transient ----------------------------------------------------------------------
def test_transient_metrics_on_a_known_signal():
    t = np.arange(0.0, 2.0, 0.01)
    xr = np.full_like(t, 0.015)
    x = 0.015 * (1.0 - np.exp(-5 * t) * np.cos(20 * t))  # overshoots by exp(-5*pi/20) near t = pi/20
    p = np.where(t < 0.05, 6e5, np.where(t < 0.08, 0.0, 2e5))
    tm = transient_metrics(t, x, xr, p, supply_pa=(0.0, 6e5))
    peak = np.max(x[t < 1.0] - 0.015) / 0.015 * 100.0
    assert tm.overshoot_percent == pytest.approx(peak, rel=1e-12)
    tf = np.linspace(0.0, 0.3, 300001)
    continuous = np.max(-np.exp(-5 * tf) * np.cos(20 * tf)) * 100.0  # the analytic peak, sampled finely
    assert continuous - 2.0 < tm.overshoot_percent <= continuous
    assert tm.time_at_limit_s == pytest.approx(0.08, abs=1e-9)  # 5 samples at 600 kPa, 3 at 0
    assert tm.bang_bang and tm.pressure_peak_kpa == 600.0 and tm.pressure_low_kpa == 0.0


def test_the_ideal_profile_keeps_the_seed_start_and_its_results():
    """rig=IDEAL is the loop without a rig, bit for bit: at rest at 0 mm with the valve at 0 Pa."""
    cfg = PlantConfig(muscle=muscle_set("C1"))
    plain = run_closed_loop(make_controller("ndobc"), Sine(), cfg, duration_s=2.0)
    ideal = run_closed_loop(make_controller("ndobc"), Sine(), cfg, duration_s=2.0, rig=IDEAL)
    assert np.array_equal(plain.x_m, ideal.x_m) and np.array_equal(plain.pressure_pa, ideal.pressure_pa)
    assert ideal.x_m[0] == 0.0 and ideal.meta["rig"].startswith("ideal")
    # the rig profile starts at the plant's own equilibrium under set C's holding pressure at 0 mm
    rig = run_closed_loop(make_controller("ndobc", preset="rig"), Sine(), cfg, duration_s=2.0, rig=RIG)
    p0 = muscle_set("C").holding_pressure_pa(0.0)
    assert rig.x_m[0] == pytest.approx(equilibrium_position_m(muscle_set("C1"), p0), abs=1e-15)


def test_a_plant_whose_equilibrium_is_beyond_the_slider_starts_on_the_end_stop():
    """The rig's start on a plant far from the model: its mass rests on the stop it presses on, and
    the run ends in the safety stop at once rather than with an error about the start."""
    import dataclasses

    from pm_mujoco.core.errors import DivergenceError
    from pm_mujoco.core.force_law import equilibrium_position
    from pm_mujoco.core.params import SLIDER_RANGE_M
    from pm_mujoco.core.rig_profile import resting_position_m

    c = muscle_set("C")
    p0 = c.holding_pressure_pa(0.0)
    assert resting_position_m(c, p0) == pytest.approx(0.0, abs=1e-15)  # in range: the equilibrium itself
    low = dataclasses.replace(c, F1=0.7 * c.F1)
    assert resting_position_m(low, p0) == equilibrium_position(low, p0) == pytest.approx(-5.416e-3, rel=1e-3)
    soft = dataclasses.replace(c, F1=0.7 * c.F1, K0=0.4 * c.K0)  # K(p0) <= 0 and F(p0) < M*g: falls
    assert math.isnan(equilibrium_position(soft, p0)) and resting_position_m(soft, p0) == SLIDER_RANGE_M[0]
    lifted = dataclasses.replace(c, F0=300.0)  # F(p0) - M*g = 403 N up on K(p0) = 6 176 N/m: 65 mm
    assert resting_position_m(lifted, p0) == SLIDER_RANGE_M[1]
    with pytest.raises(DivergenceError, match="end stop"):
        run_closed_loop(
            make_controller("ndobc", preset="rig"), Sine(), PlantConfig(muscle=soft), duration_s=1.0, rig=RIG
        )
