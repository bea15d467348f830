"""Fixes found in review (each test failed on the code before its fix)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import NDOBC, PID, make_controller
from controllers.vectorized import ControllerLanes
from pm_mujoco import PlantConfig, muscle_set
from pm_mujoco.core.params import MuscleParams, check_seed
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.sim.plant import Plant
from pm_mujoco.sim.rollout import run_closed_loop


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


def test_generator_seed_is_refused_clearly():
    from pm_mujoco.envs import suite

    with pytest.raises(ValueError, match=r"Parameter `random`: a numpy.random.Generator is not accepted"):
        suite.load("sine", task_kwargs={"random": np.random.default_rng(0)})
    assert check_seed("seed", np.random.RandomState(1)) is not None
    env = suite.load("sine", task_kwargs={"random": np.random.RandomState(0), "time_limit": 0.05})
    env.reset()


@pytest.mark.parametrize("kind", ["ndobc", "pid"])
def test_nan_from_the_law_is_a_value_error(kind):
    ctrl = make_controller(kind)
    huge = 1e308
    with pytest.raises(ValueError, match="pressure law gave NaN"):
        for _ in range(3):
            ctrl.compute(0.0, huge, -huge, -huge, huge, huge)
    lanes = ControllerLanes(make_controller(kind), 2)
    with pytest.raises(ValueError, match="pressure law gave NaN at lane"):
        for _ in range(3):
            lanes.compute(0.0, np.full(2, huge), np.full(2, -huge), -huge, huge, huge)


def test_reading_the_muscle_force_does_not_change_the_hook():
    """``Plant.muscle_force_n`` is read-only: reading it between steps leaves the run as it was."""
    c = muscle_set("C")
    model = MuscleParams(F0=c.F0, F1=c.F1, K0=c.K0, K1=c.K1, B0=c.B0, B1=c.B1, B0d=2.0 * c.B0, B1d=0.5 * c.B1)
    config = PlantConfig(muscle=model, valve_time_constant_s=0.02)

    def run(read: bool) -> np.ndarray:
        plant = Plant(config, "hook")
        rows = []
        for k in range(150):
            plant.set_pressure(2.2e5 + 6e4 * math.sin(0.3 * k))
            for _ in range(10):
                plant.step()
                if read:
                    for _ in range(3):
                        plant.muscle_force_n  # noqa: B018 - the read under test
            rows.append((plant.x_m, plant.xd_m_per_s, plant._hook.mode))
        return np.array(rows)

    assert np.array_equal(run(False), run(True))
    # and the read itself changes nothing: a falling command after a rise, before any step
    plant = Plant(config, "hook")
    plant.set_pressure(3e5)
    plant.step(20)
    plant.set_pressure(1e5)
    mode = plant._hook.mode
    plant.muscle_force_n  # noqa: B018 - the read under test
    assert plant._hook.mode == mode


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


def test_tuning_counts_each_rejected_candidate_once(monkeypatch):
    """A candidate rejected under 0.95 and ranked again under 0.90 counts once.

    A one-gain stand-in problem: cost ``|a - 1|``, the start ``a = 1`` has radius 0.93 (so
    it drops out under 0.90), and the verification rejects every candidate closer than
    0.0008 to 1. Under 0.95 the six candidates Nelder-Mead evaluates are all verified and
    rejected; under 0.90 two of them are ranked again (the code before counted 8) before a
    new one passes.
    """
    from pm_mujoco.design import tuning

    class Fake:
        def __init__(self, a):
            self.a = a

    failed = set()

    def rollouts(make, stop_at_divergence=False, references=(), **where):
        a = make().a
        ok = abs(a - 1.0) >= 0.0008
        if not ok:
            failed.add(a)
        return [("sine", "c", not ok, 0.01 if ok else math.nan), ("step", "c", not ok, 0.001 if ok else math.nan)]

    monkeypatch.setattr(
        tuning, "corner_radii", lambda make, chord=None, model=None, rig=None, **kw: [0.93 if make().a == 1.0 else 0.5]
    )
    monkeypatch.setattr(tuning, "scenario_cost", lambda make, **where: abs(make().a - 1.0))
    monkeypatch.setattr(tuning, "corner_rollouts", rollouts)
    result = tuning.tune(
        lambda g: Fake(g["a"]), {"a": 1.0}, max_evaluations=6, max_verifications=6, radius_limits=(0.95, 0.90)
    )
    assert result.radius_limit == 0.90 and abs(result.gains["a"] - 1.0) >= 0.0008
    assert result.rejected == len(failed) == 6
