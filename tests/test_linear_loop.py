"""The fast radius (pm_mujoco.design.linear_loop) against the simulator's (design.stability)."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import make_controller
from pm_mujoco.core.params import PlantConfig, corner_params, muscle_set
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.core.sensing import Sensor
from pm_mujoco.design.linear_loop import fast_spectral_radii, plant_period_map
from pm_mujoco.design.stability import lane_spectral_radii
from pm_mujoco.design.tuning import OPERATING_POINTS_M
from pm_mujoco.sim.plant import Plant

#: Largest difference to the simulator's radius (absolute).
TOLERANCE = 1e-5
#: The shipped presets: (kind, preset, rig profile or None).
PRESETS = [
    ("ndobc", "100hz", None),
    ("ndobc", "paper", None),
    ("ndobc-no-observer", "100hz", None),
    ("pid", "100hz", None),
    ("pid-plain", "100hz", None),
    ("adrc", "100hz", None),
    ("ndobc", "rig", RIG),
    ("pid", "rig", RIG),
]


def _pairs(rig, corners):
    base = PlantConfig() if rig is None else rig.plant_config(PlantConfig())
    plants = [base.replace(muscle=params) for _label, params in corners]
    sensor = None if rig is None or rig.senses_exactly else rig.sensor()
    return [p for p in plants for _ in OPERATING_POINTS_M], [x for _ in plants for x in OPERATING_POINTS_M], sensor


def _agree(controller, plants, refs, sensor, integrators=("rk4", "exact")):
    slow = lane_spectral_radii(controller, plants, refs, sensor=sensor)
    assert np.isfinite(slow).all()
    for integrator in integrators:
        fast = fast_spectral_radii(controller, plants, refs, sensor=sensor, integrator=integrator)
        # exact: + the simulator's RK4 error at 1 ms (up to 2.2e-5 on the rig NDOBC's corners)
        tol = TOLERANCE if integrator == "rk4" else 3 * TOLERANCE
        assert np.max(np.abs(fast - slow)) < tol, (integrator, np.max(np.abs(fast - slow)))


@pytest.mark.parametrize(("kind", "preset", "rig"), PRESETS, ids=[f"{k}-{p}" for k, p, _ in PRESETS])
def test_presets_agree_with_the_simulator_on_some_corners(kind, preset, rig):
    plants, refs, sensor = _pairs(rig, corner_params()[::9])
    _agree(make_controller(kind, preset=preset, rig=rig), plants, refs, sensor)


def test_all_corners_agree_with_the_simulator():
    """The tuning's 64 corners x 3 operating points, NDOBC ``100hz``."""
    plants, refs, sensor = _pairs(None, corner_params())
    _agree(make_controller("ndobc"), plants, refs, sensor, integrators=("rk4",))


@pytest.mark.parametrize(
    ("sensor", "lag_s"),
    [
        (Sensor(delay_samples=2, velocity="exact"), 0.0),
        (Sensor(delay_samples=1, velocity="difference"), 0.0),
        (None, 0.012),
        (Sensor(delay_samples=3, velocity="exact"), 0.004),
    ],
)
def test_delay_differencing_and_valve_lag_agree(sensor, lag_s):
    configs = [PlantConfig(muscle=muscle_set(p), valve_time_constant_s=lag_s) for p in ("C", "C1", "C2")]
    plants = [c for c in configs for _ in OPERATING_POINTS_M]
    refs = [x for _ in configs for x in OPERATING_POINTS_M]
    _agree(make_controller("pid"), plants, refs, sensor)


@pytest.mark.parametrize("lag_s", [0.0, 0.01])
def test_plant_map_is_the_simulators_linearisation(lag_s):
    """``plant_period_map``'s matrices against central differences of MuJoCo's hold (no Coulomb)."""
    config = PlantConfig(coulomb_friction_n=0.0, valve_time_constant_s=lag_s)
    x0 = 0.015
    ad, bd, p0 = plant_period_map([config], [x0], 0.01, integrator="rk4")
    exact, exact_b, _ = plant_period_map([config], [x0], 0.01, integrator="exact")
    plant = Plant(config)

    def hold(z, u):
        plant.reset(x0_m=z[0], pressure0_pa=u)
        plant.data.qvel[0] = z[1]
        if lag_s:
            plant.data.act[0] = z[2]
        plant.step(10)
        return np.array([plant.x_m, plant.xd_m_per_s] + ([float(plant.data.act[0])] if lag_s else []))

    z = np.array([x0, 0.0] + ([p0[0]] if lag_s else []))
    steps = np.array([1e-6, 1e-5] + ([1.0] if lag_s else []))
    num = np.column_stack(
        [(hold(z + dz, p0[0]) - hold(z - dz, p0[0])) / (2 * h) for h, dz in zip(steps, np.diag(steps), strict=True)]
    )
    num_b = (hold(z, p0[0] + 1.0) - hold(z, p0[0] - 1.0)) / 2.0
    scale = np.array([1.0, 100.0] + ([1e-5] if lag_s else []))  # rows in mm-ish units
    assert np.allclose(hold(z, p0[0]), z, atol=1e-12)  # rest at the holding pressure
    assert np.allclose(ad[0] * scale[:, None] / scale, num * scale[:, None] / scale, atol=1e-6)
    assert np.allclose(bd[0], num_b, rtol=1e-6, atol=1e-14)
    assert np.allclose(exact[0], ad[0], atol=1e-3)  # RK4 at 1 ms is close to the exact hold
    assert np.allclose(exact_b[0], bd[0], rtol=1e-3, atol=1e-12)


def test_saturated_and_invalid_inputs():
    ndobc = make_controller("ndobc")
    # no pressure within the supply holds the mass at 45 mm on set C: the command saturates
    radii = fast_spectral_radii(ndobc, [PlantConfig(pressure_max_pa=2.0e5)], [0.045])
    assert radii[0] == np.inf
    with pytest.raises(ValueError, match="reference_m"):
        fast_spectral_radii(ndobc, [PlantConfig()], [0.05])
    with pytest.raises(ValueError, match="references_m"):
        fast_spectral_radii(ndobc, [PlantConfig()], [0.01, 0.02])
    with pytest.raises(ValueError, match="integrator"):
        fast_spectral_radii(ndobc, [PlantConfig()], [0.01], integrator="euler")
    with pytest.raises(ValueError, match="valve lag"):
        fast_spectral_radii(ndobc, [PlantConfig(), PlantConfig(valve_time_constant_s=0.01)], [0.01, 0.01])
    with pytest.raises(ValueError, match="sensor"):
        fast_spectral_radii(
            ndobc, [PlantConfig()], [0.01], sensor=Sensor(velocity="difference", velocity_filter_s=0.01)
        )
