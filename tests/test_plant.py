"""The simulated rig (pm_mujoco.sim.plant, pm_mujoco.sim.hook): force paths, scoping, limits, divergence."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pm_mujoco
from pm_mujoco.core import force_law
from pm_mujoco.core.errors import DivergenceError
from pm_mujoco.core.force_law import DEFLATING, INFLATING
from pm_mujoco.core.params import MuscleParams, PlantConfig, muscle_set
from pm_mujoco.sim.model import build_model
from pm_mujoco.sim.plant import Plant

HOLD_STEPS = 10  # pressure updated every 10 ms, physics at 1 ms


def sine_profile(t: float) -> float:
    """A varying pressure [Pa]: 140..290 kPa."""
    return 2e5 + 6e4 * math.sin(2 * t) + 3e4 * math.sin(7 * t)


def low_profile(t: float) -> float:
    """20..300 kPa, fast: on the way down F(P) - K(P)*x goes well below zero (tension-only clip)."""
    return 1.6e5 + 1.4e5 * math.sin(5 * t)


def mild_profile(t: float) -> float:
    """145..235 kPa: the mass stays between 1 and 28 mm, away from the end stops."""
    return 1.9e5 + 3e4 * math.sin(2 * t) + 1.5e4 * math.sin(7 * t)


def run(plant: Plant, profile, duration_s: float, hold: int = HOLD_STEPS) -> np.ndarray:
    """Reset, then hold ``profile`` piecewise constant; return rows (t, x, xd, P) after each hold."""
    plant.reset()
    rows = []
    dt = plant.config.timestep_s
    for k in range(round(duration_s / (hold * dt))):
        p = plant.set_pressure(profile(k * hold * dt))
        plant.step(hold)
        rows.append((plant.time_s, plant.x_m, plant.xd_m_per_s, p))
    return np.array(rows)


def max_dx(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a[:, 1] - b[:, 1])))


@pytest.fixture(autouse=True)
def _no_global_callback():
    """Every test starts and must end with no MuJoCo control callback installed."""
    assert mujoco.get_mjcb_control() is None
    yield
    installed = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(None)
    assert installed is None, "a test left a global control callback installed"


# -- hook vs native -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("label", "config", "profile"),
    [
        ("default", PlantConfig(), sine_profile),
        ("valve lag", PlantConfig(valve_time_constant_s=0.02), sine_profile),
        ("tension only", PlantConfig(tension_only=True), low_profile),
    ],
)
def test_hook_equals_native(label, config, profile):
    hook = run(Plant(config, "hook"), profile, 10.0)
    native = run(Plant(config, "native"), profile, 10.0)
    assert len(hook) == 1000 and hook[-1, 0] == pytest.approx(10.0, abs=1e-9)
    assert np.ptp(native[:, 1]) > 0.01  # a trajectory worth comparing (tens of mm)
    diff = max_dx(hook, native)
    print(f"{label}: hook vs native max |dx| = {diff:.3e} m")
    assert diff <= 1e-9
    # The force law is ordered as MuJoCo's affine actuator evaluates it: bit-identical.
    assert np.array_equal(hook, native)


def test_tension_only_clip_is_exercised():
    """Guard for the tension-only comparison: the clip really acts on that profile."""
    mp = MuscleParams()
    plant = Plant(PlantConfig(tension_only=True), "hook")
    unclipped, forces = [], []
    for k in range(1000):
        plant.set_pressure(low_profile(k * 0.01))
        for _ in range(HOLD_STEPS):
            plant.step()
            unclipped.append(force_law.muscle_force(mp, plant.pressure_pa, plant.x_m, plant.xd_m_per_s))
            forces.append(plant.muscle_force_n)
    unclipped, forces = np.array(unclipped), np.array(forces)
    assert np.sum(unclipped < -1.0) > 100 and unclipped.min() < -50.0  # often well below zero
    assert forces.min() == 0.0 and forces.max() > 100.0  # the clipped force never pulls down
    assert np.array_equal(forces, np.maximum(unclipped, 0.0))
    plain = run(Plant(PlantConfig(), "native"), low_profile, 10.0)
    clipped = run(Plant(PlantConfig(tension_only=True), "native"), low_profile, 10.0)
    assert max_dx(plain, clipped) > 0.01  # clipping changes the motion by more than 10 mm


# -- the hook writes the force law ------------------------------------------------------------------


@pytest.mark.parametrize("config", [PlantConfig(), PlantConfig(valve_time_constant_s=0.03, tension_only=True)])
def test_hook_force_equals_force_law(config):
    plant = Plant(config, "hook")
    mp = config.muscle
    checked = 0
    for k in range(200):
        plant.set_pressure(low_profile(k * 0.01))
        for _ in range(HOLD_STEPS):
            plant.step()
            expected = force_law.muscle_force(
                mp, plant.pressure_pa, plant.x_m, plant.xd_m_per_s, tension_only=config.tension_only
            )
            assert plant.muscle_force_n == expected
            plant.forward()  # the hook writes the force of the current state to qfrc_applied
            assert plant.data.qfrc_applied[0] == expected
            assert plant.data.actuator_force[0] == 0.0  # the actuator only carries the pressure
            checked += 1
    assert checked == 2000


def test_native_force_equals_force_law():
    plant = Plant(PlantConfig(valve_time_constant_s=0.03), "native")
    mp = plant.config.muscle
    worst = 0.0
    for k in range(200):
        plant.set_pressure(sine_profile(k * 0.01))
        plant.step(HOLD_STEPS)
        plant.forward()
        expected = force_law.muscle_force(mp, plant.pressure_pa, plant.x_m, plant.xd_m_per_s)
        worst = max(worst, abs(plant.data.actuator_force[0] - expected))
        assert plant.muscle_force_n == expected
        assert plant.data.sensor("muscle_force").data[0] == plant.data.actuator_force[0]
    assert worst <= 1e-11


ASYM = MuscleParams(B0d=2.0 * MuscleParams().B0, B1d=0.5 * MuscleParams().B1)


def _check_mode(plant: Plant, mode: int) -> None:
    assert plant._hook.mode == mode
    plant.forward()
    written = plant.data.qfrc_applied[0]
    p, x, xd = plant.pressure_pa, plant.x_m, plant.xd_m_per_s
    right = force_law.muscle_force(ASYM, p, x, xd, mode)
    wrong = force_law.muscle_force(ASYM, p, x, xd, -mode)
    assert written == right
    assert abs(written - wrong) > 0.05  # the two damping sets differ noticeably here


def test_inflation_and_deflation_damping_no_lag():
    plant = Plant(PlantConfig(muscle=ASYM), "hook")
    p0 = ASYM.holding_pressure_pa(0.015)
    plant.reset(x0_m=0.015, pressure0_pa=p0)
    plant.set_pressure(p0 + 3e4)  # rising: inflation set
    plant.step(10)
    assert plant.xd_m_per_s > 0.005
    _check_mode(plant, INFLATING)
    plant.set_pressure(p0 - 3e4)  # falling: deflation set
    plant.step(10)
    assert plant.xd_m_per_s < -0.005
    _check_mode(plant, DEFLATING)
    plant.set_pressure(p0 - 3e4)  # unchanged: keeps the last mode
    plant.step(5)
    _check_mode(plant, DEFLATING)
    plant.set_pressure(p0)
    plant.step(5)
    _check_mode(plant, INFLATING)


def test_inflation_and_deflation_damping_with_valve_lag():
    plant = Plant(PlantConfig(muscle=ASYM, valve_time_constant_s=0.02), "hook")
    p0 = ASYM.holding_pressure_pa(0.015)
    plant.reset(x0_m=0.015, pressure0_pa=p0)
    plant.set_pressure(p0 + 3e4)
    plant.step(15)
    assert plant.pressure_pa < plant.commanded_pressure_pa  # chamber still filling
    _check_mode(plant, INFLATING)
    plant.set_pressure(p0 - 3e4)
    plant.step(15)
    assert plant.pressure_pa > plant.commanded_pressure_pa  # chamber still venting
    _check_mode(plant, DEFLATING)


def test_asymmetric_hook_matches_independent_ode():
    """The hook with separate inflation/deflation damping against scipy, mode per 10 ms hold."""
    cfg = PlantConfig(muscle=ASYM, coulomb_friction_n=0.0, viscous_friction_ns_per_m=0.0)
    plant = Plant(cfg, "hook")
    sim = run(plant, mild_profile, 1.5)
    assert np.ptp(sim[:, 1]) > 0.01 and 0.0 < sim[:, 1].min() and sim[:, 1].max() < 0.045
    y, mode, previous, err = np.array([0.0, 0.0]), INFLATING, cfg.pressure_min_pa, 0.0
    modes = set()
    for k, (t_end, x_mj, _xd, p) in enumerate(sim):
        mode = force_law.damping_mode(p - previous, mode)
        previous = p
        modes.add(mode)

        def rhs(_t, s, p=p, mode=mode):
            f = force_law.muscle_force(ASYM, p, s[0], s[1], mode)
            return [s[1], (f - ASYM.weight_n) / ASYM.mass_kg]

        sol = solve_ivp(rhs, (k * 0.01, t_end), y, method="DOP853", rtol=1e-11, atol=1e-13)
        y = sol.y[:, -1]
        err = max(err, abs(x_mj - y[0]))
    assert modes == {INFLATING, DEFLATING}
    assert err <= 1e-6
    # The deflation set matters on this run: the symmetric plant ends up elsewhere.
    sym = run(Plant(cfg.replace(muscle=MuscleParams()), "hook"), mild_profile, 1.5)
    assert max_dx(sim, sym) > 1e-4


# -- scoping of the global callback ----------------------------------------------------------------


def test_no_callback_left_installed():
    plant = Plant(PlantConfig(), "hook")
    assert mujoco.get_mjcb_control() is None
    plant.set_pressure(2e5)
    plant.step(5)
    assert mujoco.get_mjcb_control() is None
    plant.forward()
    assert mujoco.get_mjcb_control() is None
    assert plant.x_m > 0.0  # it did move up


def test_hook_restores_a_previous_callback():
    calls = []

    def other(m, d):
        calls.append(d.time)

    plant = Plant(PlantConfig(), "hook")  # compiled first: compiling fails under a Python callback
    mujoco.set_mjcb_control(other)
    try:
        plant.set_pressure(2e5)
        plant.step(3)
        assert mujoco.get_mjcb_control() is other
        assert calls == []  # the other callback never saw this plant's model
        assert plant.muscle_force_n != 0.0
    finally:
        mujoco.set_mjcb_control(None)


def test_two_hook_plants_interleaved_equal_each_alone():
    c1, c2 = PlantConfig(muscle=muscle_set("C1")), PlantConfig(muscle=muscle_set("C2"))
    alone1 = run(Plant(c1, "hook"), sine_profile, 2.0)
    alone2 = run(Plant(c2, "hook"), sine_profile, 2.0)
    assert max_dx(alone1, alone2) > 1e-3  # the two plants are really different
    p1, p2 = Plant(c1, "hook"), Plant(c2, "hook")
    rows1, rows2 = [], []
    for k in range(200):
        for plant, rows in ((p1, rows1), (p2, rows2)):
            p = plant.set_pressure(sine_profile(k * 0.01))
            for _ in range(HOLD_STEPS):  # interleave at every physics step
                plant.step()
            rows.append((plant.time_s, plant.x_m, plant.xd_m_per_s, p))
    assert np.array_equal(np.array(rows1), alone1)
    assert np.array_equal(np.array(rows2), alone2)


def test_models_compile_between_hook_steps():
    ref = run(Plant(PlantConfig(), "hook"), sine_profile, 0.5)
    plant = Plant(PlantConfig(), "hook")
    rows = []
    for k in range(50):
        p = plant.set_pressure(sine_profile(k * 0.01))
        plant.step(HOLD_STEPS)
        rows.append((plant.time_s, plant.x_m, plant.xd_m_per_s, p))
        if k % 10 == 0:
            assert build_model(PlantConfig(), "hook").nu == 1
            assert mujoco.MjModel.from_xml_path(str(pm_mujoco.model_path())).nu == 1
            other = Plant(PlantConfig(muscle=muscle_set("C2")), "hook")
            other.step(2)
    assert np.array_equal(np.array(rows), ref)


def test_native_after_hook_is_unaffected():
    fresh = run(Plant(PlantConfig(), "native"), sine_profile, 1.0)
    hook = Plant(PlantConfig(muscle=muscle_set("C2")), "hook")
    native = Plant(PlantConfig(), "native")
    rows = []
    for k in range(100):
        hook.set_pressure(5e5)
        hook.step(HOLD_STEPS)
        p = native.set_pressure(sine_profile(k * 0.01))
        native.step(HOLD_STEPS)
        rows.append((native.time_s, native.x_m, native.xd_m_per_s, p))
    assert np.array_equal(np.array(rows), fresh)
    # Raw MuJoCo on the native model right after a hook step sees no callback either.
    hook.step()
    d = mujoco.MjData(native.model)
    mujoco.mj_step(native.model, d)
    assert d.qfrc_applied[0] == 0.0


def test_foreign_data_stepped_under_a_hook_is_refused():
    """The hook is installed for its own model only: another model stepped meanwhile is refused, untouched."""
    from pm_mujoco.sim.hook import HookThreadError

    hook_plant = Plant(PlantConfig(muscle=muscle_set("C2")), "hook")
    other = Plant(PlantConfig(), "native")
    other.set_pressure(2e5)
    with hook_plant._hook.installed():
        assert mujoco.get_mjcb_control() is hook_plant._hook
        with pytest.raises(HookThreadError, match=r"does not own.*backend='native'"):
            mujoco.mj_step(other.model, other.data)
    assert other.data.qfrc_applied[0] == 0.0
    assert mujoco.get_mjcb_control() is None
    with pytest.raises(RuntimeError, match="does not own"):
        hook_plant._hook(other.model, other.data)  # called directly for foreign data, it refuses


class _Boom(Exception):
    pass


def test_exception_in_hook_reaches_caller(monkeypatch):
    ref = run(Plant(PlantConfig(), "hook"), sine_profile, 0.3)
    plant = Plant(PlantConfig(), "hook")
    plant.set_pressure(2e5)
    plant.step(3)

    def explode(mode):
        raise _Boom("force law failed")

    monkeypatch.setattr(plant._hook, "_force", explode)
    with pytest.raises(_Boom, match="force law failed"):
        plant.step(5)
    assert mujoco.get_mjcb_control() is None
    # A model compiles (it would fail with a callback left installed) and a fresh plant runs.
    assert build_model(PlantConfig(), "hook").nu == 1
    again = run(Plant(PlantConfig(), "hook"), sine_profile, 0.3)
    assert np.array_equal(again, ref)
    # The failed plant itself recovers once the force law works again.
    monkeypatch.undo()
    assert np.array_equal(run(plant, sine_profile, 0.3), ref)


# -- pressure command ------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["native", "hook"])
def test_pressure_clamped_to_supply_limits(backend):
    plant = Plant(PlantConfig(), backend)
    assert plant.set_pressure(1e7) == 6e5 == plant.config.pressure_max_pa
    assert plant.commanded_pressure_pa == 6e5 == plant.pressure_pa
    assert plant.set_pressure(-5e4) == 0.0
    assert plant.set_pressure(2.5e5) == 2.5e5

    custom = Plant(PlantConfig(pressure_min_pa=1e5, pressure_max_pa=3e5), backend)
    assert custom.pressure_pa == 1e5  # starts at the lower limit
    assert custom.set_pressure(1e7) == 3e5
    custom.step()
    custom.forward()
    mp = custom.config.muscle
    assert custom.muscle_force_n == force_law.muscle_force(mp, 3e5, custom.x_m, custom.xd_m_per_s)
    assert custom.set_pressure(0.0) == 1e5
    assert custom.pressure_pa == 1e5
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="`pressure_pa`"):
            custom.set_pressure(bad)
    assert custom.commanded_pressure_pa == 1e5  # a rejected command changes nothing


def test_reset_validates_and_sets_state():
    plant = Plant(PlantConfig(valve_time_constant_s=0.05), "hook")
    plant.reset(x0_m=0.01, xd0_m_per_s=0.02, pressure0_pa=2e5)
    assert (plant.time_s, plant.x_m, plant.xd_m_per_s, plant.pressure_pa) == (0.0, 0.01, 0.02, 2e5)
    assert plant.commanded_pressure_pa == 2e5
    with pytest.raises(ValueError, match="`x0_m`"):
        plant.reset(x0_m=0.2)
    with pytest.raises(ValueError, match="`pressure0_pa`"):
        plant.reset(pressure0_pa=7e5)
    with pytest.raises(ValueError, match="`xd0_m_per_s`"):
        plant.reset(xd0_m_per_s=math.nan)


def _lag_error(plant: Plant, p0: float, p1: float, tau: float, nsteps: int = 150) -> float:
    plant.reset(pressure0_pa=p0)
    plant.set_pressure(p1)
    worst = 0.0
    for _ in range(nsteps):
        plant.step()
        exact = p1 + (p0 - p1) * math.exp(-plant.time_s / tau)
        worst = max(worst, abs(plant.pressure_pa - exact) / exact)
    return worst


@pytest.mark.parametrize("backend", ["native", "hook"])
@pytest.mark.parametrize(("integrator", "tol"), [("Euler", 1e-12), ("implicitfast", 1e-12), ("RK4", 5e-8)])
def test_valve_lag_follows_exponential(backend, integrator, tol):
    """A pressure step through the valve lag is ``p1 + (p0 - p1)*exp(-t/tau)``.

    Euler/implicit use ``filterexact`` (exact: 1e-16 measured); RK4 integrates the plain linear
    filter to 4th order (1.9e-8 measured, the bound ~(h/tau)^5/120 per step).
    """
    tau = 0.02
    plant = Plant(PlantConfig(valve_time_constant_s=tau, integrator=integrator), backend)
    up = _lag_error(plant, 1e5, 3e5, tau)
    down = _lag_error(plant, 4e5, 1.5e5, tau)
    print(f"{backend} {integrator}: valve lag rel. error up {up:.2e}, down {down:.2e}")
    assert up <= tol and down <= tol


def test_filterexact_under_rk4_is_not_exact():
    """Why build_model uses ``filter`` under RK4: MuJoCo's RK4 applies filterexact's exact update
    to the RK4-averaged act_dot, so the lag runs ~2.5 % fast. If this starts failing, MuJoCo fixed
    it and filterexact could be used with RK4 as well."""
    plant = Plant(PlantConfig(valve_time_constant_s=0.02), "native")
    plant.model.actuator_dyntype[0] = mujoco.mjtDyn.mjDYN_FILTEREXACT
    assert _lag_error(plant, 1e5, 3e5, 0.02) > 1e-3


# -- divergence --------------------------------------------------------------------------------------


@pytest.fixture
def _log_in_tmp(monkeypatch, tmp_path):
    """MuJoCo appends its warnings to MUJOCO_LOG.TXT in the working directory: keep it out of the repo."""
    monkeypatch.chdir(tmp_path)


writes_mujoco_log = pytest.mark.usefixtures("_log_in_tmp")


@writes_mujoco_log
@pytest.mark.parametrize("backend", ["native", "hook"])
def test_divergence_from_bad_velocity_is_reported(backend):
    plant = Plant(PlantConfig(), backend)
    plant.set_pressure(2e5)
    plant.step(20)
    t_before, x_before = plant.time_s, plant.x_m
    plant.data.qvel[0] = 1e30
    with pytest.raises(DivergenceError, match=r"diverged at t=") as info:
        plant.step()
    err = info.value
    assert err.time_s == t_before and err.x_m == x_before and err.xd_m_per_s == 1e30
    assert "diverged at t=0.020 s" in str(err)
    assert "bad qacc/qpos/qvel" in err.reason
    # MuJoCo's automatic reset is disabled: the bad state stays visible, no silent restart.
    assert mujoco.mjtDisableBit.mjDSBL_AUTORESET & plant.model.opt.disableflags
    assert plant.time_s > t_before and abs(plant.x_m) > 1.0


@writes_mujoco_log
@pytest.mark.parametrize("backend", ["native", "hook"])
def test_divergence_from_huge_timestep_is_reported(backend):
    plant = Plant(PlantConfig(integrator="Euler", timestep_s=0.01), backend)
    plant.model.opt.timestep = 1.0  # far beyond stability; 600 kPa makes K(P) < 0 as well
    plant.set_pressure(6e5)
    with pytest.raises(DivergenceError, match=r"diverged at t=") as info:
        for _ in range(100):
            plant.step()
    err = info.value
    assert 0.0 < err.time_s < 100.0
    assert math.isfinite(err.x_m) and abs(err.x_m) > 1.0  # the last finite state, far off the rig
    assert plant.time_s > err.time_s  # no silent reset to t = 0: the run stopped on the bad state


@writes_mujoco_log
def test_every_divergence_is_reported_not_only_the_first():
    """A second divergence (after reset()) raises again: no counter or flag is left behind."""
    plant = Plant(PlantConfig(), "native")
    for _ in range(3):
        plant.reset()
        plant.step(2)
        plant.data.qvel[0] = -1e30
        with pytest.raises(DivergenceError):
            plant.step()
    # And a clean plant after reset() runs without a false alarm.
    plant.reset()
    plant.set_pressure(2e5)
    plant.step(500)
    assert 0.0 < plant.x_m < 0.05


@writes_mujoco_log
def test_divergence_within_multi_step_call():
    plant = Plant(PlantConfig(integrator="Euler", timestep_s=0.01), "native")
    plant.model.opt.timestep = 1.0
    plant.set_pressure(6e5)
    with pytest.raises(DivergenceError) as info:
        plant.step(100)  # diverges somewhere inside one mj_step(nstep) call
    assert info.value.time_s == 0.0  # the state before the call is reported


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
