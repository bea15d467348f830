"""The batched closed loop and the controllers' lanes against the scalar loop.

Every lane of ``run_closed_loop_batch`` must give the trajectory of ``run_closed_loop`` on
its own plant (issue #6: max |dx| <= 1e-9 m; by construction it is bit-identical), with
per-trajectory failure detection.
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers import NDOBC, PID, ConstantPressure, make_controller
from controllers.vectorized import ControllerLanes
from pm_mujoco.core.params import PlantConfig, corner_params, muscle_set
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.sim.batch import BatchResult, default_nthread, run_closed_loop_batch
from pm_mujoco.sim.rollout import run_closed_loop

DURATION_S = 1.5
CHANNELS = (
    "t_s",
    "x_m",
    "xd_m_per_s",
    "xr_m",
    "xrd_m_per_s",
    "xrdd_m_per_s2",
    "pressure_cmd_pa",
    "pressure_pa",
    "muscle_force_n",
    "disturbance_estimate_n",
)

_CORNERS = corner_params()
#: Plants that differ per trajectory: corners of the box, C1/C2, friction levels.
PLANTS = [
    PlantConfig(muscle=_CORNERS[0][1]),
    PlantConfig(muscle=_CORNERS[21][1], coulomb_friction_n=5.0),
    PlantConfig(muscle=_CORNERS[63][1], viscous_friction_ns_per_m=20.0),
    PlantConfig(muscle=muscle_set("C1"), coulomb_friction_n=0.0, viscous_friction_ns_per_m=0.0),
    PlantConfig(muscle=muscle_set("C2"), coulomb_friction_n=10.0),
]


def scalar_runs(controller, reference, plants, duration_s=DURATION_S, x0=None):
    refs = reference if isinstance(reference, list) else [reference] * len(plants)
    x0 = [0.0] * len(plants) if x0 is None else x0
    return [
        run_closed_loop(controller, r, p, duration_s=duration_s, x0_m=x, on_divergence="return")
        for r, p, x in zip(refs, plants, x0, strict=True)
    ]


def assert_lanes_match(result: BatchResult, scalar, exact: bool = False) -> None:
    assert result.n == len(scalar)
    for i, tr in enumerate(scalar):
        bt = result.trajectory(i)
        assert bt.t_s.size == tr.t_s.size, (i, tr.divergence, bt.divergence)
        assert bt.diverged == tr.diverged
        assert bt.divergence == tr.divergence
        np.testing.assert_array_equal(bt.divergence_time_s, tr.divergence_time_s)
        assert bt.meta == tr.meta
        assert np.max(np.abs(bt.x_m - tr.x_m)) <= 1e-9, i
        for name in CHANNELS:
            a, b = getattr(tr, name), getattr(bt, name)
            if exact:
                np.testing.assert_array_equal(b, a, err_msg=f"lane {i}, {name}")
            else:
                np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9, err_msg=f"lane {i}, {name}")


CONTROLLERS = {
    "ndobc": lambda: make_controller("ndobc"),
    "ndobc-no-observer": lambda: make_controller("ndobc-no-observer"),
    "pid": lambda: make_controller("pid"),
    "pid-filtered": lambda: PID(kp=1.0e6, ki=2.0e7, kd=1.0e4, derivative="filtered", derivative_filter_s=0.02),
    "pid-measured-lowpass": lambda: PID(kp=1.0e6, ki=2.0e7, kd=1.0e4, derivative_filter_s=0.01),
    "constant": lambda: make_controller("constant"),
}


@pytest.mark.parametrize("kind", sorted(CONTROLLERS))
def test_batched_equals_scalar_per_controller(kind):
    controller = CONTROLLERS[kind]()
    refs = [Sine(), Step(), Sine(amplitude_m=0.01), Step(amplitude_m=0.02), Sine()]
    result = run_closed_loop_batch(controller, refs, PLANTS, duration_s=DURATION_S)
    assert_lanes_match(result, scalar_runs(controller, refs, PLANTS))
    for key, counts in result.flags.items():
        assert counts.shape == (len(PLANTS),), key


def test_batched_is_bit_identical():
    controller = make_controller("ndobc")
    x0 = [0.0, 0.005, -0.002, 0.01, 0.02]
    result = run_closed_loop_batch(controller, Sine(), PLANTS, duration_s=DURATION_S, x0_m=x0)
    assert_lanes_match(result, scalar_runs(controller, Sine(), PLANTS, x0=x0), exact=True)


def test_failures_are_per_trajectory():
    # The seed's gains diverge under a 100 Hz hold (docs/design.md, "The 100 Hz finding"); the mass hits an
    # end stop on some plants and not (yet) on others: each lane fails on its own.
    controller = make_controller("ndobc", preset="paper")
    plants = [PlantConfig(muscle=m) for _, m in _CORNERS[:6]] + [PlantConfig()]
    result = run_closed_loop_batch(controller, Step(), plants, duration_s=1.0)
    scalar = scalar_runs(controller, Step(), plants, duration_s=1.0)
    assert_lanes_match(result, scalar, exact=True)
    assert result.diverged.any() and not result.diverged.all()  # the others ran on
    for i in np.flatnonzero(result.diverged):
        assert "end stop" in result.divergence[i]
        assert result.n_samples[i] < result.t_s.size
        assert np.isnan(result.x_m[i, result.n_samples[i] :]).all()
        assert np.isfinite(result.divergence_time_s[i])


def test_refuses_hook_backend():
    with pytest.raises(ValueError, match="native force path only"):
        run_closed_loop_batch(make_controller("ndobc"), Sine(), n=2, backend="hook")


def test_argument_checks():
    c = make_controller("ndobc")
    with pytest.raises(ValueError, match="`n`"):
        run_closed_loop_batch(c, Sine(), PlantConfig())
    with pytest.raises(ValueError, match="timestep_s"):
        run_closed_loop_batch(c, Sine(), [PlantConfig(), PlantConfig(timestep_s=5e-4)])
    with pytest.raises(ValueError, match="valve lag"):
        run_closed_loop_batch(c, Sine(), [PlantConfig(), PlantConfig(valve_time_constant_s=0.02)])
    with pytest.raises(ValueError, match="dt_s"):
        run_closed_loop_batch(c, Sine(), n=2, control_rate_hz=200.0)
    with pytest.raises(ValueError, match="2 references for 3"):
        run_closed_loop_batch(c, [Sine(), Step()], n=3)
    with pytest.raises(ValueError, match="lanes"):
        run_closed_loop_batch(ControllerLanes(c, 2), Sine(), n=3)
    with pytest.raises(ValueError, match="x0_m"):
        run_closed_loop_batch(c, Sine(), n=2, x0_m=0.2)


def test_valve_lag_and_tension_only():
    plants = [
        PlantConfig(valve_time_constant_s=0.02, tension_only=True),
        PlantConfig(valve_time_constant_s=0.05, muscle=muscle_set("C2")),
    ]
    controller = make_controller("pid")
    result = run_closed_loop_batch(controller, Step(), plants, duration_s=1.0)
    assert_lanes_match(result, scalar_runs(controller, Step(), plants, duration_s=1.0), exact=True)


def test_progress_and_threads():
    calls = []
    result = run_closed_loop_batch(
        make_controller("ndobc"), Sine(), n=3, duration_s=0.5, nthread=1, progress=calls.append
    )
    assert sum(calls) == result.t_s.size - 1 == 50
    assert 1 <= default_nthread() <= 2


# -- the controllers' lanes on their own -----------------------------------------------------
def test_lanes_run_the_controllers_own_law():
    for kind in ("ndobc", "ndobc-no-observer", "pid", "constant"):
        controller = make_controller(kind)
        lanes = ControllerLanes(controller, 3)
        assert isinstance(lanes, ControllerLanes) and lanes.n == 3
        assert lanes._law is type(controller).law and lanes.name == controller.name
    with pytest.raises(ValueError, match="`controller`"):
        ControllerLanes(object(), 2)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="`n`"):
        ControllerLanes(make_controller("pid"), 0)


def test_direct_construction_matches_scalar_lane_by_lane():
    rng = np.random.default_rng(1)
    pairs = [
        (
            lambda: NDOBC(Kp=500.0, K=100.0, c1=10.0, c2=60.0),
            ControllerLanes(NDOBC(Kp=500.0, K=100.0, c1=10.0, c2=60.0), 4),
        ),
        (lambda: PID(kp=1e6, ki=2e7, kd=1e4), ControllerLanes(PID(kp=1e6, ki=2e7, kd=1e4), 4)),
        (
            lambda: PID(kp=1e6, ki=2e7, kd=1e4, derivative="filtered", derivative_filter_s=0.02),
            ControllerLanes(PID(kp=1e6, ki=2e7, kd=1e4, derivative="filtered", derivative_filter_s=0.02), 4),
        ),
        (
            lambda: NDOBC(Kp=500.0, K=100.0, use_observer=False),
            ControllerLanes(NDOBC(Kp=500.0, K=100.0, use_observer=False), 4),
        ),
        (lambda: ConstantPressure(7e5), ControllerLanes(ConstantPressure(7e5), 4)),
    ]
    for factory, vector in pairs:
        lanes = [factory() for _ in range(4)]
        vector.reset()
        for k in range(30):
            x = rng.uniform(-0.012, 0.05, 4)
            xd = rng.uniform(-0.5, 0.5, 4)
            xr, xrd, xrdd = 0.015, 0.01 * k, -0.02
            p = vector.compute(0.01 * k, x, xd, xr, xrd, xrdd)
            applied = np.clip(p, 0.0, 5.5e5)
            vector.notify_applied(applied)
            for i, lane in enumerate(lanes):
                assert lane.compute(0.01 * k, x[i], xd[i], xr, xrd, xrdd) == p[i]
                lane.notify_applied(applied[i])
        for i, lane in enumerate(lanes):
            assert vector.lane_flags(i) == lane.flags
            assert vector.disturbance_estimate_n[i] == lane.disturbance_estimate_n or (
                np.isnan(vector.disturbance_estimate_n[i]) and np.isnan(lane.disturbance_estimate_n)
            )


def test_active_mask_freezes_lanes():
    v = ControllerLanes(make_controller("ndobc"), 3)
    v.compute(0.0, np.zeros(3), np.zeros(3), 0.015, 0.0, 0.0)
    before_z = v.state.z
    before_p = v.last_command_pa
    active = np.array([True, False, True])
    x = np.array([0.001, np.nan, 0.002])  # an inactive lane's input is not checked
    p = v.compute(0.01, x, np.zeros(3), 0.015, 0.0, 0.0, active=active)
    assert p[1] == before_p[1]
    assert v.state.z[1] == before_z[1]
    assert v.state.z[0] != before_z[0]
    with pytest.raises(ValueError, match=r"`x_m`: must be finite, got nan at lane 1"):
        v.compute(0.02, x, np.zeros(3), 0.015, 0.0, 0.0)
