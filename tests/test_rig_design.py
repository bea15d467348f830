"""The rig design (pm_mujoco.design.rig_design): placement, the +-2 % radii, the rig NDOBC's RMS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.presets import RIG_FRICTION_PRESETS, RIG_PRESETS, make_controller
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import COEFFICIENT_NAMES, PlantConfig, muscle_set
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.design.linear_loop import fast_spectral_radii
from pm_mujoco.design.rig_design import RIG_SWEEP_GRIDS, rig_design_gains, rig_design_sweep
from pm_mujoco.design.tuning import corner_radii
from pm_mujoco.jobs.tune import tuning_box

from searched_gains import FORMER_RIG_NDOBC_GAINS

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
    if which == ("ndobc", "C"):  # measured 0.813
        assert design.worst_radius < 0.85
    if which == ("pid", "C"):  # the PID costs every design below 1 and the cheapest is the closest to 1
        assert f"{design.worst_radius:.3f}" == "0.994"  # docs/tuning.md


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


def test_on_the_default_box_the_design_meets_the_margin(default_box_design):
    """+-10 % with the estimator's stiffness term: four designs have a radius below 1 on every corner.
    ``pm-mujoco tune --controller ndobc --rig --friction-comp`` (:func:`pm_mujoco.jobs.tune.run_tuning`, the
    command's job) verifies them in order of the larger of the cost and the hardest corner's sine. The
    cheapest, w 200 rad/s, has 0.81 mm on its hardest corner (the verification's worst) and goes last;
    of the other three the first, w 130, fails the step's spread rule and the second, w 160, passes:
    radius 0.9908, no safety stop, worst corner 0.4155 mm (sine), C, C1, C2 at most 0.0414 mm. Its
    gains are the rig NDOBC's preset with friction in the model, to the bit."""
    from pm_mujoco.core.friction import as_friction_model
    from pm_mujoco.jobs.tune import run_tuning

    design = default_box_design
    within = sorted((c for c in design.candidates if c[5] < 1.0), key=lambda c: (c[6], c[5]))
    assert len(within) == 4
    assert [c[:3] for c in within] == [
        (200.0, 0.7, 80.0),
        (130.0, 0.7, 170.0),
        (160.0, 0.7, 120.0),
        (160.0, 0.85, 170.0),
    ]
    hardest = [c[7] for c in within]
    assert hardest[0] > 0.75 and all(0.1 < h < 0.2 for h in hardest[1:]), hardest  # measured 0.808, 0.158-0.163
    assert all(h >= c[6] for h, c in zip(hardest, within, strict=True))  # the corner, not the cost, ranks them
    assert sorted(range(4), key=lambda i: (hardest[i], within[i][6])) == [1, 2, 3, 0]
    assert all(math.isnan(c[7]) for c in design.candidates if not c[5] < 1.0)
    chosen = within[2]
    result, _steps = run_tuning("ndobc", rig=RIG, friction=as_friction_model(True))
    assert result.meets_margin and result.rejected == 1
    assert result.gains == RIG_FRICTION_PRESETS["ndobc"]
    assert result.gains == rig_design_gains(
        "ndobc",
        bandwidth_rad_s=chosen[0],
        damping=chosen[1],
        valve_bandwidth_rad_s=chosen[2],
        estimator_bandwidth_rad_s=chosen[3],
        disturbance_bandwidth_rad_s=chosen[4],
    )
    assert not any(diverged for _name, _label, diverged, _rms in result.runs)
    assert result.corner_worst_rms_mm <= 1.0 and result.cost_mm <= 0.10
    numbers = (f"{result.worst_radius:.4f}", f"{result.corner_worst_rms_mm:.4f}", f"{result.cost_mm:.4f}")
    assert numbers == ("0.9908", "0.4155", "0.0414")  # docs
    # without a friction model in the controller: C1 above the rig's 0.15 mm floor (docs/rig.md)
    from pm_mujoco.design.rig_design import _costs

    assert f"{_costs('ndobc', muscle_set('C'), 100.0, RIG, None, [result.gains])[0]:.4f}" == "0.1547"


@pytest.mark.parametrize("friction", [None, True], ids=["no friction model", "friction model"])
def test_the_rig_pid_preset_is_the_design_on_the_default_box(friction):
    """``pm-mujoco tune --controller pid --rig`` (the command's job), with and without
    ``--friction-comp``: with the estimator's stiffness term the PID's design meets the margin on
    the +-10 % box (radius 0.9925, no safety stop; the first design verified fails the step's
    spread rule), and its gains are the rig PID's preset, to the bit (docs/rig.md)."""
    from pm_mujoco.core.friction import as_friction_model
    from pm_mujoco.jobs.tune import run_tuning

    result, _steps = run_tuning("pid", rig=RIG, friction=as_friction_model(friction))
    assert result.meets_margin and result.rejected == 1
    assert result.gains == RIG_PRESETS["pid"] and result.gains["stiffness_rate"] == 1.0e5
    assert not any(diverged for _name, _label, diverged, _rms in result.runs)
    assert f"{result.worst_radius:.4f}" == "0.9925" and result.worst_radius < 1.0
    if friction is None:  # docs/rig.md
        numbers = (f"{result.corner_worst_rms_mm:.3f}", f"{result.step_corner_worst_rms_mm:.4f}")
        assert numbers == ("1.277", "0.0760")
        assert f"{result.cost_mm:.4f}" == "0.2243"


def test_without_the_stiffness_term_no_default_box_design_is_under_one():
    """The same grid with the term off (its radii only): every design's worst +-10 % corner radius is
    above 1 (the grid's best about 1.02); the term is what brings the box under 1."""
    model = muscle_set("C")
    w, zeta, w_v, estimators = RIG_SWEEP_GRIDS["ndobc"]
    radii = []
    for knobs in [(a, b, c, e) for a in w for b in zeta for c in w_v for e in estimators]:
        try:
            gains = rig_design_gains(
                "ndobc",
                model,
                bandwidth_rad_s=knobs[0],
                damping=knobs[1],
                valve_bandwidth_rad_s=knobs[2],
                estimator_bandwidth_rad_s=knobs[3][0],
                disturbance_bandwidth_rad_s=knobs[3][1],
                stiffness_rate=0.0,
            )
        except ParameterError:
            continue
        make = lambda g=gains: make_controller("ndobc", preset="rig", rig=RIG, gains=g, friction=True)  # noqa: E731
        radii.append(max(corner_radii(make, rig=RIG)))
    assert min(radii) > 1.0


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
    "stiffness_rate": 0.0,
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
    "stiffness_rate": 0.0,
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


@pytest.mark.parametrize("which", ["former preset", "radius below 1", "stiffness term"])
def test_the_worst_default_box_corner_is_a_tracking_error_of_the_stiff_plant_not_a_friction_limit_cycle(which):
    """+-10 %: without the estimator's stiffness term the worst corner (stiffness ``K(P)`` about 5x the
    model's at the sine's pressures) keeps an RMS of mm (measured 2.01 mm for the former ``rig``
    preset, 2.84 mm for :data:`RAW_MINIMAX_GAINS`), within 7 % of it without the plant's Coulomb
    friction (2.13 and 2.79 mm): a tracking error, not a limit cycle that friction sustains, and a
    radius below 1 on every corner does not remove it. The shipped preset, the same gains with the
    term, leaves below 0.3 mm there (measured 0.17 mm)."""
    if which == "radius below 1":
        gains = RAW_MINIMAX_GAINS
        radii = corner_radii(
            lambda: make_controller("ndobc", preset="rig", rig=RIG, gains=gains, friction=True), rig=RIG
        )
        assert max(radii) < 1.0
    else:
        gains = FORMER_RIG_NDOBC_GAINS if which == "former preset" else RIG_PRESETS["ndobc"]
    with_coulomb, without = _stiff_corner_sine_rms_mm(gains)
    if which == "stiffness term":
        assert with_coulomb < 0.3
        return
    assert with_coulomb > {"former preset": 1.5, "radius below 1": 2.0}[which]
    assert abs(with_coulomb - without) < 0.07 * with_coulomb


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


def test_the_stiff_corner_rms_follows_its_slow_mode():
    """The worst corner's sine RMS grows with the time constant of its slow real mode (measured
    0.089, 0.167, 0.236 s and 1.38, 2.01, 2.84 mm for :data:`SHORT_MODE_GAINS`, the former ``rig``
    preset and :data:`RAW_MINIMAX_GAINS`, all without the stiffness term), at 10-17 mm per second of
    it; the short mode's design stays below the former preset's 2.01 mm."""
    rows = []
    for gains in (SHORT_MODE_GAINS, FORMER_RIG_NDOBC_GAINS, RAW_MINIMAX_GAINS):
        tau = _slow_mode_time_constant_s(gains)
        rms = _stiff_corner_sine_rms_mm(gains)[0]
        rows.append((tau, rms))
        assert 10.0 < rms / tau < 17.0, (gains, tau, rms)
    assert [r[1] for r in rows] == sorted(r[1] for r in rows)
    assert rows[0][1] < 1.5
