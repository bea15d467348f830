"""Bad input, tried and tested: one test per row of docs/inputs.md.

Every row of the table in docs/inputs.md has an ID (first column). ``API_ROWS`` and
``CLI_ROWS`` below hold, per ID, inputs just outside the valid range; the tests check the
contract of the table:

* Python API: a ``ValueError`` (or subclass) whose one-line message names the parameter
  (```name```) and the offending value;
* CLI: ``pm_mujoco.cli.main`` returns (or exits with) 2, with exactly one line on stderr and
  no traceback.

``test_every_documented_row_has_a_test`` keeps the table and the tests in step.
The hypothesis properties at the end check the force
law against an independent evaluation of eq. (1) and that every controller preset returns a
finite pressure inside its limits for any state and reference inside the documented ranges.

Most checks use values *other* than those of the module-level validation tests
(tests/test_params.py, tests/test_controllers_*.py, tests/test_references.py, ...), e.g. the
upper bound where those test the lower one.
"""

from __future__ import annotations

import dataclasses
import math
import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import NDOBC, PID, ConstantPressure
from controllers.presets import make_controller
from pm_mujoco.cli import main
from pm_mujoco.core.force_law import DEFLATING, INFLATING, muscle_force
from pm_mujoco.core.params import (
    COEFFICIENT_NAMES,
    SLIDER_RANGE_M,
    MuscleParams,
    PlantConfig,
    corner_params,
    muscle_set,
)
from pm_mujoco.core.references import REFERENCE_BAND_M, Chirp, MultiStep, Sine, Square, Step
from pm_mujoco.core.sensing import Sensor
from pm_mujoco.envs import suite
from pm_mujoco.sim.plant import Plant
from pm_mujoco.sim.rollout import control_substeps, run_closed_loop

DOC = Path(__file__).resolve().parent.parent / "docs" / "inputs.md"
M = MuscleParams().mass_kg
NAN, INF = math.nan, math.inf


def _ndobc(**kw):
    return NDOBC(**({"Kp": 500.0, "K": 100.0, "c1": 10.0, "c2": 60.0} | kw))


def _pid(**kw):
    return PID(**({"kp": 1e6, "ki": 1e7, "kd": 1e4} | kw))


def _run(**kw):
    args = {"controller": make_controller("ndobc"), "reference": Sine(), "duration_s": 0.05} | kw
    return run_closed_loop(**args)


def _sweep_config(**kw):
    from pm_mujoco.jobs.sweep import SweepConfig

    return SweepConfig(**kw)


def _sweep_resume(**kw):
    from pm_mujoco.jobs.sweep import run_sweep

    args = {"checkpoint": "/nonexistent/pm-mujoco-checkpoint", "resume": True} | kw
    return run_sweep(_sweep_config(controllers=("constant",), n_monte_carlo=0, duration_s=0.1, t_start_s=0.0), **args)


def _compare(**kw):
    from pm_mujoco.jobs.compare import run_comparison

    return run_comparison(**({"controllers": ("constant",), "tasks": ("random_steps",), "plants": ("C",)} | kw))


def _batch(**kw):
    from pm_mujoco.sim.batch import run_closed_loop_batch

    return run_closed_loop_batch(**({"controller": make_controller("ndobc"), "reference": Sine(), "n": 2} | kw))


def _stability(**kw):
    from pm_mujoco.design.stability import sampled_data_stability

    return sampled_data_stability(make_controller("ndobc"), **kw)


def _adrc(**kw):
    from controllers import ADRC, ADRC_GAINS

    return ADRC(**(ADRC_GAINS | kw))


def _gym(**kw):
    from pm_mujoco.envs.gymnasium_env import PneumaticMuscleEnv

    return PneumaticMuscleEnv(**({"time_limit": 0.1} | kw))


def _rig_view(**kw):
    from pm_mujoco.sim.model import build_model
    from pm_mujoco.views.scene import RigView

    return RigView(build_model(), **kw)


def _render(**kw):
    from pm_mujoco.views.video import render_trajectory

    return render_trajectory(_run(), PlantConfig(), **kw)


def _tuning_box(**kw):
    from pm_mujoco.jobs.tune import tuning_box

    return tuning_box(**kw)


def _muscle_file(extra: dict):
    import json
    import tempfile

    from pm_mujoco.core.muscle_files import load_muscle

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.json"
        path.write_text(json.dumps({**MuscleParams().coefficients(), **extra}))
        return load_muscle(path)


def _rig_log(t_s):
    from pm_mujoco.design.logs import RigLog, check_log

    return check_log(RigLog(t_s, np.zeros_like(t_s), np.zeros_like(t_s)))


def _identify(**kw):
    from pm_mujoco.design.identify import identify
    from pm_mujoco.design.logs import RigLog

    t = np.arange(3000) * 1e-3
    return identify(RigLog(t, 0.02 + 0.01 * np.sin(5 * t), 2e5 + 2e4 * np.sin(5 * t)), **kw)


def _excite(**kw):
    from pm_mujoco.design.excite import run_excitation

    return run_excitation(**({"duration_s": 2.0} | kw))


def _playback(values):
    from controllers.playback import PlaybackPressure

    return PlaybackPressure(values)


# -- Python API rows: ID -> (parameter named in the message, [(call, text of the bad value)]) ----------
API_ROWS: dict[str, tuple[str, list]] = {
    # the rig profile and the rig controllers
    "rig-valve-lag": ("valve_time_constant_s", [(lambda: _rig(valve_time_constant_s=0.5), "0.5")]),
    "rig-flags": ("equilibrium_start", [(lambda: _rig(equilibrium_start=1), "must be a bool")]),
    "rig-sensor-seed": ("sensor_seed", [(lambda: _rig(sensor_seed=-1), "-1"), (lambda: _rig(sensor_seed=1.5), "1.5")]),
    "rig": ("rig", [(lambda: _rollout_rig(rig="rig"), "'rig'")]),
    "rig-and-sensor": ("sensor", [(lambda: _rollout_rig(rig=_rig_profile(), sensor=_sensor()), "give one")]),
    "task-rig": ("rig", [(lambda: _suite_rig("lab"), "'lab'")]),
    "estimator-bandwidth": (
        "bandwidth_rad_s",
        [(lambda: _estimated(bandwidth_rad_s=-1.0), "-1.0"), (lambda: _estimated(bandwidth_rad_s=301.0), "301.0")],
    ),
    "estimator-delay": ("delay_samples", [(lambda: _estimated(delay_samples=11), "11")]),
    "estimator-substeps": ("substeps", [(lambda: _estimated(substeps=0), "0")]),
    "estimator-valve": ("valve_compensation", [(lambda: _estimated(valve_compensation=1.5), "1.5")]),
    "estimator-blend": ("start_blend_s", [(lambda: _estimated(start_blend_s=-1.0), "-1.0")]),
    "estimator-advance": ("advance_s", [(lambda: _estimated(advance_s=0.2), "0.2")]),
    "estimator-inner": ("inner", [(lambda: _estimated(inner=1), "law function")]),
    "estimator-twice": ("use_disturbance", [(lambda: _estimated_ndo(), "second disturbance estimate")]),
    "pid-feedforward": ("feedforward", [(lambda: _pid_ff(feedforward="inverse"), "'inverse'")]),
    "pid-offset-with-model": ("p_offset_pa", [(lambda: _pid_ff(p_offset_pa=1e5), "feedforward='constant'")]),
    "h1-at-reference": ("h1_at_reference", [(lambda: _ndobc_h1("yes"), "'yes'")]),
    # plant coefficients (MuscleParams)
    "mass_kg": (
        "mass_kg",
        [(lambda: MuscleParams(mass_kg=101.0), "101.0"), (lambda: MuscleParams(mass_kg=-1), "-1")],
    ),
    "F1": ("F1", [(lambda: MuscleParams(F1=-1e-4), "-0.0001")]),
    "K0": ("K0", [(lambda: MuscleParams(K0=-1.0), "-1.0")]),
    "B0": ("B0", [(lambda: MuscleParams(B0=0.0), "0.0")]),
    "B0d": ("B0d", [(lambda: MuscleParams(B0d=-5.0), "-5.0")]),
    "F0-K1-B1": ("K1", [(lambda: MuscleParams(K1="steep"), "'steep'")]),
    "gravity_m_per_s2": ("gravity_m_per_s2", [(lambda: MuscleParams(gravity_m_per_s2=101.0), "101.0")]),
    "scale": ("scale K0", [(lambda: MuscleParams().scaled(K0=11.0), "11.0")]),
    "spread": ("spread", [(lambda: corner_params(spread=1.0), "1.0")]),
    # plant settings (PlantConfig, Plant)
    "coulomb_friction_n": ("coulomb_friction_n", [(lambda: PlantConfig(coulomb_friction_n=101.0), "101.0")]),
    "viscous_friction_ns_per_m": (
        "viscous_friction_ns_per_m",
        [(lambda: PlantConfig(viscous_friction_ns_per_m=-0.1), "-0.1")],
    ),
    "pressure_min_pa": ("pressure_min_pa", [(lambda: PlantConfig(pressure_min_pa=-1e5), "-100000.0")]),
    "pressure_max_pa": (
        "pressure_max_pa",
        [
            (lambda: PlantConfig(pressure_min_pa=6e5, pressure_max_pa=1e5), "100000.0"),  # inverted
            (lambda: PlantConfig(pressure_max_pa=2e7), "20000000.0"),
        ],
    ),
    "valve_time_constant_s": (
        "valve_time_constant_s",
        [
            (lambda: PlantConfig(valve_time_constant_s=11.0), "11.0"),
            (lambda: PlantConfig(valve_time_constant_s=1e-4), "0.0001"),  # < timestep/2 under RK4
        ],
    ),
    "timestep_s": ("timestep_s", [(lambda: PlantConfig(timestep_s=0.011), "0.011")]),
    "integrator": ("integrator", [(lambda: PlantConfig(integrator="RK45"), "'RK45'")]),
    "tension_only": ("tension_only", [(lambda: PlantConfig(tension_only="yes"), "'yes'")]),
    "backend": (
        "backend",
        [
            (lambda: Plant(backend="gpu"), "'gpu'"),
            (lambda: Plant(PlantConfig(muscle=MuscleParams(B0d=60.0)), "native"), "hook"),
        ],
    ),
    "x0_m": ("x0_m", [(lambda: _run(x0_m=0.051), "0.051"), (lambda: _run(x0_m=-0.0101), "-0.0101")]),
    "reset-state": (
        "pressure0_pa",
        [(lambda: Plant(PlantConfig(pressure_max_pa=3e5)).reset(pressure0_pa=3.5e5), "350000.0")],
    ),
    "set_pressure": ("pressure_pa", [(lambda: Plant().set_pressure(INF), "inf")]),
    # controllers
    "dt_s": ("dt_s", [(lambda: _pid(dt_s=1.5), "1.5"), (lambda: ConstantPressure(2e5, dt_s=-0.01), "-0.01")]),
    "pressure_limits_pa": (
        "pressure_limits_pa",
        [
            (lambda: _pid(pressure_limits_pa=(3e5, 3e5)), "300000.0"),
            (lambda: _pid(pressure_limits_pa=(0, NAN)), "nan"),
        ],
    ),
    "pressure_limits_pa-negative": (
        "pressure_limits_pa",
        [(lambda: _ndobc(pressure_limits_pa=(-1e5, 6e5)), "-100000")],
    ),
    "gains-NDOBC": (
        "Kp",
        [
            (lambda: _ndobc(Kp=-500.0), "-500.0"),
            (lambda: make_controller("ndobc", gains={"Kp": -1.0}), "-1.0"),
        ],
    ),
    "c1": ("c1", [(lambda: _ndobc(c1=-1.0), "-1.0")]),
    "c2": ("c2", [(lambda: _ndobc(c2=0.0), "0.0")]),
    "c2-euler-limit": (
        "c2",
        [
            (lambda: _ndobc(c2=2.0 * M / 0.01), "165.8"),  # c2*dt/M = 2 exactly
            (lambda: make_controller("ndobc", preset="paper", control_rate_hz=25.0), "c2=60.0"),  # 2.9
        ],
    ),
    "h1_min": ("h1_min", [(lambda: _ndobc(h1_min=-1e-4), "-0.0001")]),
    "gains-PID": (
        "ki",
        [(lambda: _pid(ki=-1.0), "-1.0"), (lambda: make_controller("pid", gains={"ki": -2.0}), "-2.0")],
    ),
    "derivative_filter_s": ("derivative_filter_s", [(lambda: _pid(derivative_filter_s=11.0), "11.0")]),
    "p_offset_pa": ("p_offset_pa", [(lambda: _pid(p_offset_pa=NAN), "nan")]),
    "constant-pressure_pa": ("pressure_pa", [(lambda: ConstantPressure(-INF), "-inf")]),
    "make_controller": (
        "kind",
        [(lambda: make_controller("lqr"), "'lqr'"), (lambda: make_controller("NDOBC"), "'NDOBC'")],
    ),
    "make_controller-rate": (
        "control_rate_hz",
        [(lambda: make_controller("pid", control_rate_hz=-100.0), "-100.0")],
    ),
    "make_controller-rate-nan": (
        "control_rate_hz",
        [(lambda: make_controller("pid", control_rate_hz=NAN), "nan")],
    ),
    "gains-names": ("gains", [(lambda: make_controller("pid", gains={"Kp": 1.0}), "'Kp'")]),
    "compute-inputs": (
        "xrd_m_per_s",
        [(lambda: make_controller("constant").compute(0, 0, 0, 0, INF, 0), "inf")],
    ),
    "notify_applied": ("pressure_pa", [(lambda: make_controller("pid").notify_applied(NAN), "nan")]),
    # references
    "sine": (
        "omega_rad_s",
        [(lambda: Sine(omega_rad_s=101.0), "101.0"), (lambda: Sine(omega_rad_s=-3.0), "-3.0")],
    ),
    "sine-amplitude": ("amplitude_m", [(lambda: Sine(amplitude_m=0.0281), "0.0281")]),
    "reference-band": (
        "offset_m",
        [
            (lambda: Sine(offset_m=0.04, amplitude_m=0.015), "offset_m=0.04"),  # 55 mm > the 48 mm band
            (lambda: Sine(offset_m=0.0, amplitude_m=0.01), "offset_m=0.0"),  # -10 mm < -8 mm
        ],
    ),
    "step": ("initial_m", [(lambda: Step(initial_m=0.045, amplitude_m=0.01), "initial_m=0.045")]),
    "step-time": ("t_step_s", [(lambda: Step(t_step_s=2e4), "20000.0")]),
    "square": ("period_s", [(lambda: Square(period_s=1e5), "100000.0")]),
    "multistep": (
        "levels_m",
        [(lambda: MultiStep((0.01, 0.049)), "0.049"), (lambda: MultiStep(tuple([0.01] * 1001)), "1001")],
    ),
    "multistep-dwell": ("dwell_s", [(lambda: MultiStep(dwell_s=-1.0), "-1.0")]),
    "chirp": ("f1_hz", [(lambda: Chirp(f1_hz=51.0), "51.0")]),
    "reference-time": ("t_s", [(lambda: Chirp()(NAN), "nan")]),
    # the closed loop
    "control_rate_hz": (
        "control_rate_hz",
        [
            (lambda: control_substeps(300.0, 1e-3), "1/300"),  # 3.33 physics steps per period
            (lambda: control_substeps(2e4, 1e-3), "20000.0"),
            (
                lambda: _run(control_rate_hz=400.0, controller=make_controller("pid", control_rate_hz=400.0)),
                "1/400",
            ),
        ],
    ),
    "controller-period": ("controller", [(lambda: _run(control_rate_hz=200.0), "0.005")]),
    "duration_s": (
        "duration_s",
        [(lambda: _run(duration_s=0.0), "0.0"), (lambda: _run(duration_s=1e6), "1000000.0")],
    ),
    "on_divergence": ("on_divergence", [(lambda: _run(on_divergence="ignore"), "'ignore'")]),
    "record_true_disturbance": (
        "record_true_disturbance",
        [(lambda: _run(record_true_disturbance="yes"), "'yes'")],
    ),
    "plant-object": (
        "plant_config",
        [(lambda: _run(plant=Plant(), plant_config=PlantConfig(coulomb_friction_n=0.0)), "differs")],
    ),
    # sensing
    "position_noise_std_m": (
        "position_noise_std_m",
        [(lambda: Sensor(position_noise_std_m=-1e-6), "-1e-06")],
    ),
    "encoder_resolution_m": ("encoder_resolution_m", [(lambda: Sensor(encoder_resolution_m=0.002), "0.002")]),
    "delay_samples": (
        "delay_samples",
        [(lambda: Sensor(delay_samples=11), "11"), (lambda: Sensor(delay_samples=1.0), "1.0")],
    ),
    "velocity": ("velocity", [(lambda: Sensor(velocity="measured"), "'measured'")]),
    "velocity_filter_s": (
        "velocity_filter_s",
        [
            (lambda: Sensor(velocity="difference", velocity_filter_s=1.5), "1.5"),
            (lambda: Sensor(velocity_filter_s=0.01), "0.01"),  # exact velocity: nothing to filter
        ],
    ),
    "sensor-seed": (
        "seed",
        [
            (lambda: Sensor(seed=-1), "-1"),
            (lambda: Sensor(seed=1.5), "1.5"),
            (lambda: Sensor(seed=True), "True"),
        ],
    ),
    "sensor": ("sensor", [(lambda: _run(sensor=0.0), "0.0")]),
    # batch, suite, sweep, compare, stability
    "batch-nthread": ("nthread", [(lambda: _batch(nthread=0), "0")]),
    "suite-time_limit": ("time_limit", [(lambda: suite.load("sine", {"time_limit": -1.0}), "-1.0")]),
    "suite-random": (
        "random",
        [
            (lambda: suite.load("random_steps", {"random": -1}).reset(), "-1"),
            (lambda: suite.load("random_steps", {"random": 1.5}).reset(), "1.5"),
        ],
    ),
    "suite-plant": ("plant", [(lambda: suite.load("step", {"plant": "C3"}), "'C3'")]),
    # muscle files, identification, excitation
    "muscle-file": (
        "K2",
        [(lambda: _muscle_file({"K2": 1.0}), "K2")],
    ),
    "muscle-file-ci": (
        "ci95_relative.F0",
        [(lambda: _muscle_file({"ci95_relative": {**dict.fromkeys(COEFFICIENT_NAMES, 0.01), "F0": -0.01}}), "-0.01")],
    ),
    "rig-log": (
        "t_s",
        [
            (lambda: _rig_log(t_s=np.r_[0.0, 0.001, 0.001, np.arange(3, 300) * 1e-3]), "sample 2"),
            (lambda: _rig_log(t_s=np.r_[0.0, np.nan, np.arange(2, 300) * 1e-3]), "nan"),
            (lambda: _rig_log(t_s=np.arange(100) * 1e-3), "100 samples"),
        ],
    ),
    "identify": ("train_fraction", [(lambda: _identify(train_fraction=0.99), "0.99")]),
    "excite": (
        "band_m",
        [(lambda: _excite(band_m=(0.01, 0.049)), "0.049"), (lambda: _excite(band_m=(0.01, 0.011)), "0.011")],
    ),
    "excite-valve-lag": ("valve_time_constant_s", [(lambda: _excite(valve_time_constant_s=0.3), "0.3")]),
    "excite-position-delay": (
        "position_delay_s",
        [(lambda: _excite(position_delay_s=0.0015), "0.0015"), (lambda: _excite(position_delay_s=0.011), "0.011")],
    ),
    "identify-position-delay": (
        "position_delay_s",
        [(lambda: _identify(position_delay_s=1.5), "1.5"), (lambda: _identify(position_delay_s="later"), "'later'")],
    ),
    "identify-max-position-delay": (
        "max_position_delay_s",
        [
            (lambda: _identify(position_delay_s="auto", max_position_delay_s=1.5), "1.5"),
            (lambda: _identify(position_delay_s="auto", max_position_delay_s=0.0005), "0.0005"),
            (lambda: _identify(position_delay_s=0.01, max_position_delay_s=0.02), "0.02"),
        ],
    ),
    "playback": ("pressures_pa", [(lambda: _playback([2e5, 2e5, math.nan]), "nan")]),
    "sweep-seed": (
        "seed",
        [(lambda: _sweep_config(seed=-5), "-5"), (lambda: _sweep_config(seed="0"), "'0'")],
    ),
    "sweep-grid": ("coulomb_grid_n", [(lambda: _sweep_config(coulomb_grid_n=(0.0, 101.0)), "101.0")]),
    "sweep-chunk_size": ("chunk_size", [(lambda: _sweep_config(chunk_size=0), "0")]),
    "sweep-resume": (
        "resume",
        [
            (
                lambda: _sweep_resume(checkpoint="/nonexistent/pm-mujoco-checkpoint"),
                "/nonexistent/pm-mujoco-checkpoint",
            ),
            (lambda: _sweep_resume(checkpoint=None), "None"),
            (lambda: _sweep_resume(resume="yes"), "'yes'"),
        ],
    ),
    "compare-seed": ("seed", [(lambda: _compare(seed=-1), "-1"), (lambda: _compare(seed=0.5), "0.5")]),
    "compare-duration": ("duration_s", [(lambda: _compare(duration_s=1001.0), "1001.0")]),
    "compare-resume": (
        "resume",
        [(lambda: _compare(checkpoint=None, resume=True), "None"), (lambda: _compare(resume=1), "1")],
    ),
    "stability-reference_m": ("reference_m", [(lambda: _stability(reference_m=0.05), "0.05")]),
    "gains_file": (
        "gains_file",
        [
            (lambda: _load_gains("/nonexistent/gains.json"), "no such file"),
            (lambda: _suite_gains("/nonexistent/g.json"), "g.json"),
        ],
    ),
    "tune-controller": (
        "max_evaluations",
        [
            (lambda: _run_tuning("pid", max_evaluations=0), "0"),
            (lambda: _run_tuning("pid", max_evaluations=2.5), "2.5"),
        ],
    ),
    "tune-box": (
        "box_pct",
        [(lambda: _tuning_box(box_pct=60.0), "60.0"), (lambda: _tuning_box(box_pct=0.0), "0.0")],
    ),
    "reproduce-resume": ("resume", [(lambda: _run_scenarios(resume=True), "None")]),
    # ADRC, Gymnasium, rendering (issue 13)
    "gains-ADRC": (
        "w_cl",
        [(lambda: make_controller("adrc", gains={"w_cl": 2.0e4}), "20000.0"), (lambda: _adrc(w_cl=0.0), "0.0")],
    ),
    "gymnasium-task": ("task", [(lambda: _gym(task="swingup"), "'swingup'")]),
    "gymnasium-render": (
        "render_mode",
        [(lambda: _gym(render_mode="human"), "'human'"), (lambda: _gym(render_mode=1), "1")],
    ),
    "gymnasium-camera": ("camera", [(lambda: _gym(camera="top"), "'top'")]),
    "gymnasium-render-size": (
        "render_size",
        [(lambda: _gym(render_size=(8, 64)), "(8, 64)"), (lambda: _gym(render_size=64), "64")],
    ),
    "gymnasium-step": ("action", [(lambda: _gym().step([0.0]), "reset()")]),
    "rig-view": ("width", [(lambda: _rig_view(width=8), "8"), (lambda: _rig_view(width=16.5), "16.5")]),
    "render-out": ("out", [(lambda: _render(out="x.avi"), "'x.avi'")]),
}


def _load_gains(path):
    from pm_mujoco.design.gains_file import load_gains

    return load_gains(path)


def _suite_gains(path):
    from pm_mujoco.envs import suite

    return suite.load("sine", task_kwargs={"gains_file": path})


def _rig(**kw):
    from pm_mujoco.core.rig_profile import Rig

    return Rig(**kw)


def _rig_profile():
    from pm_mujoco.core.rig_profile import RIG

    return RIG


def _sensor():
    from pm_mujoco.core.sensing import Sensor

    return Sensor(delay_samples=1)


def _rollout_rig(**kw):
    from controllers import make_controller
    from pm_mujoco.core.references import Sine
    from pm_mujoco.sim.rollout import run_closed_loop

    return run_closed_loop(make_controller("pid"), Sine(), duration_s=0.05, **kw)


def _suite_rig(value):
    from pm_mujoco.envs import suite

    return suite.load("sine", task_kwargs={"rig": value})


def _estimated(inner=None, **kw):
    from controllers import NDOBC
    from controllers.estimated import Estimated

    inner = NDOBC(Kp=500.0, K=100.0, use_observer=False) if inner is None else inner
    return Estimated(inner, **({"bandwidth_rad_s": 100.0} | kw))


def _estimated_ndo():
    from controllers import NDOBC

    return _estimated(inner=NDOBC(Kp=500.0, K=100.0, c1=10.0, c2=60.0), use_disturbance=True)


def _pid_ff(**kw):
    from controllers import PID

    return PID(kp=1.0, ki=0.0, kd=0.0, **({"feedforward": "model"} | kw))


def _ndobc_h1(value):
    from controllers import NDOBC

    return NDOBC(Kp=500.0, K=100.0, use_observer=False, h1_at_reference=value)


def _run_tuning(kind, **kwargs):
    from pm_mujoco.jobs.tune import run_tuning

    return run_tuning(kind, **kwargs)


def _run_scenarios(**kwargs):
    from pm_mujoco.jobs.reproduce.running import run_scenarios

    return run_scenarios(1.1, **kwargs)


@pytest.mark.parametrize("row", list(API_ROWS))
def test_api_row(row):
    param, calls = API_ROWS[row]
    for call, shown in calls:
        with pytest.raises(ValueError) as info:
            call()
        message = str(info.value)
        assert re.search(rf"`{re.escape(param)}(\[\d+\])?`", message), message
        assert shown in message, message
        assert "\n" not in message


# -- NaN and inf in every float input ------------------------------------------------------------------
def _float_fields(cls) -> list[str]:
    return [f.name for f in dataclasses.fields(cls) if f.type in ("float", "float | None")]


_NONFINITE_TARGETS: list[tuple[str, str, object]] = [
    *((f"MuscleParams.{n}", n, lambda v, n=n: MuscleParams(**{n: v})) for n in _float_fields(MuscleParams)),
    *((f"PlantConfig.{n}", n, lambda v, n=n: PlantConfig(**{n: v})) for n in _float_fields(PlantConfig)),
    *((f"NDOBC.{n}", n, lambda v, n=n: _ndobc(**{n: v})) for n in ("Kp", "K", "c1", "c2", "dt_s", "h1_min")),
    *((f"PID.{n}", n, lambda v, n=n: _pid(**{n: v})) for n in ("kp", "ki", "kd", "dt_s", "p_offset_pa")),
    ("PID.derivative_filter_s", "derivative_filter_s", lambda v: _pid(derivative_filter_s=v)),
    *((f"ADRC.{n}", n, lambda v, n=n: _adrc(**{n: v})) for n in ("w_cl", "k_eso", "b0", "dt_s", "p_init_pa")),
    ("ConstantPressure.pressure_pa", "pressure_pa", lambda v: ConstantPressure(v)),
    *(
        (f"{cls.__name__}.{n}", n, lambda v, cls=cls, n=n: cls(**{n: v}))
        for cls in (Step, Sine, Square, Chirp, MultiStep)
        for n in _float_fields(cls)
    ),
    ("MultiStep.levels_m", "levels_m[1]", lambda v: MultiStep((0.01, v))),
    *((f"Sensor.{n}", n, lambda v, n=n: Sensor(**{n: v})) for n in _float_fields(Sensor)),
    ("run_closed_loop.duration_s", "duration_s", lambda v: _run(duration_s=v)),
    ("run_closed_loop.x0_m", "x0_m", lambda v: _run(x0_m=v)),
    ("control_substeps.control_rate_hz", "control_rate_hz", lambda v: control_substeps(v, 1e-3)),
    ("Plant.reset.xd0_m_per_s", "xd0_m_per_s", lambda v: Plant().reset(xd0_m_per_s=v)),
    ("holding_pressure_pa.x_m", "x_m", lambda v: MuscleParams().holding_pressure_pa(v)),
    ("scaled.F", "scale F", lambda v: MuscleParams().scaled(F=v)),
    ("stability.reference_m", "reference_m", lambda v: _stability(reference_m=v)),
    ("run_excitation.valve_time_constant_s", "valve_time_constant_s", lambda v: _excite(valve_time_constant_s=v)),
    ("run_excitation.position_delay_s", "position_delay_s", lambda v: _excite(position_delay_s=v)),
    ("identify.position_delay_s", "position_delay_s", lambda v: _identify(position_delay_s=v)),
    (
        "identify.max_position_delay_s",
        "max_position_delay_s",
        lambda v: _identify(position_delay_s="auto", max_position_delay_s=v),
    ),
    *(
        (
            f"{kind}.compute.{name}",
            name,
            lambda v, kind=kind, i=i: make_controller(kind).compute(*[v if j == i else 0.01 for j in range(6)]),
        )
        for kind in ("ndobc", "ndobc-no-observer", "pid", "constant", "adrc")
        for i, name in enumerate(("t_s", "x_m", "xd_m_per_s", "xr_m", "xrd_m_per_s", "xrdd_m_per_s2"))
    ),
]


def test_nonfinite_targets_cover_every_float_field():
    names = {t[0] for t in _NONFINITE_TARGETS}
    for cls in (MuscleParams, PlantConfig, Sensor, Sine, Step, Square, Chirp):
        for n in _float_fields(cls):
            assert f"{cls.__name__}.{n}" in names
    assert len(_float_fields(PlantConfig)) == 6 and len(_float_fields(MuscleParams)) == 10


@pytest.mark.parametrize(("target", "param", "call"), _NONFINITE_TARGETS, ids=[t[0] for t in _NONFINITE_TARGETS])
@pytest.mark.parametrize("value", [NAN, INF, -INF], ids=["nan", "inf", "-inf"])
def test_nan_inf_rejected_in_every_float_input(target, param, call, value):
    with pytest.raises(ValueError) as info:
        call(value)
    assert f"`{param}`" in str(info.value)


# -- CLI rows: ID -> (text the one line must contain, [argv, ...]) ------------------------------------
CLI_ROWS: dict[str, tuple[str, list[list[str]]]] = {
    "cli-rig": (
        "--",
        [
            ["rollout", "--delay", "11"],
            ["rollout", "--rig", "--valve-lag", "0.5"],
            ["sweep", "--noise", "-1e-6", "--monte-carlo", "0"],
            ["compare", "--encoder", "0.002", "--duration", "0.5"],
            ["tune", "--controller", "ndobc", "--delay", "11", "--out", "t"],
        ],
    ),
    "cli-margins": ("--controller/--preset", [["margins", "--controller", "pid-plain", "--preset", "rig"]]),
    "cli-physics": (
        "--physics",
        [["rollout", "--physics", "bogus"], ["sweep", "--physics", "bogus"], ["compare", "--physics", "bogus"]],
    ),
    "cli-controller-plugin": (
        "does not exist",
        [["rollout", "--controller", "/nope.py:make"], ["compare", "--controller", "/nope.py:make"]],
    ),
    "cli-friction-comp": ("--friction-comp", [["rollout", "--controller", "adrc", "--friction-comp"]]),
    "cli-rollout-rate": ("--rate", [["rollout", "--rate", "300"], ["rollout", "--rate", "-100"]]),
    "cli-render-out": ("--out", [["render", "--out", "x.avi"], ["render", "--out", "x"]]),
    "cli-render-size": (
        "--size",
        [["render", "--size", "8x8", "--out", "x.png"], ["render", "--size", "big", "--out", "x.png"]],
    ),
    "cli-render-duration": (
        "--duration",
        [["render", "--duration", "0", "--out", "x.png"], ["render", "--duration", "601", "--out", "x.png"]],
    ),
    "cli-rollout-duration": (
        "--duration",
        [["rollout", "--duration", "0"], ["rollout", "--duration", "inf"]],
    ),
    "cli-rollout-t-start": ("--t-start", [["rollout", "--t-start", "nan"], ["rollout", "--t-start", "20"]]),
    "cli-rollout-friction": (
        "--coulomb",
        [["rollout", "--coulomb", "101"], ["rollout", "--coulomb", "-inf"]],
    ),
    "cli-rollout-gain": (
        "--gain",
        [["rollout", "--gain", "c2=170"], ["rollout", "--gain", "Kp=-1"], ["rollout", "--gain", "c1=inf"]],
    ),
    "cli-rollout-choices": ("--plant", [["rollout", "--plant", "C9"]]),
    "cli-rollout-out": ("--out", [["rollout", "--duration", "1.5", "--out", "/proc/forbidden"]]),
    "cli-reproduce-duration": (
        "--duration",
        [
            ["reproduce", "--duration", "nan"],
            ["reproduce", "--duration", "1.0"],
            ["reproduce", "--duration", "1e4"],
        ],
    ),
    "cli-reproduce-formats": ("formats", [["reproduce", "--formats", "png,gif"]]),
    "cli-reproduce-out": ("forbidden", [["reproduce", "--duration", "1.1", "--out", "/proc/forbidden"]]),
    "cli-compare-duration": (
        "--duration",
        [["compare", "--duration", "nan"], ["compare", "--duration", "1001"]],
    ),
    "cli-compare-seed": ("seed", [["compare", "--duration", "0.5", "--seed", "-1"]]),
    "cli-compare-out": ("forbidden", [["compare", "--duration", "0.5", "--out", "/proc/forbidden"]]),
    "cli-compare-resume": ("--resume", [["compare", "--resume", "--out", "no-comparison-here"]]),
    "cli-sweep-box": ("spread", [["sweep", "--spread", "0"], ["sweep", "--spread", "nan"]]),
    "cli-sweep-seed": ("seed", [["sweep", "--seed", "-1"], ["sweep", "--seed", "x"]]),
    "cli-sweep-monte-carlo": ("monte", [["sweep", "--monte-carlo", "-3"], ["sweep", "--monte-carlo", "2.5"]]),
    "cli-sweep-grids": ("viscous", [["sweep", "--viscous", "0,nan"], ["sweep", "--viscous", "-5"]]),
    "cli-sweep-timing": (
        "--rate",
        [["sweep", "--rate", "300"], ["sweep", "--rate", "inf"]],
    ),
    "cli-sweep-duration": ("duration", [["sweep", "--duration", "inf"], ["sweep", "--duration", "-1"]]),
    "cli-sweep-workers": ("nthread", [["sweep", "--nthread", "0"]]),
    "cli-sweep-out": ("--out", [["sweep", "--monte-carlo", "0", "--out", "/proc/forbidden"]]),
    "cli-sweep-resume": ("--resume", [["sweep", "--resume", "--out", "no-sweep-here"], ["sweep", "--resume"]]),
    "cli-reproduce-resume": ("--resume", [["reproduce", "--resume", "--out", "no-job-here"]]),
    "cli-gains": (
        "--gains",
        [
            ["rollout", "--gains", "missing.json"],
            ["sweep", "--gains", "missing.json", "--monte-carlo", "0"],
            ["compare", "--gains", "missing.json", "--duration", "0.5"],
        ],
    ),
    "cli-tune-settings": (
        "tune: error: --",
        [
            ["tune", "--out", "t"],
            ["tune", "--controller", "pid", "--model", "C9", "--out", "t"],
            ["tune", "--controller", "pid", "--rate", "-1", "--out", "t"],
            ["tune", "--controller", "pid", "--rate", "300", "--out", "t"],
            ["tune", "--controller", "pid", "--max-evaluations", "0", "--out", "t"],
            ["tune", "--rig", "--controller", "pid-plain", "--out", "t"],
            ["tune", "--controller", "pid", "--max-evaluations", "5", "--out", "t"],  # the design has no budget
            ["tune", "--controller", "pid", "--method", "design", "--resume", "--out", "t"],
        ],
    ),
    "cli-tune-box": (
        "tune: error: --box",
        [
            ["tune", "--controller", "pid", "--box", "0", "--out", "t"],
            ["tune", "--controller", "pid", "--box", "51", "--out", "t"],
            ["tune", "--controller", "pid", "--box", "nan", "--out", "t"],
        ],
    ),
    "cli-tune-resume": ("--resume", [["tune", "--resume", "--out", "no-tune-here"]]),
    "cli-muscle-file": ("--model", [["rollout", "--model", "no-such-muscle.json"]]),
    "cli-identify-log": ("log 'no-such-log.csv'", [["identify", "no-such-log.csv", "--out", "fit"]]),
    "cli-identify-options": (
        "--",
        [
            ["identify", "x.csv", "--out", "fit", "--mass", "-1"],
            ["identify", "x.csv", "--out", "fit", "--columns", "q=1"],
            ["identify", "x.csv", "--out", "fit", "--mass", "nan"],
        ],
    ),
    "cli-excite-valve-lag": (
        "--valve-lag",
        [
            ["excite", "--out", "a.csv", "--valve-lag", "0.5"],
            ["excite", "--out", "a.csv", "--rig", "--valve-lag", "-1"],
        ],
    ),
    "cli-position-delay": (
        "--position-delay",
        [
            ["excite", "--out", "a.csv", "--position-delay", "0.02"],
            ["excite", "--out", "a.csv", "--position-delay", "0.0025"],
            ["identify", "x.csv", "--out", "fit", "--position-delay", "-0.1"],
            ["identify", "x.csv", "--out", "fit", "--position-delay", "nan"],
            ["identify", "x.csv", "--out", "fit", "--position-delay", "soon"],
        ],
    ),
    "cli-max-position-delay": (
        "--max-position-delay",
        [
            ["identify", "x.csv", "--out", "fit", "--position-delay", "auto", "--max-position-delay", "0"],
            ["identify", "x.csv", "--out", "fit", "--position-delay", "auto", "--max-position-delay", "-inf"],
            ["identify", "x.csv", "--out", "fit", "--position-delay", "0.01", "--max-position-delay", "0.02"],
        ],
    ),
    "cli-excite": (
        "--",
        [
            ["excite", "--out", "a.csv", "--duration", "1"],
            ["excite", "--out", "a.csv", "--rate", "50"],
            ["excite", "--out", "a.csv", "--band", "0,49"],
            ["excite", "--out", "a.csv", "--noise", "-1"],
            ["excite", "--out", "a.csv", "--seed", "-1"],
        ],
    ),
    "cli-bench-counts": ("--n", [["bench", "--n", "0"], ["bench", "--n", "-5"]]),
    "cli-bench-duration": ("--duration", [["bench", "--duration", "nan"], ["bench", "--duration", "inf"]]),
    "cli-bench-json": (
        "forbidden",
        [
            [
                "bench",
                "--n",
                "1",
                "--duration",
                "0.01",
                "--repeat",
                "1",
                "--no-extras",
                "--json",
                "/proc/forbidden/b.json",
            ]
        ],
    ),
}


@pytest.mark.parametrize("row", list(CLI_ROWS))
def test_cli_row(row, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # default --out folders land here
    needle, argvs = CLI_ROWS[row]
    for argv in argvs:
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse errors
            code = exc.code
        out, err = capsys.readouterr()
        assert code == 2, (argv, out, err)
        assert err.count("\n") == 1 and err.endswith("\n"), (argv, err)
        assert "Traceback" not in err
        assert needle in err, (argv, err)


# -- the table in docs/inputs.md and the rows above stay in step -------------------------------------
def _doc_ids() -> list[str]:
    ids = []
    for line in DOC.read_text().split("## Known gaps")[0].splitlines():
        m = re.match(r"\|\s*`([^`]+)`\s*\|", line)
        if m:
            ids.append(m.group(1))
    return ids


def test_every_documented_row_has_a_test():
    ids = _doc_ids()
    assert len(ids) == len(set(ids)), "duplicate IDs in docs/inputs.md"
    tested = set(API_ROWS) | set(CLI_ROWS) | {"nan-inf"}
    assert set(ids) == tested, (sorted(set(ids) - tested), sorted(tested - set(ids)))


# -- properties (hypothesis) -------------------------------------------------------------------------
_finite = {"allow_nan": False, "allow_infinity": False}


def _near(value: float, rel: float = 0.5):
    lo, hi = sorted((value * (1 - rel), value * (1 + rel)))
    return st.floats(lo, hi, **_finite)


_params = st.builds(
    MuscleParams,
    F0=_near(-103.36),
    F1=_near(7.1975e-4),
    K0=_near(1.5010e4),
    K1=_near(-5.703e-2),
    B0=_near(52.08),
    B1=_near(-1.245e-4),
    B0d=st.none() | _near(60.0),
    B1d=st.none() | _near(-2e-4),
    mass_kg=st.floats(0.01, 100.0, **_finite),
)


def _eq1_exact(p: MuscleParams, pressure: float, x: float, xd: float, mode: int) -> Fraction:
    """Eq. (1)-(5) in exact rational arithmetic: F(P) - K(P)*x - B(P)*xd."""
    q = Fraction
    b0, b1 = (p.B0, p.B1) if mode == INFLATING else (p.deflation_B0, p.deflation_B1)
    big_f = q(p.F0) + q(p.F1) * q(pressure)
    big_k = q(p.K0) + q(p.K1) * q(pressure)
    big_b = q(b0) + q(b1) * q(pressure)
    return big_f - big_k * q(x) - big_b * q(xd)


@settings(max_examples=300, deadline=None)
@given(
    _params,
    st.floats(0.0, 1.0e7, **_finite),
    st.floats(*SLIDER_RANGE_M, **_finite),
    st.floats(-10.0, 10.0, **_finite),
    st.sampled_from([INFLATING, DEFLATING]),
    st.booleans(),
)
def test_property_force_law_matches_an_independent_eq1(p, pressure, x, xd, mode, tension_only):
    got = muscle_force(p, pressure, x, xd, mode=mode, tension_only=tension_only)
    exact = _eq1_exact(p, pressure, x, xd, mode)
    if tension_only:
        exact = max(exact, Fraction(0))
    b0, b1 = (p.B0, p.B1) if mode == INFLATING else (p.deflation_B0, p.deflation_B1)
    # Error bound of the float evaluation: a few ulps of the sum of the magnitudes of its terms.
    scale = sum(abs(t) for t in (p.F0, p.F1 * pressure, p.K0 * x, p.K1 * pressure * x, b0 * xd, b1 * pressure * xd))
    assert math.isfinite(got)
    assert abs(Fraction(got) - exact) <= 8 * np.finfo(float).eps * scale
    if tension_only:
        assert got >= 0.0


@st.composite
def _references(draw):
    lo, hi = REFERENCE_BAND_M
    offset = draw(st.floats(lo, hi, **_finite))
    amplitude = draw(st.floats(0.0, min(offset - lo, hi - offset, 0.028), **_finite))
    kind = draw(st.sampled_from(["sine", "step", "chirp"]))
    if kind == "sine":
        omega = draw(st.floats(0.01, 100.0, **_finite))
        return Sine(amplitude_m=amplitude, omega_rad_s=omega, offset_m=offset)
    if kind == "chirp":
        return Chirp(amplitude_m=amplitude, offset_m=offset, f0_hz=draw(st.floats(0.01, 50.0)), f1_hz=2.0)
    final = draw(st.floats(lo, hi, **_finite))
    return Step(amplitude_m=final - offset, initial_m=offset, t_step_s=draw(st.floats(0.0, 1.0)))


@st.composite
def _limits(draw):
    low = draw(st.floats(0.0, 5.0e6, **_finite))
    high = draw(st.floats(low + 1.0, 1.0e7, **_finite))
    return low, high


_CORNERS = dict(corner_params())
_states = st.tuples(st.floats(*SLIDER_RANGE_M, **_finite), st.floats(-1.0, 1.0, **_finite))


@settings(max_examples=150, deadline=None)
@given(
    st.sampled_from(["ndobc", "ndobc-no-observer", "pid", "constant"]),
    st.sampled_from(["100hz", "paper"]),
    st.sampled_from([100.0, 1000.0]),
    st.sampled_from([label for label, _ in corner_params()[::9]] + ["C1", "C2"]),
    _limits(),
    _references(),
    st.lists(st.tuples(_states, st.floats(0.0, 1.0e7, **_finite)), min_size=1, max_size=25),
)
def test_property_presets_give_finite_pressure_inside_the_limits(
    kind, preset, rate, model_name, limits, reference, samples
):
    """Any preset on any model of the box, any limits, states and references inside the documented
    ranges, and applied pressures anywhere in the plant's range: a finite pressure inside the limits."""
    model = muscle_set(model_name) if model_name in ("C1", "C2") else _CORNERS[model_name]
    ctrl = make_controller(kind, preset=preset, control_rate_hz=rate, model=model, pressure_limits_pa=limits)
    for k, ((x, xd), applied) in enumerate(samples):
        t = k * ctrl.dt_s
        p = ctrl.compute(t, x, xd, *reference(t))
        assert math.isfinite(p) and limits[0] <= p <= limits[1]
        ctrl.notify_applied(applied)  # the plant may clamp differently (its own supply limits)
