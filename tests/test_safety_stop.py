"""The safety stop sees an end stop reached inside a held period, and says what kind of stop it was.

The scenario: at 10 Hz control (100 physics steps per hold), the mass is kicked upward at
2 m/s from a hold at 30 mm. Stepped without a check it reaches 50.5 mm (past the 49.5 mm
safety margin of the 50 mm end stop) about 15 ms into the hold and is back at 25.9 mm when
the hold ends: checking only at the control samples, as the engine did before, misses it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import ConstantPressure, Controller, make_controller
from pm_mujoco.core.errors import DIVERGENCE_KINDS, DivergenceError
from pm_mujoco.core.params import SLIDER_RANGE_M, PlantConfig
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.sim.engine import END_STOP_MARGIN_M, BatchLanes
from pm_mujoco.sim.plant import Plant
from pm_mujoco.sim.rollout import run_closed_loop

LOW, HIGH = SLIDER_RANGE_M[0] + END_STOP_MARGIN_M, SLIDER_RANGE_M[1] - END_STOP_MARGIN_M
X0_M, KICK_M_PER_S, STEPS = 0.030, 2.0, 100


def _plain_hold(plant: Plant) -> np.ndarray:
    xs = []
    for _ in range(STEPS):
        plant.step(1)  # one physics step, never stopped early
        xs.append(plant.x_m)
    return np.array(xs)


def _kicked(plant: Plant) -> None:
    plant.reset(x0_m=X0_M, xd0_m_per_s=KICK_M_PER_S)
    plant.set_pressure(plant.config.muscle.holding_pressure_pa(X0_M))


def test_the_scenario_really_hits_and_leaves_within_one_hold():
    plant = Plant(PlantConfig())
    _kicked(plant)
    xs = _plain_hold(plant)
    assert xs.max() >= HIGH and LOW < xs[-1] < HIGH


@pytest.mark.parametrize("backend", ["native", "hook"])
def test_plant_hold_stops_at_the_first_step_past_the_band(backend):
    plain = Plant(PlantConfig(), backend)
    _kicked(plain)
    xs = _plain_hold(plain)
    first = int(np.argmax(xs >= HIGH))
    plant = Plant(PlantConfig(), backend)
    _kicked(plant)
    assert plant.hold(STEPS, LOW, HIGH) is True
    assert plant.x_m == xs[first] and plant.time_s == pytest.approx((first + 1) * 1e-3)
    quiet = Plant(PlantConfig(), backend)
    quiet.reset(x0_m=X0_M)
    quiet.set_pressure(quiet.config.muscle.holding_pressure_pa(X0_M))
    assert quiet.hold(STEPS, LOW, HIGH) is False and quiet.time_s == pytest.approx(0.1)


def test_batch_lanes_fail_a_lane_at_the_step_it_leaves_the_band():
    config = PlantConfig()
    lanes = BatchLanes([config, config], nthread=1)
    lanes.reset(np.array([X0_M, X0_M]), np.array([KICK_M_PER_S, 0.0]))
    lanes.apply(np.full(2, config.muscle.holding_pressure_pa(X0_M)))
    lanes.hold(STEPS, LOW, HIGH)
    plant = Plant(config)
    _kicked(plant)
    plant.hold(STEPS, LOW, HIGH)  # stops at the first step past the band
    assert lanes.alive.tolist() == [False, True]
    assert lanes.failure_time_s[0] == pytest.approx(plant.time_s) and lanes.failure_time_s[0] < 0.05
    assert f"x={plant.x_m * 1e3:.3f} mm" in lanes.messages[0] and ": end stop: " in lanes.messages[0]
    x, _ = lanes.read()
    assert LOW < x[1] < HIGH and lanes.messages[1] is None  # the other lane held its whole period


class _Kick(Controller):
    """Holds 30 mm; at sample 1 the test's plant gets a 2 m/s upward kick (a bump on the rig)."""

    def __init__(self, plant: Plant) -> None:
        super().__init__(dt_s=0.1, name="kick")
        self.inner = ConstantPressure.holding(x_m=X0_M, dt_s=0.1)
        self.plant, self.k = plant, 0

    def reset(self) -> None:
        super().reset()
        self.inner.reset()
        self.k = 0

    def compute(self, t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2) -> float:
        if self.k == 1:
            self.plant.data.qvel[0] = KICK_M_PER_S
        self.k += 1
        return self._finish(self.inner.compute(t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2))


@pytest.mark.parametrize("backend", ["native", "hook"])
def test_closed_loop_reports_an_end_stop_reached_and_left_within_one_hold(backend):
    plant = Plant(PlantConfig(), backend)
    with pytest.raises(DivergenceError) as info:
        run_closed_loop(
            _Kick(plant),
            Step(amplitude_m=0.0, initial_m=X0_M),
            plant=plant,
            control_rate_hz=10.0,
            duration_s=1.0,
            x0_m=X0_M,
        )
    err = info.value
    assert err.kind == "end stop" and ": end stop: " in str(err)
    assert 0.1 < err.time_s < 0.13 and err.x_m >= HIGH
    traj = run_closed_loop(
        _Kick(plant),
        Step(amplitude_m=0.0, initial_m=X0_M),
        plant=plant,
        control_rate_hz=10.0,
        duration_s=1.0,
        x0_m=X0_M,
        on_divergence="return",
    )
    assert traj.diverged and traj.t_s.size == 2  # the samples before the failing period


def test_kinds_of_divergence():
    assert DIVERGENCE_KINDS == ("end stop", "non-finite state", "MuJoCo instability")
    with pytest.raises(ValueError, match="`kind`"):
        DivergenceError("x", 0.0, 0.0, 0.0, "oops")
    plant = Plant(PlantConfig())
    plant.data.qvel[0] = math.nan
    with pytest.raises(DivergenceError) as info:
        plant.step()
    assert info.value.kind == "non-finite state"
    plant.reset()
    plant.data.qvel[0] = 1e30
    with pytest.raises(DivergenceError) as info:
        plant.step()
    assert info.value.kind == "MuJoCo instability"


def test_each_failing_lane_of_a_batch_carries_its_own_message():
    from pm_mujoco.sim.batch import run_closed_loop_batch

    result = run_closed_loop_batch(
        make_controller("ndobc", preset="paper"),
        [Sine(), Step(), Sine(offset_m=0.02)],
        n=3,
        duration_s=1.0,
    )
    assert result.diverged.sum() >= 2
    failed = [m for m in result.divergence if m is not None]
    assert len(set(failed)) == len(failed)  # each lane's own time and state
    for i, message in enumerate(result.divergence):
        if message is not None:
            assert f"t={result.divergence_time_s[i]:.3f} s" in message and ": end stop: " in message


def test_observers_are_told_the_mean_chamber_pressure_of_the_hold():
    """hold_mean_pressure against the valve MuJoCo simulates: the mean of act over the hold's
    substeps (Simpson's rule at 0.1 ms) for a 10 ms lag, from 100 kPa towards 300 kPa."""
    from pm_mujoco.sim.engine import hold_mean_factor, hold_mean_pressure

    config = PlantConfig(valve_time_constant_s=0.010, timestep_s=1e-4)
    plant = Plant(config)
    plant.reset(x0_m=0.0, pressure0_pa=1.0e5)
    plant.set_pressure(3.0e5)
    act = [plant.pressure_pa]
    for _ in range(100):
        plant.step(1)
        act.append(plant.pressure_pa)
    from scipy.integrate import simpson

    simulated = simpson(act, dx=1e-4) / 0.01
    predicted = hold_mean_pressure(1.0e5, 3.0e5, hold_mean_factor(0.010, 0.01))
    assert predicted == pytest.approx(simulated, rel=1e-6)
    assert hold_mean_factor(0.0, 0.01) == 0.0  # no lag: the command
    lanes = hold_mean_pressure(np.array([1e5, 2e5]), 3e5, hold_mean_factor(np.array([0.01, 0.0]), 0.01))
    assert lanes[0] == predicted and lanes[1] == 3e5


def test_a_hold_inside_the_band_equals_a_plain_step():
    """Stepping singly (to see the band) gives ``mj_step(nstep)``'s state bit for bit when nothing is hit."""
    a, b = Plant(PlantConfig()), Plant(PlantConfig())
    for p in (a, b):
        p.reset(x0_m=0.015)
        p.set_pressure(2.1e5)
    a.hold(10, LOW, HIGH)
    b.step(10)
    assert a.x_m == b.x_m and a.xd_m_per_s == b.xd_m_per_s and a.time_s == b.time_s
