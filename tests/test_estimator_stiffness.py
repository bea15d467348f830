"""The rig estimator's stiffness term (option, off by default): it learns a stiffness error."""

from __future__ import annotations

import dataclasses
import math
import pickle

import pytest

from controllers import make_controller
from controllers.estimated import Estimated
from controllers.estimator import estimator_params, estimator_step, initial_estimator_state, predict_hold
from controllers.presets import _rig_controller
from pm_mujoco import PlantConfig, muscle_set
from pm_mujoco.core.params import corner_params
from pm_mujoco.core.references import Sine
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.sim.batch import run_closed_loop_batch

#: The worst corner of the +-10 % box on the rig (pm_mujoco.design.rig_design).
STIFF_CORNER = "F0+ F1- K0+ K1- B0+ B1-"


def _rig_ndobc(stiffness_rate: float = 0.0) -> Estimated:
    """The rig NDOBC preset with friction in the model, with the stiffness term at ``stiffness_rate``."""
    preset = make_controller("ndobc", preset="rig", rig=RIG, friction=True)
    options = {"stiffness_rate": stiffness_rate}
    return _rig_controller(
        "ndobc", preset.dt_s, muscle_set("C"), preset.pressure_limits_pa, {}, RIG, None, preset.friction, options
    )


def test_the_stiffness_term_is_off_by_default_and_the_preset_unchanged():
    ctrl = _rig_ndobc()
    assert ctrl.params == make_controller("ndobc", preset="rig", rig=RIG, friction=True).params
    assert not ctrl.params.est.stiffness
    assert "w1" not in ctrl.initial_state()._fields
    assert {"w1", "x_mean", "w_mean"} <= set(_rig_ndobc(1e4).initial_state()._fields)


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
    """Rig sine, friction in the model and the plant: the stiff corner from ~2 mm to below 0.3 mm, C unchanged."""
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
