"""Realistic sensing (pm_mujoco.core.sensing) and its use in run_closed_loop(sensor=...).

The stream tests are pure Python; the closed-loop ones are 1-3 s runs at 100 Hz.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from controllers.constant import ConstantPressure
from controllers.presets import make_controller
from pm_mujoco.core.references import Sine
from pm_mujoco.core.sensing import NOISE_BLOCK, Sensor
from pm_mujoco.sim.rollout import run_closed_loop

T = 0.01  # control period [s]


def _stream_readings(sensor: Sensor, xs, xds=None) -> np.ndarray:
    stream = sensor.make_stream(T)
    xds = np.zeros_like(xs) if xds is None else xds
    return np.array([stream.measure(float(x), float(v)) for x, v in zip(xs, xds, strict=True)])


def _run(kind: str = "ndobc", sensor: Sensor | None = None, duration_s: float = 2.0, **kw):
    return run_closed_loop(make_controller(kind), Sine(), duration_s=duration_s, sensor=sensor, **kw)


# -- the measurement model ---------------------------------------------------------------------
def test_default_sensor_is_exact_and_passes_values_through():
    sensor = Sensor()
    assert sensor.is_exact and not sensor.differentiates and sensor.describe() == "exact"
    xs = np.linspace(-0.01, 0.05, 50)
    xds = np.linspace(-0.3, 0.3, 50)
    out = _stream_readings(sensor, xs, xds)
    assert np.array_equal(out[:, 0], xs) and np.array_equal(out[:, 1], xds)


def test_same_seed_same_noise_and_reset_restarts_the_stream():
    sensor = Sensor(position_noise_std_m=5e-6, seed=7)
    xs = np.full(3 * NOISE_BLOCK // 2, 0.01)  # crosses a block boundary of the generator
    a = _stream_readings(sensor, xs)
    assert np.array_equal(a, _stream_readings(Sensor(position_noise_std_m=5e-6, seed=7), xs))
    stream = sensor.make_stream(T)
    first = [stream.measure(0.01, 0.0) for _ in range(10)]
    stream.reset()
    assert [stream.measure(0.01, 0.0) for _ in range(10)] == first
    other = _stream_readings(Sensor(position_noise_std_m=5e-6, seed=8), xs)
    assert not np.array_equal(a[:, 0], other[:, 0])


def test_noise_statistics_match_the_setting():
    std = 5e-6
    n = 20000
    xs = np.linspace(0.0, 0.03, n)  # the noise does not depend on the state
    out = _stream_readings(Sensor(position_noise_std_m=std, velocity="exact", seed=3), xs)
    err = out[:, 0] - xs
    assert abs(np.std(err) / std - 1.0) < 0.10
    assert abs(np.mean(err)) < 5 * std / math.sqrt(n)  # zero mean
    assert abs(np.corrcoef(err[:-1], err[1:])[0, 1]) < 0.05  # white
    assert np.array_equal(out[:, 1], np.zeros(n))  # velocity="exact" passes xd through


def test_quantisation_is_exact():
    q = 1e-5
    xs = np.random.default_rng(0).uniform(-0.01, 0.05, 2000)
    out = _stream_readings(Sensor(encoder_resolution_m=q, velocity="exact"), xs)
    expected = np.array([round(x / q) * q for x in xs])
    assert np.array_equal(out[:, 0], expected)
    assert np.max(np.abs(out[:, 0] - xs)) <= q / 2 * (1 + 1e-9)
    # A position already on the grid reads exactly; the reading is a multiple of q.
    assert _stream_readings(Sensor(encoder_resolution_m=q), np.array([0.0123]))[0, 0] == round(0.0123 / q) * q
    k = out[:, 0] / q
    assert np.allclose(k, np.round(k), rtol=0, atol=1e-6)


def test_noise_then_quantisation_reads_on_the_grid():
    q = 1e-5
    xs = np.linspace(0.0, 0.01, 300)
    out = _stream_readings(Sensor(position_noise_std_m=5e-6, encoder_resolution_m=q, seed=1), xs)
    k = out[:, 0] / q
    assert np.allclose(k, np.round(k), rtol=0, atol=1e-6)
    assert np.max(np.abs(out[:, 0] - xs)) < q / 2 + 6 * 5e-6


def test_delay_is_exactly_one_sample():
    xs = np.linspace(0.0, 0.02, 40)
    xds = np.linspace(0.1, -0.1, 40)
    plain = _stream_readings(Sensor(position_noise_std_m=2e-6, seed=5), xs, xds)
    late = _stream_readings(Sensor(position_noise_std_m=2e-6, delay_samples=1, seed=5), xs, xds)
    assert np.array_equal(late[1:], plain[:-1])
    assert np.array_equal(late[0], plain[0])  # no older reading at the first sample
    exact_late = _stream_readings(Sensor(delay_samples=1), xs, xds)  # a delay alone delays xd too
    assert np.array_equal(exact_late[1:, 0], xs[:-1]) and np.array_equal(exact_late[1:, 1], xds[:-1])


def test_differenced_velocity_and_its_filter():
    xs = 0.01 + 0.002 * np.arange(6) ** 2 * T  # some motion; true xd ignored
    out = _stream_readings(Sensor(velocity="difference"), xs, np.full(6, 99.0))
    assert out[0, 1] == 0.0  # no previous position: at rest
    assert np.array_equal(out[1:, 1], np.array([(b - a) / T for a, b in itertools.pairwise(xs)]))
    tf = 0.02
    filt = _stream_readings(Sensor(velocity="difference", velocity_filter_s=tf), xs)
    v = 0.0
    for k in range(1, 6):
        v = (tf * v + T * out[k, 1]) / (tf + T)
        assert filt[k, 1] == v
    assert Sensor(position_noise_std_m=1e-6).differentiates  # auto: imperfect position -> difference
    assert not Sensor(delay_samples=1).differentiates


# -- in the closed loop ------------------------------------------------------------------------
def test_exact_sensor_run_is_bit_identical_to_no_sensor():
    a = _run(sensor=None)
    b = _run(sensor=Sensor())
    for name in ("x_m", "xd_m_per_s", "pressure_cmd_pa", "disturbance_estimate_n"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert a.x_measured_m is None and "sensor" not in a.meta
    assert np.array_equal(b.x_measured_m, b.x_m) and b.meta["sensor"] == "exact"


def test_recorded_state_stays_true_and_measured_channels_are_recorded(tmp_path):
    sensor = Sensor(position_noise_std_m=2e-5, velocity="exact", seed=2)
    traj = _run(sensor=sensor, duration_s=1.0)
    noise = traj.x_measured_m - traj.x_m
    assert 0.5 * 2e-5 < np.std(noise) < 1.5 * 2e-5  # the controller saw noise ...
    assert np.array_equal(traj.xd_measured_m_per_s, traj.xd_m_per_s)  # ... and the exact velocity
    assert traj.meta["sensor"].startswith("noise 20 um")
    header = traj.to_csv(tmp_path / "t.csv").read_text().splitlines()[0].split(",")
    assert header[-2:] == ["x_measured_m", "xd_measured_m_per_s"] and header[:2] == ["t_s", "x_m"]


def test_noise_degrades_ndobc_and_never_gives_nan():
    exact = _run(duration_s=3.0).metrics().rms_mm
    for seed in (0, 1):
        traj = _run(sensor=Sensor(position_noise_std_m=5e-5, velocity="exact", seed=seed), duration_s=3.0)
        assert not traj.diverged and np.all(np.isfinite(traj.x_m)) and np.all(np.isfinite(traj.pressure_pa))
        assert traj.metrics().rms_mm > 1.5 * exact


def test_closed_loop_readings_follow_the_model():
    """In the loop: the reading is the true state through the stream (noise, grid, difference, delay)."""
    q = 1e-5
    sensor = Sensor(position_noise_std_m=3e-6, encoder_resolution_m=q, delay_samples=1)
    # An open-loop pressure: the mass moves whatever the readings, so every sample is checked.
    traj = run_closed_loop(ConstantPressure(2.0e5), Sine(), duration_s=1.0, sensor=sensor)
    assert np.ptp(traj.x_m) > 0.005
    y, v = traj.x_measured_m, traj.xd_measured_m_per_s
    k = y / q
    assert np.allclose(k, np.round(k), rtol=0, atol=1e-6)
    assert np.max(np.abs(y[1:] - traj.x_m[:-1])) < q / 2 + 6 * 3e-6  # last sample's position
    assert v[0] == 0.0 and v[1] == 0.0  # delayed first difference (at rest)
    assert np.allclose(v[2:], np.diff(y[1:]) / T, rtol=1e-12, atol=1e-12)


CONDITIONS = {
    "noise": Sensor(position_noise_std_m=5e-6),
    "encoder": Sensor(encoder_resolution_m=1e-5),
    "delay": Sensor(delay_samples=1),
    "differenced": Sensor(velocity="difference"),
    "all": Sensor(position_noise_std_m=5e-6, encoder_resolution_m=1e-5, delay_samples=1),
}


#: Measured: the time [s] at which each controller's 2 s sine run takes the safety stop under
#: each condition (every one does; noise and the encoder imply a differenced velocity).
STOP_TIME_S = {
    "ndobc": {"noise": 0.035, "encoder": 0.035, "delay": 0.015, "differenced": 0.035, "all": 0.015},
    "ndobc-no-observer": {"noise": 0.042, "encoder": 0.042, "delay": 0.016, "differenced": 0.042, "all": 0.016},
    "pid": {"noise": 0.045, "encoder": 0.045, "delay": 0.021, "differenced": 0.045, "all": 0.021},
    "pid-plain": {"noise": 0.087, "encoder": 0.087, "delay": 0.026, "differenced": 0.087, "all": 0.025},
}


@pytest.mark.parametrize("kind", ["ndobc", "ndobc-no-observer", "pid", "pid-plain"])
@pytest.mark.parametrize("condition", CONDITIONS)
def test_imperfect_sensing_ends_in_the_safety_stop_at_the_measured_time(kind, condition):
    """Every shipped 100 Hz design takes the safety stop once the velocity is differenced or the
    measurement is one sample late (docs/rig.md; scripts/sensing_table.py):
    they were tuned on the exact state and have no margin for that lag. Pinned: the clean stop
    at an end stop, at the measured time (to the 1 ms physics step), with every channel finite.
    A retuned design that changes an outcome must update ``STOP_TIME_S`` and the README.
    """
    traj = _run(kind, CONDITIONS[condition], 2.0, on_divergence="return")
    for name in (
        "x_m",
        "xd_m_per_s",
        "pressure_cmd_pa",
        "pressure_pa",
        "x_measured_m",
        "xd_measured_m_per_s",
    ):
        assert np.all(np.isfinite(getattr(traj, name))), name
    assert traj.diverged, f"{kind} under {condition} no longer diverges (rms {traj.metrics().rms_mm:.4g} mm)"
    assert traj.divergence.startswith("diverged at t=") and ": end stop: " in traj.divergence
    assert traj.divergence_time_s == pytest.approx(STOP_TIME_S[kind][condition], abs=5e-4), traj.divergence


@pytest.mark.parametrize("kind", ["ndobc", "ndobc-no-observer", "pid"])
def test_with_the_exact_velocity_noise_and_quantisation_cost_little(kind):
    """README: "With the exact velocity, noise and quantisation cost little": 5 um noise or a
    10 um encoder with the exact velocity change the sine RMS by under 5 % (measured at most 2.9 %,
    NDOBC with the encoder), where a differenced velocity ends in the safety stop (above)."""
    exact = _run(kind).metrics().rms_mm
    for sensor in (
        Sensor(position_noise_std_m=5e-6, velocity="exact"),
        Sensor(encoder_resolution_m=1e-5, velocity="exact"),
    ):
        traj = _run(kind, sensor)
        assert not traj.diverged
        assert abs(traj.metrics().rms_mm / exact - 1.0) < 0.05, sensor.describe()


def test_sensor_argument_is_checked():
    with pytest.raises(ValueError, match="`sensor`"):
        _run(sensor={"position_noise_std_m": 1e-6})


def test_sensing_table_script_prints_the_markdown_table():
    import runpy

    script = runpy.run_path(str(Path(__file__).resolve().parent.parent / "scripts" / "sensing_table.py"))
    lines = script["table"](duration_s=1.5).splitlines()
    assert len(lines) == 2 + 3  # header, rule, one row per controller
    ncols = len(script["conditions"]()) + 1
    assert all(line.count("|") == ncols + 1 for line in lines)
    assert lines[2].startswith("| NDOBC (100hz) | ") and "nan" not in "".join(lines)
