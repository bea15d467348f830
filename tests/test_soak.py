"""Soak: one simulated hour of random steps, NDOBC (100hz preset) on plant C2.

360,000 control samples at 100 Hz = 3.6 M RK4 physics steps: 35-65 s of wall time on the
2-core reference machine (38 s measured when idle, 64 s while others ran tests). Marked
``slow`` but *not* deselected by default, so the default ``pytest`` run (the one CI makes,
once) includes it; skip it locally with ``-m "not slow"``.

The reference is a seeded random walk of 720 levels held 5 s each, inside [2, 40] mm, with
steps of at most 15 mm. That envelope was checked step by step on C, C1 and C2 (largest
position 43.6 mm); beyond it the 100 Hz preset, saturating the pressure, overshoots into the
safety stop of the end stops: e.g. a 27 mm step (15 -> 42 mm) on all three plants, a 43 mm
step down, or 30 -> 45 mm on C2 (the stop is at 49.5 mm).

Checked:

* no divergence, no NaN;
* the error is bounded: over the last 2 s of every dwell ``max |e| < 10 um`` (1.1 um
  measured), and overall it never exceeds the largest step;
* the disturbance estimate does not drift. At the end of each dwell the mass is at rest, so
  the true lumped disturbance is ``w = M*g - f_model(P, x, xd)`` (the model's eq. 1 with
  ``xdd = 0``; it equals ``record_true_disturbance``'s value to 1e-15 there, without the cost
  of an ``mj_forward`` per sample). ``|w_hat - w| < 0.1 N`` at every dwell end (0.011 N
  measured) and the mean of ``w_hat - w`` over the last 10 minutes differs from that over
  the first 10 minutes by less than 0.01 N (5e-4 N measured).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from controllers.presets import make_controller
from pm_mujoco.core.force_law import muscle_force
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import MultiStep
from pm_mujoco.sim.rollout import run_closed_loop

DURATION_S = 3600.0
DWELL_S = 5.0
RATE_HZ = 100.0
LEVEL_RANGE_M = (0.002, 0.040)
MAX_STEP_M = 0.015
SEED = 20240607
SETTLED_WINDOW_S = 2.0
SETTLED_MAX_ERROR_M = 1.0e-5
W_MAX_ERROR_N = 0.1
W_MAX_DRIFT_N = 0.01


def random_walk_levels(n: int, rng: np.random.Generator) -> tuple[float, ...]:
    """``n`` levels starting at 15 mm, each step uniform in +-MAX_STEP_M, kept inside the range."""
    lo, hi = LEVEL_RANGE_M
    levels = [0.015]
    while len(levels) < n:
        candidate = levels[-1] + rng.uniform(-MAX_STEP_M, MAX_STEP_M)
        if lo <= candidate <= hi:
            levels.append(float(candidate))
    return tuple(levels)


@pytest.mark.slow
def test_one_simulated_hour_error_bounded_and_estimate_without_drift():
    levels = random_walk_levels(round(DURATION_S / DWELL_S), np.random.default_rng(SEED))
    reference = MultiStep(levels, dwell_s=DWELL_S)
    model = muscle_set("C")
    controller = make_controller("ndobc", preset="100hz", control_rate_hz=RATE_HZ, model=model)
    t0 = time.perf_counter()
    traj = run_closed_loop(
        controller,
        reference,
        PlantConfig(muscle=muscle_set("C2")),
        control_rate_hz=RATE_HZ,
        duration_s=DURATION_S,
        backend="native",
    )
    wall = time.perf_counter() - t0
    print(f"soak: {DURATION_S:g} s simulated in {wall:.1f} s wall")

    n_per_dwell = round(DWELL_S * RATE_HZ)
    assert traj.t_s.size == round(DURATION_S * RATE_HZ) + 1 and not traj.diverged
    for name in ("x_m", "xd_m_per_s", "pressure_pa", "disturbance_estimate_n"):
        assert np.all(np.isfinite(getattr(traj, name))), name

    e = traj.error_m
    steps = np.abs(np.diff((0.0, *levels)))
    assert np.max(np.abs(e)) <= np.max(steps) + 1e-12

    ends = np.arange(n_per_dwell - 1, traj.t_s.size - 1, n_per_dwell)  # last sample of each dwell
    assert ends.size == len(levels)
    window = round(SETTLED_WINDOW_S * RATE_HZ)
    settled = np.stack([e[i - window + 1 : i + 1] for i in ends])
    worst = np.max(np.abs(settled), axis=1)
    print(f"soak: settled max |e| {np.max(worst) * 1e6:.2f} um")
    assert np.max(worst) < SETTLED_MAX_ERROR_M, f"dwell {int(np.argmax(worst))}"

    w_rest = np.array(
        [model.weight_n - muscle_force(model, traj.pressure_pa[i], traj.x_m[i], traj.xd_m_per_s[i]) for i in ends]
    )
    dw = traj.disturbance_estimate_n[ends] - w_rest
    per_10_min = round(600.0 / DWELL_S)
    drift = np.mean(dw[-per_10_min:]) - np.mean(dw[:per_10_min])
    print(f"soak: |w_hat - w| max {np.max(np.abs(dw)):.4f} N, drift {drift:+.2e} N")
    assert np.max(np.abs(dw)) < W_MAX_ERROR_N
    assert abs(drift) < W_MAX_DRIFT_N
    assert np.ptp(w_rest) > 1.0  # the estimate really had something to track (C2 vs model C)
