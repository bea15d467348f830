"""The realistic physics profile in the simulator (pm_mujoco.core.physics, pm_mujoco.sim.engine)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controllers.pid import PID
from pm_mujoco.core import chamber, force_law, hysteresis
from pm_mujoco.core.params import PlantConfig
from pm_mujoco.core.physics import ChamberLanes, RealisticPhysics, physics_profile
from pm_mujoco.core.references import Sine
from pm_mujoco.core.rig_profile import RIG, Rig, equilibrium_position_m
from pm_mujoco.sim.batch import run_closed_loop_batch
from pm_mujoco.sim.engine import PlantLane
from pm_mujoco.sim.plant import Plant
from pm_mujoco.sim.rollout import run_closed_loop

#: Valve set points [Pa gauge], one every 0.2 s: inside the band where set C's K(P) > 0.
COMMANDS = (2.2e5, 1.0e5, 2.25e5, 6.0e4, 1.8e5, 2.0e5, 1.2e5, 2.2e5, 0.0, 1.6e5)


def test_matches_an_independent_solve_ivp_integration():
    """2 s of valve steps: MuJoCo + the engine's chamber against scipy on the same equations.

    The equations (:mod:`pm_mujoco.core.physics`): on each physics step the muscle force uses the
    chamber's gauge pressure and the hysteretic force at the step's start, the regulator's
    opening is held, and mechanics and chamber pressure are integrated together.
    """
    physics = RealisticPhysics()
    config = PlantConfig(coulomb_friction_n=0.0)  # MuJoCo's friction loss is a constraint, not an ODE term
    muscle, params, hyst = config.muscle, physics.chamber, physics.hysteresis
    dt = config.timestep_s
    p0 = 1.5e5
    x0 = equilibrium_position_m(muscle, p0)
    lane = PlantLane(Plant(config), physics)
    lane.reset(x0, p0)

    # The reference state: x, xd, absolute pressure; its own regulator and hysteresis states.
    y = np.array([x0, 0.0, params.atmosphere_pa + p0])
    integral, h_state = 0.0, hysteresis.initial_state(hyst, p0)
    h_force = 0.0
    c_visc = config.viscous_friction_ns_per_m
    err_x = err_p = 0.0
    x_seen, p_seen = [], []
    for k in range(2000):
        command = COMMANDS[k // 200]
        lane.apply(command)
        lane.hold(1, -math.inf, math.inf)

        opening, integral = chamber.regulator_opening(params, command, y[2], integral, dt)
        p_force = min(max(y[2] - params.atmosphere_pa, config.pressure_min_pa), config.pressure_max_pa)

        def rhs(_t, s, opening=opening, p_force=p_force, h_force=h_force):
            f = force_law.muscle_force(muscle, p_force, s[0], s[1]) + h_force - c_visc * s[1]
            p_dot = chamber.pressure_rate_pa_per_s(params, s[2], opening, s[0], s[1])
            return [s[1], (f - muscle.weight_n) / muscle.mass_kg, p_dot]

        sol = solve_ivp(rhs, (k * dt, (k + 1) * dt), y, method="DOP853", rtol=1e-12, atol=[1e-14, 1e-12, 1e-6])
        y = sol.y[:, -1]
        gauge = y[2] - params.atmosphere_pa
        h_state = hysteresis.update_state(hyst, h_state, gauge)
        h_force = hysteresis.hysteresis_force_n(hyst, h_state, gauge)

        x_mj, p_mj = lane.plant.x_m, lane._chamber.pressure_pa
        err_x = max(err_x, abs(x_mj - y[0]))
        err_p = max(err_p, abs(p_mj - y[2]) / y[2])
        x_seen.append(x_mj)
        p_seen.append(p_mj - params.atmosphere_pa)
    # The run moves: centimetres of travel, the chamber over most of its range, the hysteresis engaged.
    assert np.ptp(x_seen) > 0.02 and -0.01 < min(x_seen) and max(x_seen) < 0.05
    assert min(p_seen) < 2e4 and max(p_seen) > 2.2e5
    assert abs(lane._chamber.hysteresis_n) > 0.3 * hyst.width_n
    assert err_p <= 1e-6, err_p
    assert err_x <= 1e-7, err_x


def test_command_is_a_set_point_and_the_chamber_lags():
    """A 0 -> 300 kPa command: the chamber takes tens of milliseconds; the seed's pressure is instant."""
    lane = PlantLane(Plant(PlantConfig()), RealisticPhysics(hysteresis=None))
    lane.reset(0.0, 0.0)
    assert lane.apply(7e5) == 6e5  # the supply limit clamps the set point
    lane.apply(3e5)
    lane.hold(10, -math.inf, math.inf)
    after_10ms = lane.chamber_pressure()
    assert 5e4 < after_10ms < 1.5e5  # valve-limited: about 8 MPa/s at full opening
    for _ in range(30):  # the muscle runs to its end stop; the regulator's integral settles at 10 rad/s
        lane.hold(10, -math.inf, math.inf)
    assert lane.chamber_pressure() == pytest.approx(3e5, abs=1e3)
    assert lane.plant.commanded_pressure_pa == lane.chamber_pressure()  # the muscle sees the chamber


def test_batch_lanes_equal_scalar_runs_to_the_bit():
    physics = RealisticPhysics()
    rig = Rig(equilibrium_start=True)
    ref = Sine(amplitude_m=0.003, omega_rad_s=2.0, offset_m=0.012)
    configs = [PlantConfig(), PlantConfig(coulomb_friction_n=1.0), PlantConfig(viscous_friction_ns_per_m=20.0)]
    gains = {"kp": 2e5, "ki": 1e6, "kd": 2e3}
    batch = run_closed_loop_batch(PID(**gains), ref, configs, duration_s=1.0, physics=physics, rig=rig, nthread=1)
    for i, c in enumerate(configs):
        one = run_closed_loop(PID(**gains), ref, c, duration_s=1.0, physics=physics, rig=rig, on_divergence="return")
        assert np.array_equal(batch.x_m[i, : one.x_m.size], one.x_m)
        assert np.array_equal(batch.muscle_force_n[i, : one.x_m.size], one.muscle_force_n)
    assert batch.meta[0]["physics"]["physics"] == "realistic"


def test_seed_profile_is_the_default_and_unchanged():
    ref = Sine()
    seed = run_closed_loop(PID(kp=1e6, ki=2e7, kd=1e4), ref, duration_s=0.5)
    explicit = run_closed_loop(PID(kp=1e6, ki=2e7, kd=1e4), ref, duration_s=0.5, physics="seed")
    realistic = run_closed_loop(
        PID(kp=1e6, ki=2e7, kd=1e4), ref, duration_s=0.5, physics="realistic", on_divergence="return"
    )
    assert np.array_equal(seed.x_m, explicit.x_m)
    assert "physics" not in seed.meta
    assert realistic.meta["physics"]["physics"] == "realistic"
    assert not np.array_equal(seed.x_m[:10], realistic.x_m[:10])


def test_profile_checks():
    assert physics_profile("seed") is None and physics_profile(None) is None
    assert isinstance(physics_profile("realistic"), RealisticPhysics)
    with pytest.raises(ValueError, match="Parameter `physics`"):
        physics_profile("fancy")
    with pytest.raises(ValueError, match="Parameter `physics`"):
        PlantLane(Plant(PlantConfig(valve_time_constant_s=0.01)), RealisticPhysics())
    with pytest.raises(ValueError, match="Parameter `hysteresis`"):
        RealisticPhysics(hysteresis=3.0)


def test_chamber_lanes_floats_and_arrays_agree():
    physics = RealisticPhysics()
    scalar = [ChamberLanes(physics, 1e-3) for _ in range(3)]
    vector = ChamberLanes(physics, 1e-3)
    p0 = np.array([0.0, 1e5, 3e5])
    vector.reset(p0)
    for i, s in enumerate(scalar):
        s.reset(float(p0[i]))
    rng = np.random.default_rng(0)
    for _ in range(100):
        vector.command_pa = rng.uniform(0, 6e5, 3)
        x0, v0, x1, v1 = (rng.uniform(-0.01, 0.05, 3) for _ in range(4))
        vector.before_step()
        vector.after_step(x0, v0, x1, v1)
        for i, s in enumerate(scalar):
            s.command_pa = float(vector.command_pa[i])
            s.before_step()
            s.after_step(float(x0[i]), float(v0[i]), float(x1[i]), float(v1[i]))
            assert s.pressure_pa == vector.pressure_pa[i]
            assert s.hysteresis_n == vector.hysteresis_n[i]


def test_hook_path_equals_native():
    """The Python force hook carries the realistic profile too; with one damping set it equals the native path."""
    ref = Sine(amplitude_m=0.003, omega_rad_s=2.0, offset_m=0.012)
    rig = Rig(equilibrium_start=True)
    runs = [
        run_closed_loop(PID(kp=2e5, ki=1e6, kd=2e3), ref, duration_s=0.5, backend=b, physics="realistic", rig=rig)
        for b in ("native", "hook")
    ]
    assert np.ptp(runs[0].x_m) > 2e-4  # it moves
    assert np.array_equal(runs[0].x_m, runs[1].x_m)
    assert np.array_equal(runs[0].muscle_force_n, runs[1].muscle_force_n)


def test_chamber_and_hysteresis_alone(tmp_path):
    """The per-part profiles: ``chamber`` is the chamber without the hysteresis force; ``hysteresis``
    is the seed's instant pressure with the hysteresis force on top."""
    assert physics_profile("chamber") == RealisticPhysics(hysteresis=None)
    assert physics_profile("hysteresis") == RealisticPhysics(chamber=None)
    assert [physics_profile(p).name for p in ("realistic", "chamber", "hysteresis")] == [
        "realistic",
        "chamber",
        "hysteresis",
    ]
    with pytest.raises(ValueError, match="Parameter `chamber`"):
        RealisticPhysics(chamber=None, hysteresis=None)
    with pytest.raises(ValueError, match=r"Parameter `physics`: 'hysteresis' .* takes no valve lag"):
        run_closed_loop(PID(kp=1e6, ki=2e7, kd=1e4), Sine(), duration_s=0.1, physics="hysteresis", rig=RIG)
    pid = {"kp": 1e6, "ki": 2e7, "kd": 1e4}
    ref = Sine()
    seed = run_closed_loop(PID(**pid), ref, duration_s=0.5)
    hyst = run_closed_loop(PID(**pid), ref, duration_s=0.5, physics="hysteresis")
    cham = run_closed_loop(PID(**pid), ref, duration_s=0.5, physics="chamber", on_divergence="return")
    # hysteresis alone: the muscle gets the command at once (the chamber channel is the applied pressure)
    gap = np.abs(hyst.chamber_pressure_pa[1:] - hyst.pressure_pa[:-1])
    assert np.max(gap) < 1e-6  # [Pa]: (atmosphere + command) - atmosphere, rounded
    assert seed.chamber_pressure_pa is None and hyst.meta["physics"]["chamber"] is None
    header = hyst.to_csv(tmp_path / "h.csv").read_text().splitlines()[0].split(",")
    assert header[-1] == "chamber_pressure_pa"
    assert "chamber_pressure_pa" not in seed.to_csv(tmp_path / "s.csv").read_text()
    # the same first sample; after it, the hysteresis force moves the mass off the seed's path
    assert hyst.x_m[0] == seed.x_m[0] and np.max(np.abs(hyst.x_m - seed.x_m)) > 1e-5
    # the chamber alone lags the set point and has no hysteresis force
    lane = PlantLane(Plant(PlantConfig()), physics_profile("chamber"))
    lane.reset(0.0, 1e5)
    lane.apply(3e5)
    lane.hold(10, -math.inf, math.inf)
    assert 1e5 < lane.chamber_pressure() < 2.5e5 and lane.muscle_force(0.0, 0.0) == lane.plant.muscle_force_n
    assert (
        cham.meta["physics"]["hysteresis"] is None and np.max(np.abs(cham.chamber_pressure_pa - cham.pressure_pa)) > 1e3
    )
