"""pm_mujoco.design.gain_design: pole placement on the sampled loop, and the bandwidth sweep's acceptance."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.presets import make_controller
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.design.gain_design import SWEEP_GRIDS, design_gains, design_sweep, loop_poles, target_poles
from pm_mujoco.design.tuning import corner_radii, scenario_cost

from searched_gains import SEARCHED_GAINS


@pytest.fixture(scope="module", autouse=True)
def _each_verification_once():
    """Each design's verification (:func:`pm_mujoco.design.gain_design._verify`: 128 rollouts, about 20 s)
    runs once in this module and is reused when a later test verifies the same design: the lowest-cost
    NDOBC designs of the small grid of the rejection test are those of the full grid, and the best
    effort's PID design is the full grid's. Deterministic rollouts, so the reused result is the one
    a second run would give to the bit. A result with no run stopped holds for either
    ``stop_at_divergence`` (nothing stops the batch early)."""
    import pm_mujoco.design.gain_design as gd

    verify, done = gd._verify, {}

    def once(kind, model, rate, friction, gains, box=None, stop_at_divergence=True):
        key = (kind, model, rate, friction, tuple(gains.items()), repr(box))
        for stop in (stop_at_divergence, not stop_at_divergence):
            result = done.get((*key, stop))
            if result is not None and (stop == stop_at_divergence or not any(r[2] for r in result[2])):
                return result
        result = done[(*key, stop_at_divergence)] = verify(kind, model, rate, friction, gains, box, stop_at_divergence)
        return result

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(gd, "_verify", once)
        yield


def _sorted(poles):
    poles = np.asarray(poles, dtype=complex)
    return poles[np.lexsort((poles.imag, poles.real))]


@pytest.mark.parametrize(
    ("kind", "w", "zeta", "w3"),
    [("ndobc", 225.0, 0.42, 250.0), ("ndobc", 250.0, 0.4, 100.0), ("pid", 140.0, 0.25, 70.0)],
)
def test_the_loop_has_the_placed_poles(kind, w, zeta, w3):
    gains = design_gains(kind, bandwidth_rad_s=w, damping=zeta, observer_bandwidth_rad_s=w3)
    poles = loop_poles(make_controller(kind, gains=gains), PlantConfig(muscle=muscle_set("C")))
    placed, rest = poles[:3], poles[3:]
    assert np.allclose(_sorted(placed), _sorted(target_poles(w, zeta, w3, 0.01)), atol=1e-6)
    assert np.max(np.abs(rest), initial=0.0) < 1e-6  # the other eigenvalues are structural zeros


def test_ndobc_needs_the_exact_placement():
    exact = design_gains("ndobc", bandwidth_rad_s=225.0, damping=0.42, observer_bandwidth_rad_s=250.0)
    guess = design_gains("ndobc", bandwidth_rad_s=225.0, damping=0.42, observer_bandwidth_rad_s=250.0, exact=False)
    assert abs(exact["Kp"] - guess["Kp"]) > 100.0  # the sampled observer moves the pair
    poles = loop_poles(make_controller("ndobc", gains=guess), PlantConfig(muscle=muscle_set("C")))[:3]
    assert not np.allclose(_sorted(poles), _sorted(target_poles(225.0, 0.42, 250.0, 0.01)), atol=1e-2)


def test_design_is_deterministic():
    a = design_gains("ndobc", bandwidth_rad_s=240.0, damping=0.4, observer_bandwidth_rad_s=120.0)
    b = design_gains("ndobc", bandwidth_rad_s=240.0, damping=0.4, observer_bandwidth_rad_s=120.0)
    assert a == b


def test_bad_arguments_name_the_parameter():
    with pytest.raises(ParameterError, match="kind"):
        design_gains("constant", bandwidth_rad_s=100.0)
    with pytest.raises(ParameterError, match="damping"):
        design_gains("pid", bandwidth_rad_s=100.0, damping=1.5)
    # NDOBC cancels K0: a slow, well-damped pair needs Kp < 0
    with pytest.raises(ParameterError, match="bandwidth_rad_s"):
        design_gains("ndobc", bandwidth_rad_s=150.0, damping=0.7)


def _preset(kind, friction):
    def make():
        return make_controller(kind, friction=friction)

    return max(corner_radii(make)), scenario_cost(make)


def _shipped(kind):
    from controllers.presets import NDOBC_PRESETS, PID_GAINS

    if kind == "adrc":
        from controllers.adrc import ADRC_GAINS

        return ADRC_GAINS
    return NDOBC_PRESETS["100hz"] if kind == "ndobc" else PID_GAINS


@pytest.mark.parametrize("kind", ["ndobc", "pid", "adrc"])
def test_the_shipped_gains_are_what_tune_writes_on_set_c(kind):
    """``100hz``, ``PID_GAINS`` and ``ADRC_GAINS`` are ``pm-mujoco tune --controller KIND``'s gains on
    its defaults (set C, ideal loop, the design), to the bit: :func:`pm_mujoco.jobs.tune.run_tuning`
    is the command's job. The result meets the margin: worst radius over the 64 corners x 3
    points below the sweep's limit (0.80 for NDOBC, 0.95 for the PID and ADRC) and the
    verification's 128 rollouts with friction (sine and step) free of safety stops and within
    the spread rule. Its radius and cost are no worse than those of the search's gains."""
    if kind == "adrc":
        pytest.importorskip("pyadrc")
    from pm_mujoco.design.gain_design import SWEEP_RADIUS_LIMITS
    from pm_mujoco.jobs.tune import run_tuning

    result, _steps = run_tuning(kind)
    assert result.gains == _shipped(kind)
    assert result.meets_margin and result.radius_limit == SWEEP_RADIUS_LIMITS[kind]
    assert result.radius_limit == (0.80 if kind == "ndobc" else 0.95)
    assert result.worst_radius < result.radius_limit
    # docs/design.md's table and docs/results.md's ADRC radius 0.924
    assert f"{result.worst_radius:.4f}" == {"ndobc": "0.7993", "pid": "0.9476", "adrc": "0.9241"}[kind]
    assert len(result.runs) == 128 and not any(diverged for _name, _label, diverged, _rms in result.runs)
    shipped = make_controller(kind)
    assert max(corner_radii(lambda: shipped)) == result.worst_radius
    assert scenario_cost(lambda: shipped) == result.cost_mm  # the batched cost is the tuning's, to the bit
    radius, cost = _preset_gains(kind, SEARCHED_GAINS[kind])  # issue 20: at least as good as the search
    assert result.worst_radius <= radius and result.cost_mm <= cost


#: Issue 20's acceptance with friction in the model: worst sine RMS over C, C1, C2 [mm].
_FRICTION_BOUNDS_MM = {"ndobc": 0.012, "pid": 0.02}


@pytest.mark.parametrize("kind", ["ndobc", "pid"])
def test_designed_gains_with_the_friction_model_are_at_least_as_good_as_the_shipped_ones(kind):
    """On set C with the friction model: worst radius over 64 corners x 3 points and worst sine RMS
    over C/C1/C2 both no worse than ``100hz`` (NDOBC) and ``PID_GAINS`` (fair PID) with it."""
    radius, cost = _preset(kind, True)
    design = design_sweep(kind, friction=True)  # verified: the acceptance's runs
    assert design.meets_limit and design.verified
    assert design.worst_radius <= radius
    assert design.cost_mm <= cost
    assert design.cost_mm <= _FRICTION_BOUNDS_MM[kind]
    again = make_controller(kind, gains=design.gains, friction=True)
    assert max(corner_radii(lambda: again)) == design.worst_radius
    assert scenario_cost(lambda: again) == design.cost_mm  # the batched cost is the tuning's, to the bit


def test_tune_method_design_refuses_what_it_does_not_design():
    from pm_mujoco.core.rig_profile import RIG
    from pm_mujoco.jobs.tune import run_tuning

    with pytest.raises(ParameterError, match="no rig variant"):  # the rig design: ndobc and pid only
        run_tuning("adrc", method="design", rig=RIG)
    with pytest.raises(ParameterError, match="method"):
        run_tuning("ndobc", method="anneal")


def test_a_muscle_off_the_grid_gets_a_design_from_the_fallbacks():
    """A muscle whose pressure-to-force gain spreads more than set C's: no PID of the grid meets
    the limit (the worst corner is at 2 mm), a faster pair with a slower integral does."""
    muscle = muscle_set("C").scaled(F0=0.92, F1=0.83, K0=0.82, K1=1.12, B0=1.13, B1=0.8)
    design = design_sweep("pid", muscle, friction=True, verify=False)
    grid = SWEEP_GRIDS["pid"]
    assert len(design.candidates) > len(grid[0]) * len(grid[1]) * len(grid[2])
    assert not any(c[3] <= design.radius_limit for c in design.candidates[: len(grid[0]) * len(grid[1]) * len(grid[2])])
    assert design.meets_limit
    assert design.cost_mm <= 0.02


def test_the_verification_rejects_a_design_the_linear_margin_passes():
    """NDOBC with the friction model: the two lowest-cost designs within the radius limit
    diverge on a corner in the full simulation; the sweep takes the next that passes."""
    design = design_sweep(
        "ndobc", friction=True, dampings=(0.33, 0.38), bandwidths_rad_s=(235.0,), observer_bandwidths_rad_s=(80.0,)
    )
    assert design.rejected >= 1
    assert design.verified and design.damping == 0.38
    assert not any(diverged for _name, _label, diverged, _rms in design.runs)
    assert len(design.runs) == 128


def test_a_design_that_fails_is_a_best_effort_with_its_failures(monkeypatch):
    """tune's contract (never empty-handed): the design comes back with meets_margin False."""
    import pm_mujoco.design.gain_design as gd

    monkeypatch.setitem(gd.SWEEP_GRIDS, "pid", ((0.25,), (140.0,), (70.0,)))
    monkeypatch.setitem(gd.SWEEP_RADIUS_LIMITS, "pid", 0.5)
    monkeypatch.setattr(gd, "SWEEP_FALLBACKS", ())
    result = gd.design_tuning_result("pid", friction=True)
    assert not result.meets_margin and result.verdict == "best effort"
    assert len(result.runs) == 128 and len(result.corner_radii) == 64
    assert any(kind == "radius" for kind, *_rest in result.failures)
    assert result.worst_radius == max(radius for _label, radius in result.corner_radii)


def test_the_plain_pid_is_placed_as_the_fair_pid():
    """The two PIDs' laws differ only in the bias along the reference: the same gains place the same poles."""
    knobs = {"bandwidth_rad_s": 140.0, "damping": 0.25, "observer_bandwidth_rad_s": 70.0}
    gains = design_gains("pid-plain", **knobs)
    assert gains == design_gains("pid", **knobs)
    poles = loop_poles(make_controller("pid-plain", gains=gains), PlantConfig(muscle=muscle_set("C")))
    assert np.allclose(_sorted(poles[:3]), _sorted(target_poles(140.0, 0.25, 70.0, 0.01)), atol=1e-6)


def test_adrc_is_designed_from_the_model():
    """ADRC: b0 the model's input gain at ADRC_B0_POINT_M, k_eso = w_3/w, damping 1 only (the
    sweep's choice on set C is pinned by test_the_shipped_gains_are_what_tune_writes_on_set_c)."""
    pytest.importorskip("pyadrc")
    from pm_mujoco.design.gain_design import ADRC_B0_POINT_M

    model = muscle_set("C")
    gains = design_gains("adrc", bandwidth_rad_s=70.0, observer_bandwidth_rad_s=350.0)
    assert gains["w_cl"] == pytest.approx(70.0, rel=1e-12) and gains["k_eso"] == pytest.approx(5.0, rel=1e-12)
    assert gains["b0"] == (model.F1 - model.K1 * ADRC_B0_POINT_M) / model.mass_kg
    with pytest.raises(ParameterError, match="damping"):
        design_gains("adrc", bandwidth_rad_s=70.0, damping=0.7)


def _preset_gains(kind, gains):
    def make():
        return make_controller(kind, gains=gains)

    return max(corner_radii(make)), scenario_cost(make)
