"""Determinism: the same inputs (and seed) give bit-identical trajectories.

Across repeated runs in one process (fresh or reused controller and plant objects), across
processes, across the two force paths where both apply (symmetric damping), and for seeded
sensing. The batched loop's lane-by-lane identity with the scalar loop is in
tests/test_batch.py, the suite's "same seed, same episode" in tests/test_suite.py.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys

import numpy as np
import pytest

from controllers.constant import ConstantPressure
from controllers.presets import CONTROLLER_KINDS, make_controller
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import MultiStep, Sine, Step
from pm_mujoco.core.sensing import Sensor
from pm_mujoco.sim.plant import Plant
from pm_mujoco.sim.rollout import _FIELDS, run_closed_loop

CHANNELS = tuple(name for name, _ in _FIELDS)


def _equal(a, b) -> bool:
    return all(np.array_equal(getattr(a, n), getattr(b, n), equal_nan=True) for n in CHANNELS)


def _digest(traj) -> str:
    h = hashlib.sha256()
    for name in CHANNELS:
        h.update(np.ascontiguousarray(getattr(traj, name), dtype="<f8").tobytes())
    return h.hexdigest()


def _run(kind="ndobc", reference=None, plant="C2", backend="native", duration_s=2.0, **kw):
    return run_closed_loop(
        make_controller(kind),
        reference or Sine(),
        PlantConfig(muscle=muscle_set(plant)),
        backend=backend,
        duration_s=duration_s,
        **kw,
    )


@pytest.mark.parametrize("kind", CONTROLLER_KINDS)
def test_two_runs_are_bit_identical(kind):
    a = _run(kind, record_true_disturbance=True)
    b = _run(kind, record_true_disturbance=True)
    assert _equal(a, b)
    assert kind == "constant" or np.ptp(a.x_m) > 1e-3  # a trajectory worth comparing


def test_reused_controller_and_plant_equal_fresh_objects():
    """Everything a run depends on is reset: reusing the objects after another run (other
    reference, other start) changes nothing."""
    config = PlantConfig(muscle=muscle_set("C1"))
    fresh = run_closed_loop(make_controller("ndobc"), Sine(), config, duration_s=2.0)
    ctrl, plant = make_controller("ndobc"), Plant(config)
    run_closed_loop(ctrl, MultiStep(), plant=plant, duration_s=3.0, x0_m=0.02)
    again = run_closed_loop(ctrl, Sine(), plant=plant, duration_s=2.0)
    assert _equal(fresh, again)


_CHILD = """
import hashlib, numpy as np
from controllers.constant import ConstantPressure
from controllers.presets import make_controller
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import Sine
from pm_mujoco.sim.rollout import _FIELDS, run_closed_loop
from pm_mujoco.core.sensing import Sensor
sensor = Sensor(position_noise_std_m=5e-6, encoder_resolution_m=1e-5, velocity="exact", seed=11)
t = run_closed_loop(make_controller("ndobc"), Sine(), PlantConfig(muscle=muscle_set("C2")), duration_s=2.0,
                    sensor=sensor)
h = hashlib.sha256()
for name, _ in _FIELDS:
    h.update(np.ascontiguousarray(getattr(t, name), dtype="<f8").tobytes())
print(h.hexdigest())
"""


def test_bit_identical_across_processes():
    sensor = Sensor(position_noise_std_m=5e-6, encoder_resolution_m=1e-5, velocity="exact", seed=11)
    here = _digest(_run("ndobc", sensor=sensor))
    proc = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == here


@pytest.mark.parametrize("kind", ["ndobc", "pid"])
@pytest.mark.parametrize("reference", [Step(), Sine()], ids=["step", "sine"])
def test_hook_and_native_closed_loops_are_bit_identical(kind, reference):
    """With one damping set both force paths evaluate the same affine law in the same order
    (pm_mujoco.core.force_law.muscle_gain_bias), so even the closed loop, where every difference
    would be fed back, agrees to the last bit (measured: identical; not merely <= 1e-12)."""
    native = _run(kind, reference, backend="native", record_true_disturbance=True)
    hook = _run(kind, reference, backend="hook", record_true_disturbance=True)
    assert _equal(native, hook)


def test_hook_and_native_identical_with_valve_lag_and_friction():
    config = PlantConfig(muscle=muscle_set("C"), valve_time_constant_s=0.002, coulomb_friction_n=5.0)
    a, b = (
        run_closed_loop(make_controller("pid"), Sine(), config, backend=backend, duration_s=2.0, on_divergence="return")
        for backend in ("native", "hook")
    )
    assert _equal(a, b) and a.diverged == b.diverged


@pytest.mark.parametrize("velocity", ["exact", "auto"], ids=["exact-velocity", "differenced-and-delayed"])
def test_sensing_same_seed_identical_different_seed_different(velocity):
    """Seeded sensing is part of the inputs. With the exact velocity the NDOBC closes the loop on
    the readings; the differenced, delayed variant (where the 100 Hz presets take the safety stop
    at once, see tests/test_sensing.py) runs an open-loop pressure so that every sample counts."""

    def go(seed, backend="native"):
        delay = 0 if velocity == "exact" else 1
        sensor = Sensor(
            position_noise_std_m=5e-6,
            encoder_resolution_m=1e-5,
            delay_samples=delay,
            velocity=velocity,
            seed=seed,
        )
        ctrl = make_controller("ndobc") if velocity == "exact" else ConstantPressure(2.0e5)
        config = PlantConfig(muscle=muscle_set("C2"))
        return run_closed_loop(ctrl, Sine(), config, backend=backend, duration_s=2.0, sensor=sensor)

    a = go(3)
    assert _equal(a, go(3)) and np.array_equal(a.x_measured_m, go(3).x_measured_m)
    assert np.array_equal(a.xd_measured_m_per_s, go(3).xd_measured_m_per_s)
    assert _equal(a, go(3, backend="hook"))
    other = go(4)
    assert not np.array_equal(a.x_measured_m - a.x_m, other.x_measured_m - other.x_m)
    if velocity == "exact":  # the loop acts on the readings
        assert not np.array_equal(a.x_m, other.x_m)
