"""The closed-loop engine (pm_mujoco.sim.engine): its pieces against independent references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from controllers import NDOBC, PID, ConstantPressure, make_controller
from controllers.vectorized import ControllerLanes
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.sim.engine import (
    CHANNELS,
    BatchLanes,
    PlantLane,
    control_sample,
    control_substeps,
    hold_mean_factor,
    hold_mean_pressure,
    reference_table,
    run_engine,
)
from pm_mujoco.sim.plant import Plant
from pm_mujoco.sim.rollout import run_closed_loop


@pytest.mark.parametrize(("rate_hz", "dt_s", "expected"), [(100.0, 1e-3, 10), (1000.0, 1e-3, 1), (50.0, 5e-4, 40)])
def test_control_substeps_is_the_period_in_physics_steps(rate_hz, dt_s, expected):
    assert control_substeps(rate_hz, dt_s) == expected


@pytest.mark.parametrize(("rate_hz", "dt_s"), [(300.0, 1e-3), (3000.0, 1e-3)])
def test_a_period_that_is_not_a_whole_number_of_steps_is_refused_naming_the_rate(rate_hz, dt_s):
    with pytest.raises(ValueError, match="control_rate_hz"):
        control_substeps(rate_hz, dt_s)


@pytest.mark.parametrize("tau_s", [0.002, 0.01, 0.05])
def test_hold_mean_pressure_is_the_mean_of_the_first_order_valve_over_the_hold(tau_s):
    period_s, chamber_pa, command_pa = 0.01, 1.5e5, 2.3e5
    # Independent reference: the mean of p(t) = cmd + (p0 - cmd)*exp(-t/tau) over [0, T] by quadrature.
    mean, _ = quad(lambda t: command_pa + (chamber_pa - command_pa) * math.exp(-t / tau_s), 0.0, period_s)
    factor = hold_mean_factor(tau_s, period_s)
    assert hold_mean_pressure(chamber_pa, command_pa, factor) == pytest.approx(mean / period_s, rel=1e-12)


def test_hold_mean_factor_without_a_lag_is_zero_and_works_on_arrays():
    assert hold_mean_factor(0.0, 0.01) == 0.0
    factors = hold_mean_factor(np.array([0.0, 0.01]), 0.01)
    assert factors.shape == (2,)
    assert factors[0] == 0.0
    assert factors[1] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-14)  # tau = T: (1 - 1/e)


class _Recorder:
    """A controller stand-in that logs the protocol's calls."""

    disturbance_estimate_n = 0.0

    def __init__(self, command_pa):
        self.command_pa = command_pa
        self.calls = []

    def compute(self, t, x, xd, xr, xrd, xrdd, **kw):
        self.calls.append(("compute", t, x, xd, xr, xrd, xrdd))
        return self.command_pa

    def notify_applied(self, p, **kw):
        self.calls.append(("notify", p))


def test_control_sample_computes_then_clamps_by_the_plant_then_notifies_the_applied_pressure():
    rec = _Recorder(7.0e5)
    p_cmd, p = control_sample(rec, 0.1, 0.01, 0.0, 0.015, 0.0, 0.0, lambda q: min(q, 6.0e5))
    assert (p_cmd, p) == (7.0e5, 6.0e5)
    assert rec.calls == [("compute", 0.1, 0.01, 0.0, 0.015, 0.0, 0.0), ("notify", 6.0e5)]
    # With an observed pressure (a valve lag), the controller is told that one.
    rec = _Recorder(2.0e5)
    control_sample(rec, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, lambda q: q, observed=lambda q: q - 1.0)
    assert rec.calls[-1] == ("notify", 2.0e5 - 1.0)


def test_reference_table_holds_the_scalar_reference_values_of_each_lane():
    refs = [Sine(), Step(), Sine()]
    table = reference_table(refs, 0.01, 50)
    assert table.shape == (3, 50, 3)
    for lane, ref in enumerate(refs):
        for k in (0, 1, 17, 49):
            assert tuple(table[lane, k]) == tuple(ref(k * 0.01))
    assert np.array_equal(table[0], table[2])


def _one_lane(controller, ref, config, nsamples=101, x0_m=0.0):
    return run_engine(controller, PlantLane(Plant(config)), [ref], period_s=0.01, nsub=10, nsamples=nsamples, x0_m=x0_m)


def test_the_holding_pressure_holds_the_mass_where_the_static_balance_says():
    config = PlantConfig(muscle=muscle_set("C"))
    x0_m = 0.015
    p_hold = config.muscle.holding_pressure_pa(x0_m)
    run = _one_lane(ConstantPressure(p_hold), Step(), config, x0_m=x0_m)
    x = run.channels["x_m"][0]
    assert np.max(np.abs(x - x0_m)) < 1e-12
    assert np.all(run.channels["pressure_pa"][0] == p_hold)


def test_the_recorded_channels_are_the_documented_ones_and_the_first_sample_is_the_start():
    run = _one_lane(make_controller("ndobc"), Sine(), PlantConfig())
    assert tuple(run.channels) == CHANNELS
    assert all(v.shape == (1, 101) for v in run.channels.values())
    assert run.channels["x_m"][0, 0] == 0.0
    assert run.lanes.failure is None


def test_one_plant_lane_and_a_batch_of_lanes_give_the_same_run_to_the_bit():
    plants = [muscle_set(name) for name in ("C", "C1", "C2")]
    configs = [PlantConfig(muscle=m) for m in plants]
    refs = [Sine(), Step(), Sine()]
    controller = make_controller("ndobc")
    batch = run_engine(
        ControllerLanes(controller, 3),
        BatchLanes(configs, nthread=1),
        refs,
        period_s=0.01,
        nsub=10,
        nsamples=101,
        x0_m=0.0,
    )
    for lane, (config, ref) in enumerate(zip(configs, refs, strict=True)):
        single = _one_lane(make_controller("ndobc"), ref, config)
        for name in ("x_m", "xd_m_per_s", "pressure_cmd_pa", "pressure_pa", "muscle_force_n"):
            assert np.array_equal(batch.channels[name][lane], single.channels[name][0]), name


def test_a_diverging_loop_is_stopped_like_a_rig_safety_stop():
    # The paper's gains at 100 Hz diverge; the engine stops the lane at an end stop and keeps the samples before it.
    run = _one_lane(make_controller("ndobc", preset="paper"), Step(), PlantConfig(), nsamples=301)
    failure = run.lanes.failure
    assert failure is not None
    assert failure.kind == "end stop"
    assert run.lanes.n_samples < 301


def test_true_disturbance_of_a_pid_is_measured_against_its_own_model():
    """Plant C1 without friction, PID modelled on C1: nothing is left unexplained."""
    plant = PlantConfig(muscle=muscle_set("C1"), coulomb_friction_n=0.0, viscous_friction_ns_per_m=0.0)
    pid = PID(kp=5e6, ki=3.9e8, kd=5.7e4, model=muscle_set("C1"))
    traj = run_closed_loop(pid, Sine(), plant, duration_s=2.0, record_true_disturbance=True)
    assert pid.model == muscle_set("C1")
    assert np.max(np.abs(traj.disturbance_true_n)) < 1e-9
    ndobc = NDOBC(muscle_set("C1"), Kp=775.41, K=110.454, c1=10.0, c2=75.5571)
    same = run_closed_loop(ndobc, Sine(), plant, duration_s=2.0, record_true_disturbance=True)
    assert np.max(np.abs(same.disturbance_true_n)) < 1e-9
