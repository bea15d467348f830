"""The rig design (pm_mujoco.design.rig_design): placement, the +-2 % radii, the rig NDOBC's RMS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.presets import RIG_PRESETS, make_controller
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import COEFFICIENT_NAMES, PlantConfig, muscle_set
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.design.linear_loop import fast_spectral_radii
from pm_mujoco.design.rig_design import RIG_SWEEP_GRIDS, rig_design_gains, rig_design_sweep
from pm_mujoco.design.tuning import corner_radii
from pm_mujoco.jobs.tune import tuning_box

KNOBS = {
    "bandwidth_rad_s": 130.0,
    "damping": 0.7,
    "valve_bandwidth_rad_s": 120.0,
    "estimator_bandwidth_rad_s": 150.0,
    "disturbance_bandwidth_rad_s": 250.0,
}


def seeded_muscle(seed: int = 7):
    """Set C with every coefficient scaled by a seeded factor in [0.8, 1.2]."""
    factors = np.random.default_rng(seed).uniform(0.8, 1.2, len(COEFFICIENT_NAMES))
    return muscle_set("C").scaled(**dict(zip(COEFFICIENT_NAMES, factors.tolist(), strict=True)))


@pytest.mark.parametrize("kind", ["ndobc", "pid"])
def test_without_lag_and_model_error_the_loop_has_the_placed_and_the_estimator_poles(kind):
    """Separation: no valve lag and no viscous plant friction (the estimator's model exact),
    the rig loop's eigenvalues (delay, differenced position, estimator) contain the tracking
    pair, the PID's integral pole and the estimator's three poles."""
    rig = RIG.replace(valve_time_constant_s=0.0)
    gains = rig_design_gains(kind, rig=rig, **KNOBS)
    plant = PlantConfig(muscle=muscle_set("C"), viscous_friction_ns_per_m=0.0)
    controller = make_controller(kind, preset="rig", rig=rig, gains=gains)
    _r, jac = fast_spectral_radii(controller, [plant], [0.015], sensor=rig.sensor(), return_jacobians=True)
    eig = np.linalg.eigvals(jac[0])
    t = 0.01
    s = 130.0 * complex(-0.7, math.sqrt(1 - 0.49))
    placed = [np.exp(s * t), np.exp(np.conj(s) * t)] + ([math.exp(-0.25 * 130.0 * t)] if kind == "pid" else [])
    for z in placed:
        assert np.min(np.abs(eig - z)) < 1e-4, (z, eig)
    # the estimator's: exp(-w_e*T*r), r = 1, 1.001 (a near double root: its numerical eigenvalues
    # split by about 2e-3), and exp(-w_d*T*1.002)
    estimator = np.sort(np.abs(eig[np.abs(eig - math.exp(-1.5)) < 5e-3]))
    assert len(estimator) == 2
    assert abs(np.mean(estimator) - math.exp(-1.5)) < 5e-4
    assert np.min(np.abs(eig - math.exp(-250.0 * t * 1.002))) < 1e-3


def test_the_design_has_the_preset_keys_and_refuses_what_it_cannot_place():
    for kind in ("ndobc", "pid"):
        assert set(rig_design_gains(kind, **KNOBS)) == set(RIG_PRESETS[kind])
    with pytest.raises(ParameterError, match="kind"):
        rig_design_gains("adrc", **KNOBS)
    with pytest.raises(ParameterError, match="bandwidth_rad_s"):  # a valve pole so slow it needs Kp < 0
        rig_design_gains("ndobc", **{**KNOBS, "valve_bandwidth_rad_s": 10.0})


@pytest.fixture(scope="module")
def small_box_designs():
    """The sweeps on the +-2 % box (no verification): set C (NDOBC, PID) and a seeded muscle (NDOBC)."""
    box = tuning_box(box_pct=2).spread
    return {
        ("ndobc", "C"): rig_design_sweep("ndobc", muscle_set("C"), box=box, friction=True, verify=False),
        ("pid", "C"): rig_design_sweep("pid", muscle_set("C"), box=box, friction=True, verify=False),
        ("ndobc", "seeded"): rig_design_sweep("ndobc", seeded_muscle(), box=box, friction=True, verify=False),
    }


@pytest.mark.parametrize("which", [("ndobc", "C"), ("pid", "C"), ("ndobc", "seeded")])
def test_the_rig_design_is_stable_on_every_corner_of_the_small_box(small_box_designs, which):
    design = small_box_designs[which]
    assert design.meets_limit
    assert max(design.corner_radii) < 1.0
    assert len(design.corner_radii) == 64
    if which[1] == "C":  # measured 0.813 (NDOBC) and 0.938 (PID)
        assert design.worst_radius < {"ndobc": 0.85, "pid": 0.97}[which[0]]


def test_the_radii_are_those_of_the_loop_the_gains_make(small_box_designs):
    design = small_box_designs[("ndobc", "C")]
    again = corner_radii(
        lambda: make_controller("ndobc", preset="rig", rig=RIG, gains=design.gains, friction=True),
        rig=RIG,
        box=tuning_box(box_pct=2).spread,
    )
    assert tuple(again) == design.corner_radii


@pytest.mark.parametrize("which", [("ndobc", "C"), ("ndobc", "seeded")])
def test_the_rig_ndobc_tracks_the_sine_with_friction(small_box_designs, which):
    """Acceptance: worst sine RMS on the rig over the model x1/x0.9/x1.1 <= 0.10 mm (C: C, C1, C2)."""
    assert small_box_designs[which].cost_mm <= 0.10


def test_the_grid_is_small():
    for kind, (w, zeta, w_v, estimators) in RIG_SWEEP_GRIDS.items():
        assert len(w) * len(zeta) * len(w_v) * len(estimators) <= 60, kind


@pytest.fixture(scope="module")
def default_box_design():
    """The NDOBC sweep on the default +-10 % box with the friction model (no verification)."""
    return rig_design_sweep("ndobc", muscle_set("C"), friction=True, verify=False)


def test_on_the_default_box_no_design_is_under_one_and_the_best_effort_still_tracks(default_box_design):
    """+-10 %: the grid's smallest worst-corner radius is about 1.02 (docs/decisions.md section 18:
    the search's best was 1.015-1.024); that best effort tracks the sine on C, C1, C2 with the
    friction model below 0.10 mm (measured 0.032 mm)."""
    design = default_box_design
    assert not design.meets_limit
    assert all(c[5] > 1.0 for c in design.candidates)
    assert design.worst_radius == pytest.approx(1.02, abs=0.005)
    assert design.cost_mm <= 0.10


def test_tune_method_design_on_a_rig_is_the_rig_design(monkeypatch):
    """``run_tuning(method="design", rig=...)`` hands the box, the friction and the first rig radius limit over."""
    import pm_mujoco.design.rig_design as rig_design
    from pm_mujoco.core.friction import as_friction_model
    from pm_mujoco.jobs.tune import RIG_RADIUS_LIMITS, run_tuning

    seen = {}

    def fake(kind, model, **kwargs):
        seen.update(kind=kind, model=model, **kwargs)
        return "result"

    monkeypatch.setattr(rig_design, "rig_design_tuning_result", fake)
    friction = as_friction_model(True)
    result, _steps = run_tuning("pid", method="design", rig=RIG, friction=friction, box=tuning_box(box_pct=2))
    assert result == "result"
    assert seen["kind"] == "pid" and seen["rig"] == RIG and seen["friction"] is friction
    assert seen["box"] == tuning_box(box_pct=2).spread
    assert seen["radius_limit"] == RIG_RADIUS_LIMITS[0]


def test_the_batched_cost_is_the_tuning_cost_of_the_chosen_gains(small_box_designs):
    from pm_mujoco.design.tuning import scenario_cost

    design = small_box_designs[("ndobc", "C")]
    again = scenario_cost(
        lambda: make_controller("ndobc", preset="rig", rig=RIG, gains=design.gains, friction=True), rig=RIG
    )
    assert again == design.cost_mm


#: NDOBC rig gains with a radius below 1 on every corner of the +-10 % box at 2, 15 and 30 mm
#: (measured 0.9927): Nelder-Mead on the worst radius over the raw gains (not the design knobs),
#: restarted once from the grid's best effort (rig_design's docstring).
RAW_MINIMAX_GAINS = {
    "Kp": 3571.1344,
    "K": 184.7102,
    "bandwidth_rad_s": 163.1701,
    "disturbance_bandwidth_rad_s": 78.8222,
    "valve_compensation": 0.6007,
    "start_blend_s": 0.5,
}
#: The NDOBC rig gains of the smallest worst +-10 % corner found without a safety stop (1.38 mm,
#: radius 1.118): Nelder-Mead on the worst sine RMS over the 32 ``K0+`` corners (rig_design's docstring).
SHORT_MODE_GAINS = {
    "Kp": 4706.1578,
    "K": 65.919041,
    "bandwidth_rad_s": 153.68247,
    "disturbance_bandwidth_rad_s": 84.914199,
    "valve_compensation": 0.82208321,
    "start_blend_s": 0.5,
}
#: The corner whose sine RMS is the worst of the 64 for every rig NDOBC measured (rig_design's docstring).
STIFF_CORNER = "F0+ F1- K0+ K1- B0+ B1-"


_STIFF_CORNER_RUNS: dict = {}


def _stiff_corner_sine_rms_mm(gains):
    """Sine RMS [mm] on the rig on :data:`STIFF_CORNER`, with the plant's Coulomb friction and without
    (each design run once per module, as the lanes of one batch)."""
    from pm_mujoco.core.references import Sine
    from pm_mujoco.sim.batch import run_closed_loop_batch

    key = tuple(sorted(gains.items()))
    if key not in _STIFF_CORNER_RUNS:
        corner = dict(corner_params_of_box())[STIFF_CORNER]
        plants = [PlantConfig(muscle=corner), PlantConfig(muscle=corner, coulomb_friction_n=0.0)]
        controller = make_controller("ndobc", preset="rig", rig=RIG, gains=gains, friction=True)
        result = run_closed_loop_batch(controller, Sine(), plants, rig=RIG)
        assert not result.diverged.any()
        _STIFF_CORNER_RUNS[key] = [result.metrics(i).rms_mm for i in range(2)]
    return _STIFF_CORNER_RUNS[key]


@pytest.mark.parametrize("which", ["grid best effort", "radius below 1"])
def test_the_worst_default_box_corner_is_a_tracking_error_of_the_stiff_plant_not_a_friction_limit_cycle(
    default_box_design, which
):
    """+-10 %: the worst corner (stiffness ``K(P)`` about 5x the model's at the sine's pressures) keeps
    an RMS of mm (measured 3.98 mm for the grid's best effort, 2.84 mm for :data:`RAW_MINIMAX_GAINS`),
    within 5 % of it without the plant's Coulomb friction (3.89, 2.79 mm): a tracking error, not a
    limit cycle that friction sustains, and a radius below 1 on every corner does not remove it."""
    if which == "radius below 1":
        gains = RAW_MINIMAX_GAINS
        radii = corner_radii(
            lambda: make_controller("ndobc", preset="rig", rig=RIG, gains=gains, friction=True), rig=RIG
        )
        assert max(radii) < 1.0
    else:
        gains = default_box_design.gains
    with_coulomb, without = _stiff_corner_sine_rms_mm(gains)
    assert with_coulomb > {"grid best effort": 3.0, "radius below 1": 2.0}[which]
    assert abs(with_coulomb - without) < 0.05 * with_coulomb


def _slow_mode_time_constant_s(gains):
    """The time constant [s] of the largest positive real eigenvalue of the rig loop linearised on
    :data:`STIFF_CORNER` at 30 mm (a mode the nominal loop does not have)."""
    corner = dict(corner_params_of_box())[STIFF_CORNER]
    controller = make_controller("ndobc", preset="rig", rig=RIG, gains=gains, friction=True)
    plant = RIG.plant_config(PlantConfig(muscle=corner))
    _r, jac = fast_spectral_radii(controller, [plant], [0.03], sensor=RIG.sensor(), return_jacobians=True)
    eig = np.linalg.eigvals(jac[0])
    slow = max(float(z.real) for z in eig if abs(z.imag) < 1e-9 and z.real > 0.0)
    return -0.01 / math.log(slow)


def corner_params_of_box(pct=10):
    from pm_mujoco.core.params import corner_params

    return corner_params(None, tuning_box(box_pct=pct).spread)


def test_the_stiff_corner_rms_follows_its_slow_mode(default_box_design):
    """The worst corner's sine RMS grows with the time constant of its slow real mode (measured
    0.089, 0.167, 0.236 s and 1.38, 2.01, 2.84 mm for :data:`SHORT_MODE_GAINS`, the ``rig`` preset and
    :data:`RAW_MINIMAX_GAINS`), at 10-17 mm per second of it; the short mode's design stays below the
    preset's 2.01 mm."""
    rows = []
    for gains in (SHORT_MODE_GAINS, RIG_PRESETS["ndobc"], RAW_MINIMAX_GAINS):
        tau = _slow_mode_time_constant_s(gains)
        rms = _stiff_corner_sine_rms_mm(gains)[0]
        rows.append((tau, rms))
        assert 10.0 < rms / tau < 17.0, (gains, tau, rms)
    assert [r[1] for r in rows] == sorted(r[1] for r in rows)
    assert rows[0][1] < 1.5
