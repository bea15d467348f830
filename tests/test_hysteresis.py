"""The play-operator hysteresis of the muscle force (pm_mujoco.core.hysteresis)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from pm_mujoco.core import hysteresis
from pm_mujoco.core.hysteresis import HysteresisParams
from pm_mujoco.core.params import muscle_set


def run_path(params: HysteresisParams, pressures, state=None):
    """Drive the operators through ``pressures`` [Pa]; return the states and forces after each value."""
    state = hysteresis.initial_state(params, float(pressures[0])) if state is None else state
    states, forces = [], []
    for p in pressures:
        state = hysteresis.update_state(params, state, float(p))
        states.append(state)
        forces.append(hysteresis.hysteresis_force_n(params, state, float(p)))
    return states, np.array(forces)


def triangle(low: float, high: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """A slow pressure triangle sampled every ``step`` Pa: the rising and the falling half."""
    up = np.arange(low, high + 0.5 * step, step)
    return up, up[::-1]


@pytest.mark.parametrize("width_n", [3.0, 12.0, 40.0])
@pytest.mark.parametrize("elements", [1, 4, 9])
def test_slow_triangle_loop_width_equals_the_parameter(width_n, elements):
    params = HysteresisParams(width_n=width_n, transition_pa=1.0e5, elements=elements)
    up, down = triangle(0.0, 5.0e5, 500.0)
    _, f_up = run_path(params, up)
    states, _ = run_path(params, up)
    _, f_down = run_path(params, down, state=states[-1])
    f_down_at_up = f_down[::-1]  # the falling branch at the rising branch's pressures
    gap = f_down_at_up - f_up
    # At least transition_pa past both reversals (0 and 500 kPa) the loop has its full width.
    middle = (up >= 1.0e5) & (up <= 4.0e5)
    assert np.all(np.abs(gap[middle] - width_n) <= 0.02 * width_n)
    # The rising branch pulls W/2 less, the falling W/2 more.
    assert f_up[middle] == pytest.approx(-0.5 * width_n, rel=1e-9)
    assert f_down_at_up[middle] == pytest.approx(0.5 * width_n, rel=1e-9)
    # Near the reversals the loop narrows (a real loop, not a constant offset).
    if width_n > 0:
        assert gap[-1] == pytest.approx(0.0, abs=1e-9 * width_n)


def test_quasi_static_pressure_length_loop_width():
    """Set C in equilibrium, K(P)*x = F(P) - M*g + h: the loop is W/K(P) wide in contraction."""
    muscle = muscle_set("C")
    p_star = muscle.holding_pressure_pa(0.015)
    k_star = muscle.K0 + muscle.K1 * p_star
    width = hysteresis.width_for_stroke_fraction(0.15, 0.030, k_star)  # 15 % of a 30 mm stroke
    # K(P) > 0 only below 263 kPa: a 40 kPa transition lets the loop open fully by 214 kPa on the way down.
    params = HysteresisParams(width_n=width, transition_pa=4.0e4)
    up, down = triangle(0.0, 2.6e5, 100.0)
    states, f_up = run_path(params, up)
    _, f_down = run_path(params, down, state=states[-1])

    def contraction(p, h):
        return (muscle.F0 + muscle.F1 * p - muscle.weight_n + h) / (muscle.K0 + muscle.K1 * p)

    x_up = contraction(up, f_up)
    x_down = contraction(up, f_down[::-1])
    loop_at_p_star = np.interp(p_star, up, x_down - x_up)
    assert loop_at_p_star == pytest.approx(0.15 * 0.030, rel=0.02)
    assert 0.0149 < np.interp(p_star, up, 0.5 * (x_up + x_down)) < 0.0151


def test_wiping_out_a_minor_loop():
    """After a minor loop closes, the state is the major branch's state, exactly."""
    params = HysteresisParams()
    major = np.concatenate([np.arange(0.0, 3.0e5, 1e3), np.arange(3.0e5, 5.0e5 + 1, 1e3)])
    minor = np.concatenate(
        [
            np.arange(0.0, 3.0e5, 1e3),
            np.arange(3.0e5, 2.2e5, -1e3),  # down 80 kPa (less than the transition)
            np.arange(2.2e5, 2.6e5, 1e3),  # up 40 kPa: an inner loop
            np.arange(2.6e5, 2.4e5, -1e3),
            np.arange(2.4e5, 3.0e5, 1e3),  # back to the start of the minor loop
            np.arange(3.0e5, 5.0e5 + 1, 1e3),
        ]
    )
    s_major, f_major = run_path(params, major)
    s_minor, f_minor = run_path(params, minor)
    # The minor loop changed the force (it is not trivially invisible) ...
    i_low = np.flatnonzero(minor == 2.2e5)[1]  # the minor loop's low point (the first is on the way up)
    assert f_minor[i_low] > f_major[np.flatnonzero(major == 2.2e5)[0]] + 0.3 * params.width_n
    # ... and closing it at 300 kPa returns to the major branch: every later state is the same.
    after_major = np.flatnonzero(major >= 3.0e5)
    after_minor = np.flatnonzero((minor >= 3.0e5) & (np.arange(minor.size) > i_low))
    assert np.array_equal(major[after_major], minor[after_minor])
    for i, j in zip(after_major, after_minor, strict=True):
        assert s_major[i] == s_minor[j]
    assert np.array_equal(f_major[after_major], f_minor[after_minor])


def test_rate_independent():
    """Only the sequence of pressures matters: the same turning points sampled finely or coarsely agree."""
    params = HysteresisParams()
    turns = [0.0, 4.0e5, 1.5e5, 3.0e5, 2.0e5]
    fine, coarse = [turns[0]], [turns[0]]
    for a, b in itertools.pairwise(turns):
        fine.extend(np.linspace(a, b, 401)[1:])
        coarse.extend(np.linspace(a, b, 3)[1:])
    s_fine, f_fine = run_path(params, fine)
    s_coarse, f_coarse = run_path(params, coarse)
    assert s_fine[-1] == pytest.approx(s_coarse[-1], rel=1e-12)
    assert f_fine[-1] == pytest.approx(f_coarse[-1], rel=1e-9)
    assert abs(f_fine[-1]) > 0.1 * params.width_n  # the final state remembers the history


def test_bounds_and_disabled():
    params = HysteresisParams()
    rng = np.random.default_rng(2)
    _, forces = run_path(params, rng.uniform(0.0, 6.0e5, 2000))
    assert np.all(np.abs(forces) <= 0.5 * params.width_n * (1 + 1e-12))
    assert forces.max() > 0.45 * params.width_n and forces.min() < -0.45 * params.width_n
    off = dataclasses.replace(params, width_n=0.0)
    _, forces = run_path(off, rng.uniform(0.0, 6.0e5, 100))
    assert np.all(forces == 0.0)
    assert hysteresis.hysteresis_force_n(params, hysteresis.initial_state(params, 2e5), 2e5) == 0.0


def test_arrays_equal_floats_to_the_bit():
    params = HysteresisParams(elements=5)
    rng = np.random.default_rng(4)
    path = rng.uniform(0.0, 6.0e5, (200, 6))
    state = hysteresis.initial_state(params, path[0])
    lanes = []
    for p in path:
        state = hysteresis.update_state(params, state, p)
        lanes.append(hysteresis.hysteresis_force_n(params, state, p))
    lanes = np.array(lanes)
    for j in range(path.shape[1]):
        _, forces = run_path(params, path[:, j])
        assert np.array_equal(forces, lanes[:, j])


def test_radii_spacing():
    params = HysteresisParams(transition_pa=8e4, elements=4)
    assert hysteresis.radii_pa(params) == pytest.approx((1e4, 2e4, 3e4, 4e4))


@pytest.mark.parametrize(
    ("name", "value"),
    [("width_n", -1.0), ("transition_pa", 0.0), ("elements", 0), ("elements", 2.0), ("elements", True)],
)
def test_params_are_checked_by_name(name, value):
    with pytest.raises(ValueError, match=f"Parameter `{name}`"):
        HysteresisParams(**{name: value})


def test_width_for_stroke_fraction_checks():
    assert hysteresis.width_for_stroke_fraction(0.1, 0.03, 3000.0) == pytest.approx(9.0)
    with pytest.raises(ValueError, match="Parameter `fraction`"):
        hysteresis.width_for_stroke_fraction(1.5, 0.03, 3000.0)
