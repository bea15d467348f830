"""Issue #3 acceptance: the closed loop at 100 Hz holds the tracking RMS to account.

Scenario (as the seed): controller model set C, plant C/C1/C2, default disturbance
(Coulomb 2 N + viscous 5 N*s/m), 100 Hz zero-order hold over 1 ms RK4, 10 s, metrics over
t >= 1 s. Thresholds are the issue's.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from controllers import make_controller
from pm_mujoco import DivergenceError, PlantConfig, muscle_set
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.design.stability import sampled_data_stability
from pm_mujoco.design.tuning import OPERATING_POINTS_M, corner_radii
from pm_mujoco.sim.rollout import run_closed_loop

SETS = ("C", "C1", "C2")


def _rms(kind, plant_set, reference, **kw):
    traj = run_closed_loop(make_controller(kind, **kw), reference, PlantConfig(muscle=muscle_set(plant_set)))
    return traj.metrics()


@pytest.fixture(scope="module")
def sine_table():
    return {(k, s): _rms(k, s, Sine()) for k in ("ndobc", "ndobc-no-observer", "pid") for s in SETS}


@pytest.mark.parametrize("plant_set", SETS)
def test_ndobc_sine_rms_at_100hz(sine_table, plant_set):
    with_obs = sine_table[("ndobc", plant_set)].rms_mm
    without = sine_table[("ndobc-no-observer", plant_set)].rms_mm
    print(f"{plant_set}: NDOBC {with_obs:.4f} mm, without observer {without:.4f} mm, ratio {without / with_obs:.1f}")
    assert with_obs <= 0.03
    assert without >= 5.0 * with_obs


@pytest.mark.parametrize("plant_set", SETS)
def test_ndobc_beats_fairly_tuned_pid_on_sine(sine_table, plant_set):
    ndobc = sine_table[("ndobc", plant_set)].rms_mm
    pid = sine_table[("pid", plant_set)].rms_mm
    print(f"{plant_set}: PID/NDOBC sine RMS ratio {pid / ndobc:.2f} ({pid:.4f} vs {ndobc:.4f} mm)")
    assert ndobc < pid


@pytest.mark.parametrize("plant_set", ["C1", "C2"])
def test_ndobc_step_final_error(plant_set):
    m = _rms("ndobc", plant_set, Step())
    assert abs(m.final_error_mm) <= 0.001


def test_paper_gains_unstable_at_100hz_and_stable_at_1khz():
    at_100 = sampled_data_stability(make_controller("ndobc", preset="paper", control_rate_hz=100.0))
    at_1k = sampled_data_stability(make_controller("ndobc", preset="paper", control_rate_hz=1000.0))
    assert at_100.spectral_radius > 1.0
    assert at_1k.spectral_radius < 1.0
    with pytest.raises(DivergenceError, match="diverged at t="):
        run_closed_loop(make_controller("ndobc", preset="paper"), Sine())


def test_paper_gains_observer_helps_at_1khz():
    with_obs = run_closed_loop(
        make_controller("ndobc", preset="paper", control_rate_hz=1000.0), Sine(), control_rate_hz=1000.0
    ).metrics()
    without = run_closed_loop(
        make_controller("ndobc-no-observer", preset="paper", control_rate_hz=1000.0),
        Sine(),
        control_rate_hz=1000.0,
    ).metrics()
    assert without.rms_mm >= 5.0 * with_obs.rms_mm


@pytest.mark.parametrize("kind", ["ndobc", "ndobc-no-observer", "pid"])
def test_100hz_designs_stable_on_all_64_corners(kind):
    radii = corner_radii(lambda: make_controller(kind))
    assert len(radii) == 64
    assert max(radii) < 1.0, f"worst radius {max(radii):.4f} at {OPERATING_POINTS_M} m"


def test_slow_mode_matches_continuous_pole_at_1khz():
    """Independent reference: at 1 kHz the sampled loop's slow mode is exp(p*T) of the
    designed continuous closed loop M s^2 + (B0 + c + K) s + (K0 + Kp) = 0 (c: viscous)."""
    ctrl = make_controller("ndobc-no-observer", preset="paper", control_rate_hz=1000.0)
    result = sampled_data_stability(ctrl)
    mp = muscle_set("C")
    c = PlantConfig().viscous_friction_ns_per_m
    poles = np.roots([mp.mass_kg, mp.B0 + c + ctrl.K, mp.K0 + ctrl.Kp])
    slow = float(np.exp(max(poles.real) * 1e-3))
    assert result.spectral_radius == pytest.approx(slow, abs=2e-4)


def test_no_observer_steady_state_equals_static_solution_of_the_seed_equations():
    """Independent reference: plant C1 vs a set-C controller without observer, no friction.

    At rest the plant balances F(P) - K(P) x = M g (seed eq. 1 with xd = xdd = 0) and the law
    gives P = H0/H1 (eq. 24, w_hat = 0, ed = 0). Solving these two equations with brentq gives
    the steady state without any simulation.
    """
    model, plant = muscle_set("C"), muscle_set("C1")
    ctrl = make_controller("ndobc-no-observer")
    xr = 0.015

    def law(x):
        e = x - xr
        h0 = model.K0 * xr + model.weight_n - model.F0 - ctrl.Kp * e
        h1 = model.F1 - model.K1 * x
        return h0 / h1

    def balance(x):
        p = law(x)
        return plant.F0 + plant.F1 * p - (plant.K0 + plant.K1 * p) * x - plant.weight_n

    x_static = brentq(balance, 0.0, 0.045, xtol=1e-15)
    traj = run_closed_loop(ctrl, Step(), PlantConfig(muscle=plant, coulomb_friction_n=0.0))
    assert traj.x_m[-1] == pytest.approx(x_static, abs=1e-9)
    assert abs(x_static - xr) > 1e-5  # the model error really shows without the observer


def _saturating_step(feed_applied: bool):
    ctrl = make_controller("ndobc")
    if not feed_applied:  # the observer then only sees its own (0..600 kPa) command
        ctrl.notify_applied = lambda pressure_pa: None
    config = PlantConfig(pressure_max_pa=2.4e5, coulomb_friction_n=0.0)
    return run_closed_loop(ctrl, Step(amplitude_m=0.03), config, record_true_disturbance=True)


def test_observer_fed_the_applied_pressure_stays_right_under_saturation():
    """The plant's supply (240 kPa) clamps harder than the controller (600 kPa) at the start.

    Fed the pressure actually applied (eq. 17, general form), the estimate equals the true
    lumped disturbance once the transient is over and the step settles; fed its own command
    (what eq. 25 assumes), the estimate is hundreds of newtons off while the plant saturates and
    the mass swings by centimetres.
    """
    good = _saturating_step(feed_applied=True)
    assert np.sum(good.pressure_cmd_pa > good.pressure_pa) >= 1  # it did saturate
    late = good.t_s > 3.0
    gap = np.abs(good.disturbance_estimate_n[late] - good.disturbance_true_n[late])
    assert float(np.max(gap)) < 1e-6
    assert abs(good.error_m[-1]) < 1e-9
    bad = _saturating_step(feed_applied=False)
    saturated = (bad.t_s > 0.1) & (bad.t_s < 0.8)  # the plant holds 240 kPa until about 1 s
    bad_gap = np.abs(bad.disturbance_estimate_n[saturated] - bad.disturbance_true_n[saturated])
    assert float(np.max(bad_gap)) > 100.0  # measured: about 635 N
    assert float(np.max(np.abs(bad.error_m[(bad.t_s > 0.5) & (bad.t_s < 3.0)]))) > 1e-2  # about 17 mm
