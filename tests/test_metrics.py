"""Tests of pm_mujoco.core.metrics on hand-computed arrays."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pm_mujoco.core.metrics import TrackingMetrics, run_percentile, step_spec, tracking_metrics
from pm_mujoco.core.references import Chirp, Sine, Step

DT = 0.01


def _grid(t_end=10.0, dt=DT):
    return np.arange(round(t_end / dt) + 1) * dt


def test_pure_sine_error_rms_over_whole_periods():
    a = 0.002  # 2 mm error amplitude, period 1 s; window [1, 10] s is 9 whole periods + t=10
    t = np.arange(1000) * DT  # 0 .. 9.99 s: window [1, 9.99] is exactly 9 periods of 100 samples
    xr = np.full_like(t, 0.015)
    x = xr + a * np.sin(2 * np.pi * t)
    m = tracking_metrics(t, x, xr, np.zeros_like(t))
    assert m.rms_mm == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-12)
    assert m.max_abs_mm == pytest.approx(2.0, rel=1e-12)  # sin = 1 at t = k + 0.25 (on the grid)
    assert m.final_error_mm == pytest.approx(2.0 * math.sin(2 * np.pi * 9.99), abs=1e-12)
    assert m.t_start_s == 1.0
    assert math.isnan(m.overshoot_percent) and math.isnan(m.settling_time_s)


def test_window_excludes_early_samples_and_final_error_is_signed():
    t = _grid(2.0)  # 201 samples
    xr = np.zeros_like(t)
    x = np.where(t < 1.0, 1.0, -0.003)  # huge error before 1 s, -3 mm after
    m = tracking_metrics(t, x, xr, np.zeros_like(t))
    assert m.rms_mm == pytest.approx(3.0)
    assert m.max_abs_mm == pytest.approx(3.0)
    assert m.final_error_mm == pytest.approx(-3.0)
    m0 = tracking_metrics(t, x, xr, np.zeros_like(t), t_start_s=0.0)
    n_big = int(np.count_nonzero(t < 1.0))  # 100
    assert m0.rms_mm == pytest.approx(1e3 * math.sqrt((n_big * 1.0 + (t.size - n_big) * 0.003**2) / t.size))
    assert m0.max_abs_mm == pytest.approx(1000.0)


def test_pressure_range_and_rate():
    t = _grid(3.0)
    p = 2e5 + 1e5 * t  # ramp at 100 kPa/s
    p[t < 1.0] = 9e5  # outside the window: ignored (including the jump at t = 1 s)
    z = np.zeros_like(t)
    m = tracking_metrics(t, z, z, p)
    assert m.pressure_min_kpa == pytest.approx(300.0)
    assert m.pressure_max_kpa == pytest.approx(500.0)
    assert m.pressure_rate_rms_kpa_per_s == pytest.approx(100.0, rel=1e-9)


def test_pressure_rate_rms_alternating():
    # 0, 1, 0, 1 kPa every 10 ms: |dP/dt| = 100 kPa/s for every pair -> RMS 100 kPa/s.
    t = np.array([1.0, 1.01, 1.02, 1.03])
    p = np.array([0.0, 1000.0, 0.0, 1000.0])
    z = np.zeros(4)
    m = tracking_metrics(t, z, z, p)
    assert m.pressure_rate_rms_kpa_per_s == pytest.approx(100.0)
    # Unequal spacing: rates 1000 Pa / 0.01 s and 1000 Pa / 0.02 s -> 100, 50 kPa/s.
    m2 = tracking_metrics(np.array([1.0, 1.01, 1.03]), z[:3], z[:3], np.array([0.0, 1000.0, 0.0]))
    assert m2.pressure_rate_rms_kpa_per_s == pytest.approx(math.sqrt((100.0**2 + 50.0**2) / 2))


# Hand-made step response, step 0 -> 10 mm at t = 0, dt = 0.1 s.
#   index      0     1      2      3       4       5       6        7        8     9     10
#   x [mm]     0     5      9      11.2    10.5    9.9     10.15    10.05    10    10    10
#   |x-x1|     10    5      1      1.2     0.5     0.1     0.15     0.05     0     0     0
# Band 2 % of 10 mm = 0.2 mm: last sample outside is index 4 (t = 0.4 s), so the
# settling time is t[5] - 0 = 0.5 s. Overshoot = (11.2 - 10) / 10 = 12 %.
STEP_T = np.arange(11) * 0.1
STEP_X_MM = np.array([0.0, 5.0, 9.0, 11.2, 10.5, 9.9, 10.15, 10.05, 10.0, 10.0, 10.0])


def test_known_overshoot_and_settling():
    x = STEP_X_MM / 1e3
    xr = np.full_like(x, 0.01)
    m = tracking_metrics(STEP_T, x, xr, np.zeros_like(x), t_start_s=0.0, step=(0.0, 0.0, 0.01))
    assert m.overshoot_percent == pytest.approx(12.0, rel=1e-9)
    assert m.settling_time_s == pytest.approx(0.5, abs=1e-12)
    assert m.final_error_mm == pytest.approx(0.0, abs=1e-12)


def test_step_down_mirror_gives_same_overshoot_and_settling():
    x = (20.0 - STEP_X_MM) / 1e3  # 20 mm -> 10 mm, undershoot to 8.8 mm
    xr = np.full_like(x, 0.01)
    m = tracking_metrics(STEP_T, x, xr, np.zeros_like(x), t_start_s=0.0, step=(0.0, 0.02, 0.01))
    assert m.overshoot_percent == pytest.approx(12.0, rel=1e-9)
    assert m.settling_time_s == pytest.approx(0.5, abs=1e-12)


def test_step_time_offsets_and_excludes_earlier_samples():
    # Prepend 5 samples before t_step = 0.5 s that would count as huge overshoot if included.
    t = np.arange(16) * 0.1
    x = np.concatenate([np.full(5, 0.05), STEP_X_MM / 1e3])
    m = tracking_metrics(t, x, np.zeros_like(t), np.zeros_like(t), t_start_s=0.0, step=(0.5, 0.0, 0.01))
    assert m.overshoot_percent == pytest.approx(12.0, rel=1e-9)
    assert m.settling_time_s == pytest.approx(0.5, abs=1e-9)  # t[10] = 1.0 s minus 0.5 s


def test_overshoot_floored_at_zero_and_settled_from_start():
    x = np.array([0.00999, 0.00999, 0.01, 0.01])  # within 2 % of 10 mm from the first sample, below target
    t = np.array([0.0, 0.1, 0.2, 0.3])
    m = tracking_metrics(t, x, x, np.zeros(4), t_start_s=0.0, step=(0.0, 0.0, 0.01))
    assert m.overshoot_percent == 0.0
    assert m.settling_time_s == 0.0


def test_never_settles_is_inf():
    x = STEP_X_MM.copy() / 1e3
    x[-1] = 0.0105  # last sample outside the band
    m = tracking_metrics(STEP_T, x, x, np.zeros_like(x), t_start_s=0.0, step=(0.0, 0.0, 0.01))
    assert m.settling_time_s == math.inf
    d = m.to_dict()
    assert d["settling_time_s"] is None


def test_to_dict_is_json_safe_and_complete():
    t = _grid(2.0)
    z = np.zeros_like(t)
    m = tracking_metrics(t, z, z, z)
    d = m.to_dict()
    assert set(d) == {
        "rms_mm",
        "max_abs_mm",
        "final_error_mm",
        "overshoot_percent",
        "settling_time_s",
        "pressure_min_kpa",
        "pressure_max_kpa",
        "pressure_rate_rms_kpa_per_s",
        "t_start_s",
    }
    assert d["overshoot_percent"] is None and d["settling_time_s"] is None
    assert d["rms_mm"] == 0.0 and type(d["rms_mm"]) is float
    json.dumps(d, allow_nan=False)
    assert isinstance(m, TrackingMetrics)
    with pytest.raises(AttributeError):
        m.rms_mm = 1.0  # type: ignore[misc]


def test_step_spec():
    assert step_spec(Step()) == (0.0, 0.0, 0.015)
    down = Step(amplitude_m=-0.01, t_step_s=2.0, initial_m=0.02)
    assert step_spec(down) == pytest.approx((2.0, 0.02, 0.01))
    assert step_spec(Step(amplitude_m=0.0, initial_m=0.01)) is None  # a hold, not a step
    assert step_spec(Sine()) is None
    assert step_spec(Chirp()) is None


def test_with_step_reference_end_to_end():
    ref = Step()
    t = _grid(10.0)
    xr, _, _ = ref.sample(t)
    x = 0.015 * (1 - np.exp(-t / 0.2))  # first-order lag, tau = 0.2 s: no overshoot
    m = tracking_metrics(t, x, xr, np.zeros_like(t), step=step_spec(ref))
    assert m.overshoot_percent == 0.0
    # |x - x1| = 15 mm * exp(-t/tau) > 0.3 mm until t = tau * ln(50) = 0.7824 s; grid 10 ms.
    t_exact = 0.2 * math.log(50.0)
    assert m.settling_time_s == pytest.approx(math.ceil(t_exact / DT) * DT, abs=1e-9)


# -- validation -------------------------------------------------------------------------


def _ok():
    t = _grid(2.0)
    z = np.zeros_like(t)
    return t, z.copy(), z.copy(), z.copy()


@pytest.mark.parametrize("which", [0, 1, 2, 3])
def test_nan_input_raises(which):
    names = ["t_s", "x_m", "xr_m", "pressure_pa"]
    args = list(_ok())
    args[which][150] = math.nan
    with pytest.raises(ValueError, match=names[which]):
        tracking_metrics(*args)


def test_unequal_lengths_raise():
    t, x, xr, p = _ok()
    with pytest.raises(ValueError, match="xr_m"):
        tracking_metrics(t, x, xr[:-1], p)
    with pytest.raises(ValueError, match="pressure_pa"):
        tracking_metrics(t, x, xr, p[:-1])


def test_non_monotonic_time_raises():
    t, x, xr, p = _ok()
    t[120] = t[119]
    with pytest.raises(ValueError, match=r"t_s.*increasing"):
        tracking_metrics(t, x, xr, p)


def test_too_few_samples_in_window_raise():
    t, x, xr, p = _ok()
    with pytest.raises(ValueError, match="t_start_s"):
        tracking_metrics(t, x, xr, p, t_start_s=2.0)  # only t = 2.0 s
    tracking_metrics(t, x, xr, p, t_start_s=1.99)  # two samples: fine
    with pytest.raises(ValueError, match="t_start_s"):
        tracking_metrics(t, x, xr, p, t_start_s=math.nan)


def test_2d_input_raises():
    t, x, xr, p = _ok()
    with pytest.raises(ValueError, match="x_m"):
        tracking_metrics(t, np.stack([x, x]), xr, p)


@pytest.mark.parametrize(
    ("step", "match"),
    [
        ((0.0, 0.01, 0.01), "step"),  # zero size
        ((0.0, 0.0), "step"),
        ((math.nan, 0.0, 0.01), "t_step_s"),
        ((5.0, 0.0, 0.01), "step"),  # no sample after the step
        ("abc", "step"),
    ],
)
def test_bad_step_raises(step, match):
    t, x, xr, p = _ok()
    with pytest.raises(ValueError, match=match):
        tracking_metrics(t, x, xr, p, step=step)


def test_run_percentile_is_one_runs_value_and_counts_failures():
    values = np.arange(1.0, 21.0)  # 1..20
    assert run_percentile(values, 50) == 10.0
    assert run_percentile(values, 95) == 19.0
    assert run_percentile(np.array([1.0, 2.0, math.inf, math.inf]), 95) == math.inf
    assert run_percentile(np.array([1.0, 2.0, math.inf, math.inf]), 50) == 2.0
