"""The controllers on the realistic physics profile (issue 21, items 4 and 6): acceptance and the plumbing.

The rig presets run behind the estimator on :data:`pm_mujoco.core.rig_profile.RIG`; on the
realistic profile the chamber (:mod:`pm_mujoco.core.chamber`, its regulator tuned for a 10 ms
small-signal loop) replaces the rig's 10 ms valve lag, and the observers are told the mean
chamber pressure over each hold.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from controllers import make_controller
from pm_mujoco import PlantConfig, muscle_set
from pm_mujoco.cli import main
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.physics import ChamberLanes, RealisticPhysics
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.jobs.sweep import SweepConfig
from pm_mujoco.sim.batch import run_closed_loop_batch
from pm_mujoco.sim.rollout import run_closed_loop

SETS = ("C", "C1", "C2")


@pytest.fixture(scope="module")
def realistic_rig():
    configs = [PlantConfig(muscle=muscle_set(n)) for n in SETS]
    out = {}
    for kind in ("ndobc", "pid"):
        for ref in (Sine(), Step()):
            out[kind, ref.name] = run_closed_loop_batch(
                make_controller(kind, preset="rig"), ref, configs, rig=RIG, physics="realistic"
            )
    return out


@pytest.mark.parametrize("physics", ["seed", "realistic"])
def test_adrc_rig_preset_has_no_safety_stop_on_either_physics(physics):
    """scripts/design_adrc_rig.py's point: C, C1, C2, sine and step, on the rig, seed and realistic physics."""
    pytest.importorskip("pyadrc")
    configs = [PlantConfig(muscle=muscle_set(n)) for n in SETS] * 2
    refs = [Sine()] * len(SETS) + [Step()] * len(SETS)
    result = run_closed_loop_batch(make_controller("adrc", preset="rig"), refs, configs, rig=RIG, physics=physics)
    assert not result.diverged.any(), [m for m in result.divergence if m]
    sine_rms_mm = [result.metrics(i).rms_mm for i in range(len(SETS))]
    assert all(3.5 < r < 5.0 for r in sine_rms_mm), sine_rms_mm  # docs/results.md: "only to about 4 mm"


@pytest.mark.parametrize("kind", ["ndobc", "pid"])
@pytest.mark.parametrize("ref", ["sine", "step"])
def test_rig_presets_have_no_safety_stop_on_the_realistic_profile(realistic_rig, kind, ref):
    result = realistic_rig[kind, ref]
    assert not result.diverged.any(), [m for m in result.divergence if m]


def test_rig_ndobc_sine_rms_on_the_realistic_profile(realistic_rig):
    rms = [realistic_rig["ndobc", "sine"].metrics(i).rms_mm for i in range(len(SETS))]
    assert max(rms) <= 0.3, rms  # the acceptance (its goal is 0.1 mm)
    pid = [realistic_rig["pid", "sine"].metrics(i).rms_mm for i in range(len(SETS))]
    assert min(p / n for p, n in zip(pid, rms, strict=True)) > 1.3, (pid, rms)  # NDOBC still beats the PID


def test_the_seed_rig_lag_model_fails_without_the_hold_mean_or_with_a_fast_regulator():
    """The two causes of the stops before the fix: a regulator as fast as the valve (kp = 1e-4,
    1.2 ms filling) against the estimator's 10 ms model stops the rig NDOBC at once."""
    from pm_mujoco.core.chamber import ChamberParams

    fast = RealisticPhysics(chamber=ChamberParams(regulator_kp_per_pa=1e-4, regulator_ki_per_pa_s=1e-3))
    traj = run_closed_loop(
        make_controller("ndobc", preset="rig"), Sine(), rig=RIG, physics=fast, duration_s=3.0, on_divergence="return"
    )
    slow = run_closed_loop(make_controller("ndobc", preset="rig"), Sine(), rig=RIG, physics="realistic", duration_s=3.0)
    assert slow.metrics().rms_mm < 0.3
    assert traj.diverged or traj.metrics().rms_mm > 5 * slow.metrics().rms_mm


def test_hold_mean_is_the_mean_of_the_pressures_that_acted():
    lanes = ChamberLanes(RealisticPhysics(), 1e-3)
    lanes.reset(1.5e5)
    lanes.command_pa = 2.0e5
    assert lanes.hold_mean_gauge_pa == pytest.approx(1.5e5)  # no step yet: the pressure now
    acted = []
    for _ in range(10):
        gauge, _h = lanes.before_step()
        acted.append(gauge)
        lanes.after_step(0.0, 0.0, 0.0, 0.0)
    assert lanes.hold_mean_gauge_pa == sum(acted) / 10
    assert 1.5e5 < lanes.hold_mean_gauge_pa < lanes.gauge_pa < 2.0e5  # rising through the hold
    lanes.begin_hold()
    assert lanes.hold_mean_gauge_pa == lanes.gauge_pa


def test_the_controller_is_told_the_hold_mean_chamber_pressure():
    """After each hold the engine replaces the command it notified by the hold's mean chamber pressure."""
    seen = []
    controller = make_controller("pid")
    notify = controller.notify_applied

    def record(p):
        seen.append(p)
        notify(p)

    controller.notify_applied = record
    traj = run_closed_loop(controller, Step(), physics="realistic", duration_s=0.05, on_divergence="return")
    commands = traj.pressure_pa
    assert len(seen) == 2 * len(commands) - 1  # the command at each sample, then the hold mean
    held = np.array(seen[1::2])
    assert np.all(held >= 0.0) and np.all(held <= 6e5)
    assert np.max(np.abs(held - commands[:-1])) > 1e3  # the chamber lags its set point


def test_suite_task_with_the_realistic_profile_equals_the_rollout_to_the_bit():
    from pm_mujoco.envs import suite
    from pm_mujoco.envs.policy import ControllerPolicy

    env = suite.load("sine", task_kwargs={"rig": RIG, "physics": "realistic", "time_limit": 1.0})
    assert env.physics.physics_profile is not None
    policy = ControllerPolicy.for_environment(make_controller("ndobc", preset="rig"), env)
    ts = env.reset()
    xs = [env.physics.position()]
    while not ts.last():
        ts = env.step(policy(ts))
        xs.append(env.physics.position())
    traj = run_closed_loop(make_controller("ndobc", preset="rig"), Sine(), rig=RIG, physics="realistic", duration_s=1.0)
    assert np.array_equal(np.array(xs), traj.x_m)
    assert env.physics.held_pressure() is not None
    seed = suite.load("sine", task_kwargs={"time_limit": 1.0})
    assert seed.physics.physics_profile is None and seed.physics.held_pressure() is None


def test_gymnasium_id_takes_the_physics_keyword():
    gymnasium = pytest.importorskip("gymnasium")
    import pm_mujoco  # noqa: F401  (registers the ids)

    env = gymnasium.make("pm_mujoco/Step-v0", physics="realistic")
    env.reset(seed=0)
    assert env.unwrapped.dm_env.physics.physics_profile is not None


def test_cli_rollout_physics(capsys):
    argv = ["rollout", "--duration", "1.5", "--json", "--controller", "ndobc", "--rig"]
    assert main(argv) == 0
    seed = json.loads(capsys.readouterr().out)
    assert main([*argv, "--physics", "realistic"]) == 0
    realistic = json.loads(capsys.readouterr().out)
    assert seed["physics"] == "seed" and realistic["physics"] == "realistic"
    assert realistic["rms_mm"] != seed["rms_mm"] and realistic["rms_mm"] < 0.3
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--physics", "ideal"])
    assert exc.value.code == 2
    assert "--physics" in capsys.readouterr().err


def test_sweep_config_checks_physics_and_a_seed_checkpoint_is_as_it_was():
    from pm_mujoco.jobs.sweep import checkpoint_config

    with pytest.raises(ParameterError, match="physics"):
        SweepConfig(physics="ideal")
    seed = checkpoint_config(SweepConfig(controllers=("pid",), n_monte_carlo=0))
    realistic = checkpoint_config(SweepConfig(controllers=("pid",), n_monte_carlo=0, physics="realistic"))
    assert "physics" not in seed["sweep"]  # older seed checkpoints still resume
    assert realistic["sweep"]["physics"] == "realistic"


def test_excitation_log_on_the_realistic_profile_is_the_chamber_pressure():
    from pm_mujoco.design.excite import run_excitation

    seed = run_excitation(duration_s=2.0, pressure_noise_std_pa=0.0)
    real = run_excitation(duration_s=2.0, pressure_noise_std_pa=0.0, physics="realistic")
    assert np.array_equal(seed.log.p_pa, seed.p_command_pa)  # the seed's: the command acts
    lag = real.log.p_pa - real.p_command_pa
    assert np.max(np.abs(lag)) > 1e3  # the chamber lags its set point
    assert np.all(real.log.p_pa >= 0.0) and np.all(real.log.p_pa <= 6e5)
    # the chamber follows its set point through the ~10 ms regulator, which filters the 3-20 Hz part
    assert 0.9 < np.corrcoef(real.log.p_pa[10:], real.p_command_pa[10:])[0, 1] < 0.99


def test_suite_physics_with_a_chamber_copies_and_pickles_with_its_state():
    import pickle

    from pm_mujoco.envs import suite

    env = suite.load("step", task_kwargs={"physics": "realistic"})
    env.reset()
    for _ in range(5):
        env.step([2.0e5])
    physics = env.physics
    copies = [physics.copy(), pickle.loads(pickle.dumps(physics))]
    assert all(c.pressure() == physics.pressure() != c.commanded_pressure() == 2.0e5 for c in copies)
    for p in (physics, *copies):
        p.set_pressure(1.5e5)
        p.step(10)
    assert all(c.position() == physics.position() and c.pressure() == physics.pressure() for c in copies)


@pytest.mark.parametrize("command", ["tune"])
def test_radius_commands_refuse_a_physics_without_a_linearisation(command, capsys, tmp_path):
    """tune takes --physics, and refuses all but seed in one line (its radii are of the simulator-free
    linearised loop, whose state has no chamber, regulator or hysteresis). margins takes them:
    tests/test_margins_physics.py."""
    extra = ["--controller", "ndobc", "--out", str(tmp_path / "t")]
    for physics in ("realistic", "chamber", "hysteresis"):
        assert main([command, *extra, "--physics", physics]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"pm-mujoco {command}: error: --physics {physics}: ")
        assert "linearised loop" in err[0] and "only --physics seed" in err[0]
    assert not (tmp_path / "t").exists()


def test_mixed_lanes_equal_each_controllers_own_run_to_the_bit():
    """controllers.vectorized.MixedLanes: several controllers in one batch (reproduce's realistic group)."""
    from controllers.vectorized import MixedLanes

    kinds = ("ndobc", "pid", "ndobc")
    made = {k: make_controller(k, preset="rig", rig=RIG) for k in set(kinds)}
    refs = [Sine(), Sine(), Step(amplitude_m=0.015)]
    configs = [PlantConfig(), PlantConfig(muscle=muscle_set("C1")), PlantConfig()]
    mixed = MixedLanes([made[k] for k in kinds])
    batch = run_closed_loop_batch(mixed, refs, configs, duration_s=1.0, physics="chamber", rig=RIG)
    for i, kind in enumerate(kinds):
        own = make_controller(kind, preset="rig", rig=RIG)
        one = run_closed_loop(own, refs[i], configs[i], duration_s=1.0, physics="chamber", rig=RIG)
        tr = batch.trajectory(i)
        assert np.array_equal(tr.x_m, one.x_m) and np.array_equal(tr.chamber_pressure_pa, one.chamber_pressure_pa)
        assert tr.meta["controller"] == one.meta["controller"] and not tr.diverged
        assert np.array_equal(tr.disturbance_estimate_n, one.disturbance_estimate_n, equal_nan=True)
    with pytest.raises(ValueError, match="controllers\\[1\\]"):
        MixedLanes([made["ndobc"], make_controller("pid", control_rate_hz=200.0)])
