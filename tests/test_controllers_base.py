"""Tests of the controller interface (controllers.base) and ConstantPressure."""

from __future__ import annotations

import ast
import math
import pathlib

import numpy as np
import pytest

import controllers
from controllers import NDOBC, PID, ConstantPressure, Controller, make_controller
from controllers.vectorized import ControllerLanes
from pm_mujoco.core.params import muscle_set


def test_public_api():
    assert set(controllers.__all__) >= {"Controller", "NDOBC", "PID", "ConstantPressure"}
    for name in controllers.__all__:
        assert hasattr(controllers, name)


def test_controller_is_abstract():
    with pytest.raises(TypeError):
        Controller()


def test_no_mujoco_import_in_controllers():
    """Controllers know nothing of MuJoCo; the scalar ones are plain floats (no numpy).

    Only ``vectorized.py``, the N-lane runner of the same laws, imports numpy.
    """
    for path in pathlib.Path(controllers.__file__).parent.glob("*.py"):
        # vectorized.py runs the laws on arrays; estimator_design.py designs a gain at construction
        banned = (
            ("mujoco", "dm_control")
            if path.name in ("vectorized.py", "estimator_design.py")
            else ("mujoco", "dm_control", "numpy")
        )
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                assert all(not a.name.startswith(banned) for a in node.names), path
            elif isinstance(node, ast.ImportFrom):
                assert not (node.module or "").startswith(banned), path


def test_constant_pressure_and_holding():
    c = ConstantPressure(2.0e5, dt_s=0.005)
    assert c.compute(0.0, 0.0, 0.0, 0.0, 0.0, 0.0) == 2.0e5
    assert c.dt_s == 0.005 and c.name == "constant"
    assert math.isnan(c.disturbance_estimate_n)
    h = ConstantPressure.holding()
    assert h.compute(0.0, 0.03, 0.0, 0.0, 0.0, 0.0) == muscle_set("C").holding_pressure_pa(0.0)
    assert ConstantPressure.holding(x_m=0.015).pressure_pa == pytest.approx(213.7e3, abs=0.1e3)
    high = ConstantPressure(7.0e5)
    assert high.compute(0.0, 0.0, 0.0, 0.0, 0.0, 0.0) == 6.0e5
    assert high.flags["saturated"] == 1
    high.reset()
    assert high.flags["saturated"] == 0
    with pytest.raises(ValueError, match="pressure_pa"):
        ConstantPressure(math.nan)
    with pytest.raises(ValueError, match="t_s"):
        c.compute(math.inf, 0.0, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "ctrl",
    [
        NDOBC(Kp=500.0, K=700.0, c1=1.0, c2=60.0),
        NDOBC(Kp=500.0, K=700.0, use_observer=False),
        PID(kp=1e6, ki=1e7, kd=1e4),
        ConstantPressure(1.5e5),
    ],
    ids=lambda c: c.name,
)
def test_common_protocol(ctrl):
    ctrl.reset()
    assert math.isnan(ctrl.last_command_pa) and math.isnan(ctrl.last_applied_pa)
    p = ctrl.compute(0.0, 0.001, 0.0, 0.015, 0.0, 0.0)
    assert isinstance(p, float) and ctrl.last_command_pa == p == ctrl.last_applied_pa
    ctrl.notify_applied(1.0e5)
    assert ctrl.last_applied_pa == 1.0e5 and ctrl.last_command_pa == p
    assert "saturated" in ctrl.flags and all(isinstance(v, int) for v in ctrl.flags.values())
    assert isinstance(ctrl.name, str) and ctrl.dt_s > 0
    assert ctrl.pressure_limits_pa == (0.0, 6.0e5)
    assert isinstance(ctrl.disturbance_estimate_n, float)
    with pytest.raises(AttributeError):
        ctrl.dt_s = 1.0
    with pytest.raises(ValueError, match="pressure_pa"):
        ctrl.notify_applied(math.inf)
    ctrl.reset()
    assert ctrl.compute(0.0, 0.001, 0.0, 0.015, 0.0, 0.0) == p


def test_make_controller_names_a_gains_files_controller_by_its_source():
    from controllers import make_controller

    assert make_controller("ndobc", gains={"Kp": 700.0}, gains_source="gains file").name == "NDOBC (gains file)"
    assert make_controller("pid-plain", gains_source="g.json").name == "PID plain (g.json)"
    assert make_controller("ndobc", preset="rig", gains_source="g.json").name == "NDOBC (g.json)"
    assert make_controller("pid", name="mine", gains_source="g.json").name == "mine"


@pytest.mark.parametrize("kind", ["ndobc", "pid"])
def test_nan_from_the_law_is_a_value_error(kind):
    ctrl = make_controller(kind)
    huge = 1e308
    with pytest.raises(ValueError, match="pressure law gave NaN"):
        for _ in range(3):
            ctrl.compute(0.0, huge, -huge, -huge, huge, huge)
    lanes = ControllerLanes(make_controller(kind), 2)
    with pytest.raises(ValueError, match="pressure law gave NaN at lane"):
        for _ in range(3):
            lanes.compute(0.0, np.full(2, huge), np.full(2, -huge), -huge, huge, huge)
