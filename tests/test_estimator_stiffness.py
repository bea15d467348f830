"""The rig estimator's stiffness term (option, off by default): it learns a stiffness error."""

from __future__ import annotations

import dataclasses
import math
import pickle

import pytest

from controllers import make_controller
from controllers.estimated import Estimated
from controllers.estimator import estimator_params, estimator_step, initial_estimator_state, predict_hold
from controllers.presets import RIG_PRESETS
from pm_mujoco import PlantConfig, muscle_set
from pm_mujoco.core.params import corner_params
from pm_mujoco.core.references import Sine
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.sim.batch import run_closed_loop_batch

from searched_gains import FORMER_RIG_NDOBC_GAINS

#: The worst corner of the +-10 % box on the rig (pm_mujoco.design.rig_design).
STIFF_CORNER = "F0+ F1- K0+ K1- B0+ B1-"


def _rig_ndobc(stiffness_rate: float = 0.0, gains=None) -> Estimated:
    """The rig NDOBC with friction in the model and the stiffness term at ``stiffness_rate``: the former
    preset's gains (searched without the term; the studies below were measured on them) by default."""
    gains = FORMER_RIG_NDOBC_GAINS if gains is None else gains
    return make_controller(
        "ndobc", preset="rig", rig=RIG, friction=True, gains={**gains, "stiffness_rate": stiffness_rate}
    )


def test_the_rig_preset_has_the_stiffness_term_and_a_rate_of_zero_has_none():
    ctrl = make_controller("ndobc", preset="rig", rig=RIG, friction=True)
    assert ctrl.params.est.stiffness and ctrl.params.est.stiffness_rate == 1e4
    assert {"w1", "x_mean", "w_mean"} <= set(ctrl.initial_state()._fields)
    off = _rig_ndobc(0.0)
    assert not off.params.est.stiffness
    assert "w1" not in off.initial_state()._fields


def test_a_state_with_the_stiffness_term_pickles_by_value():
    state = _rig_ndobc(1e4).initial_state()
    back = pickle.loads(pickle.dumps(state))
    assert repr(back) == repr(state)  # NaN fields (no chamber estimate yet): compared as text
    est = initial_estimator_state(1, friction=True, stiffness=True)._replace(w1=-3000.0)
    assert pickle.loads(pickle.dumps(est)).w1 == -3000.0


def test_a_bad_stiffness_rate_is_named():
    with pytest.raises(
        ValueError, match=r"Parameter `stiffness_rate`: must be in \[0, 1e\+07\] 1/\(m\^2\*s\), got -1.0"
    ):
        estimator_params(muscle_set("C"), dt_s=0.01, bandwidth_rad_s=150.0, stiffness_rate=-1.0)


def test_the_slope_learnt_is_the_stiffness_error_of_the_plant():
    """Open loop: a plant with K0 + 1000 N/m driven by a pressure sine (x 10-22 mm), measured one sample late.

    Its force differs from the model's by exactly -1000 N/m * x, so ``w1`` must reach -1000 N/m
    (to 1 %) and the disturbance at ``xc`` the constant part, -1000 N/m * xc.
    """
    model = muscle_set("C")
    truth = estimator_params(dataclasses.replace(model, K0=model.K0 + 1000.0), dt_s=0.01, bandwidth_rad_s=150.0)
    g = estimator_params(model, dt_s=0.01, bandwidth_rad_s=150.0, delay_samples=1, stiffness_rate=1e5)
    x, xd = 0.015, 0.0
    p_hold = dataclasses.replace(model, K0=model.K0 + 1000.0).holding_pressure_pa(0.015)
    s = initial_estimator_state(1, stiffness=True)
    y_late, p_prev = x, math.nan
    for k in range(800):  # 8 s
        _x_hat, _xd_hat, _w_hat, s = estimator_step(g, s, y_late, p_prev, p_hold)
        p = p_hold + 12e3 * math.sin(3.0 * 0.01 * k)
        y_late = x  # the reading of this sample arrives at the next one
        x, xd = predict_hold(truth, x, xd, 0.0, p)
        p_prev = p
    assert abs(s.w1 - (-1000.0)) < 10.0
    assert abs(s.w - (-1000.0 * g.stiffness_centre_m)) < 0.1


def test_the_stiffness_term_removes_the_worst_corners_error():
    """Rig sine, friction in the model and the plant, the former preset's gains: the stiff corner from
    ~2 mm to below 0.3 mm with the term, C unchanged."""
    corner = dict(corner_params(None, 0.10))[STIFF_CORNER]
    plants = [PlantConfig(muscle=corner), PlantConfig(muscle=muscle_set("C"))]
    rms = {}
    for rate in (0.0, 1e4):
        res = run_closed_loop_batch(_rig_ndobc(rate), Sine(), plants, rig=RIG, duration_s=10.0)
        assert not res.diverged.any()
        rms[rate] = [res.metrics(i).rms_mm for i in range(len(plants))]
    assert rms[0.0][0] > 1.5  # the preset on the stiff corner (2.01 mm)
    assert rms[1e4][0] < 0.3
    assert rms[1e4][1] < 0.10


def test_the_predicted_slope_is_the_slope_learnt_on_the_stiff_corner():
    """stiffness_slope_n_per_m against the w1 the term learns in a 10 s rig sine (measured -3343 N/m)."""
    from controllers.estimator import stiffness_slope_n_per_m
    from pm_mujoco.sim.rollout import run_closed_loop

    model = muscle_set("C")
    corner = dict(corner_params(None, 0.10))[STIFF_CORNER]
    ctrl = _rig_ndobc(1e4)
    run_closed_loop(ctrl, Sine(), PlantConfig(muscle=corner), rig=RIG, duration_s=10.0)
    learnt = ctrl.get_state()["w1"]
    predicted = stiffness_slope_n_per_m(model, corner)
    assert learnt < -3000.0
    assert abs(predicted - learnt) < 0.01 * abs(learnt)
    assert (round(predicted), round(learnt)) == (-3336, -3343)  # docs/tuning.md
    assert stiffness_slope_n_per_m(model, model) == pytest.approx(0.0, abs=1e-9)  # no mismatch, no slope
    assert stiffness_slope_n_per_m(model, corner, 1000.0) == -1000.0  # clipped to the term's bound


def test_the_linearisation_freezes_the_slope_per_plant():
    from controllers.estimator import stiffness_slope_n_per_m

    ctrl = _rig_ndobc(1e4)
    corner = dict(corner_params(None, 0.10))[STIFF_CORNER]
    frozen, pinned = ctrl.linearisation([muscle_set("C"), corner])
    assert frozen is not ctrl and frozen.params.est.stiffness and frozen.params.est.stiffness_rate == 0.0
    assert ctrl.params.est.stiffness_rate == 1e4  # the original is untouched
    model = muscle_set("C")
    assert pinned["w1"] == (stiffness_slope_n_per_m(model, model), stiffness_slope_n_per_m(model, corner))
    assert pinned["x_mean"] == pinned["w_mean"] == (0.0, 0.0)
    plain = _rig_ndobc()
    assert plain.linearisation([corner]) == (plain, {})


def test_the_frozen_slope_radius_is_the_simulators_and_below_the_term_free_one():
    """The stiff corner at 2, 15, 30 mm: the fast map equals the simulator's (to 1e-7), the frozen slope
    takes the radius at 30 mm from above 1 (1.041) to below 0.83, and the nominal plant is unchanged."""
    from pm_mujoco.design.linear_loop import fast_spectral_radii
    from pm_mujoco.design.stability import lane_spectral_radii

    corner = dict(corner_params(None, 0.10))[STIFF_CORNER]
    configs = [RIG.plant_config(PlantConfig(muscle=m)) for m in (corner, muscle_set("C")) for _ in range(3)]
    refs = [0.002, 0.015, 0.030] * 2
    radii = {}
    for rate in (0.0, 1e4):
        fast = fast_spectral_radii(_rig_ndobc(rate), configs, refs, sensor=RIG.sensor())
        simulated = lane_spectral_radii(_rig_ndobc(rate), configs, refs, sensor=RIG.sensor())
        assert max(abs(fast - simulated)) < 1e-7
        radii[rate] = fast
    assert radii[0.0][2] > 1.03 and radii[1e4][2] < 0.83
    assert max(radii[1e4][:3]) < 0.83
    assert max(abs(radii[1e4][3:] - radii[0.0][3:])) < 1e-6  # the model's own plant: slope 0, the same loop


def test_the_rig_preset_passes_the_verification_with_friction_in_the_model():
    """Issue acceptance (rig, friction in the model), for the ``rig`` NDOBC's searched gains
    (:data:`~controllers.presets.RIG_PRESETS`, the preset without a friction model) run with friction in
    the model: the 64 +-10 % corners, sine and step, have no safety stop and a worst sine RMS of at most
    1.0 mm (measured 0.2388 mm; the same gains without the term 2.01 mm and a stop), C, C1, C2 at most
    0.10 mm (0.0446-0.0491 mm; without a friction model 0.1311-0.1463 mm, the rig's 0.15 mm floor); its
    worst radius there, the slope frozen, is 1.06. (With friction the preset is the design,
    :data:`~controllers.presets.RIG_FRICTION_PRESETS`: tests/test_rig_design.py.)"""
    from pm_mujoco.design.tuning import corner_radii, cost_plants, verify_corners

    def make(friction=True):
        return make_controller("ndobc", preset="rig", rig=RIG, gains=RIG_PRESETS["ndobc"], friction=friction)

    passed, _verdict, runs = verify_corners(make, stop_at_divergence=False, rig=RIG)
    assert passed and not any(r[2] for r in runs)
    worst = max(r[3] for r in runs if r[0] == "sine")
    assert worst <= 1.0 and f"{worst:.4f}" == "0.2388"  # docs/rig.md
    plants = [PlantConfig(muscle=m) for m in cost_plants(muscle_set("C"))]
    for friction, bound, c1 in ((True, 0.10, None), (False, 0.15, "0.1463")):
        res = run_closed_loop_batch(make(friction), Sine(), plants, rig=RIG, duration_s=10.0)
        rms = [res.metrics(i).rms_mm for i in range(3)]
        assert max(rms) <= bound, (friction, rms)
        if c1:
            assert f"{rms[1]:.4f}" == c1  # docs/rig.md
    assert f"{max(corner_radii(make, rig=RIG)):.2f}" == "1.06"  # docs/rig.md
