"""Margins on the physics profiles (issue 21): the period map with a chamber and a hysteresis.

:func:`pm_mujoco.design.stability.lane_spectral_radii` with ``physics`` holds the chamber's
pressure and the regulator's integral in its state and linearises the play operators stuck;
these tests check that the seed's radii did not move, that the radius on the chamber predicts
what a direct closed-loop rollout (the engine's single-lane path) does, and the command line.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from controllers import make_controller
from pm_mujoco import PlantConfig, muscle_set
from pm_mujoco.cli import main
from pm_mujoco.core.chamber import ChamberParams, flow_function
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import holding_pressure
from pm_mujoco.core.hysteresis import HysteresisParams, hysteresis_force_n, initial_state, radii_pa
from pm_mujoco.core.physics import RealisticPhysics
from pm_mujoco.core.references import Step
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.design.margins import format_table, margins
from pm_mujoco.design.stability import lane_spectral_radii
from pm_mujoco.sim.rollout import run_closed_loop

from searched_gains import FORMER_RIG_PID_GAINS, SEARCHED_GAINS

POINTS_M = (0.002, 0.015, 0.030)
#: The rig without noise or encoder: a small perturbation's decay is then visible to 1e-15 m.
QUIET_RIG = RIG.replace(position_noise_std_m=0.0, encoder_resolution_m=0.0)


def _rig_plants(name: str, rig=RIG) -> list[PlantConfig]:
    return [rig.plant_config(PlantConfig(muscle=muscle_set(name)))] * len(POINTS_M)


def test_seed_radii_are_those_of_the_map_before_the_physics_option():
    """The seed's radii to 1e-9 of the values lane_spectral_radii gave before it took ``physics``
    (commit 61e6b2a), and a hysteresis of zero width on the instant pressure (the extended map's
    path: step-by-step hold, play operators, the notification after the hold) gives them to 1e-6:
    its pressure goes through the absolute pressure and back ((101325 + P) - 101325, rounded to
    about 3e-11 Pa), which moves the plant's rows of the difference Jacobian by about 1e-8."""
    before = {
        ("ndobc", "rig", "C"): [0.852612781430727, 0.860885295529004, 0.864736334186544],
        ("pid", "rig", "C1"): [0.940802843920073, 0.861463316253415, 0.804847737513811],
        ("adrc", "rig", "C2"): [0.970626434647587, 1.030340163581434, 1.156011536876183],
    }
    former = {"pid": FORMER_RIG_PID_GAINS}  # the rig presets then
    for (kind, preset, plant), want in before.items():
        radii = lane_spectral_radii(
            make_controller(kind, preset=preset, rig=RIG, gains=former.get(kind)),
            _rig_plants(plant),
            POINTS_M,
            sensor=RIG.sensor(),
        )
        np.testing.assert_allclose(radii, want, rtol=0, atol=1e-9, err_msg=f"{kind} {preset} {plant}")
    ideal = make_controller("ndobc", gains=SEARCHED_GAINS["ndobc"])  # the former ``100hz``, as then
    plants = [PlantConfig(muscle=muscle_set("C"))] * len(POINTS_M)
    seed = lane_spectral_radii(ideal, plants, POINTS_M)
    np.testing.assert_allclose(seed, [0.372765463858136, 0.383702943085862, 0.455961344139149], rtol=0, atol=1e-9)
    flat = RealisticPhysics(chamber=None, hysteresis=HysteresisParams(width_n=0.0))
    np.testing.assert_allclose(lane_spectral_radii(ideal, plants, POINTS_M, physics=flat), seed, rtol=0, atol=1e-6)


def _decay_per_period(trajectory, start: int, stop: int) -> float:
    """The tracking error's decay per control period between two windows of 10 samples."""
    e = np.abs(trajectory.x_m - trajectory.xr_m)
    return float((e[stop : stop + 10].max() / e[start : start + 10].max()) ** (1.0 / (stop - start)))


@pytest.mark.parametrize(("kind", "physics"), [("pid", "chamber"), ("ndobc", "realistic")])
def test_the_radius_on_the_chamber_predicts_the_decay_of_a_small_step_in_a_rollout(kind, physics):
    """A 0.1 mm step at 15 mm, in a direct rollout (run_closed_loop: the engine's single-lane
    path, float arithmetic) on the quiet rig without Coulomb friction (which the linearisation
    leaves out): its error decays by the radius per period (measured 0.2-0.3 % apart; the
    dominant mode is real, about the regulator's zero ``ki/kp`` = 10 rad/s, exp(-0.1) = 0.905)."""
    controller = make_controller(kind, preset="rig", rig=RIG)
    config = PlantConfig(muscle=muscle_set("C"), coulomb_friction_n=0.0)
    radius = lane_spectral_radii(
        controller, [QUIET_RIG.plant_config(config)], [0.0151], sensor=QUIET_RIG.sensor(), physics=physics
    )[0]
    step = Step(amplitude_m=1e-4, initial_m=0.015, t_step_s=1.0)
    trajectory = run_closed_loop(controller, step, config, rig=QUIET_RIG, physics=physics, duration_s=3.5, x0_m=0.015)
    rate = _decay_per_period(trajectory, 100 + 60, 100 + 140)  # 0.6-1.4 s after the step
    assert 0.85 < radius < 0.95
    assert abs(rate - radius) < 0.005, (rate, radius)


def test_a_delay_past_the_margin_grows_in_a_rollout_and_one_within_it_decays():
    """NDOBC's rig preset on the realistic profile: delay margin 1 sample (radius 0.90 at 15 mm);
    at 2 samples the radius at 15 mm is above 1 and a 0.1 mm step grows to over 1 mm in a rollout,
    at 1 sample it decays below 1e-9 m."""
    controller = make_controller("ndobc", preset="rig", rig=RIG)
    config = PlantConfig(muscle=muscle_set("C"), coulomb_friction_n=0.0)
    step = Step(amplitude_m=1e-4, initial_m=0.015, t_step_s=1.0)
    late_error = {}
    for delay in (1, 2):
        rig = QUIET_RIG.replace(delay_samples=delay)
        radius = lane_spectral_radii(
            controller, [rig.plant_config(config)], [0.015], sensor=rig.sensor(), physics="realistic"
        )[0]
        assert (radius < 1.0) == (delay == 1), (delay, radius)
        trajectory = run_closed_loop(
            controller, step, config, rig=rig, physics="realistic", duration_s=4.0, x0_m=0.015, on_divergence="return"
        )
        late_error[delay] = float(np.abs(trajectory.x_m - trajectory.xr_m)[-50:].max())
    assert late_error[1] < 1e-9 and late_error[2] > 1e-3, late_error


def test_margins_on_a_profile_say_the_valve_lag_does_not_apply():
    rows = margins([("ndobc", "rig")], ("C",), physics="realistic")
    (row,) = rows
    assert row.physics == "realistic" and not row.valve_lag_applies and row.valve_lag_ms is None
    assert row.delay_samples == 1 and 0.85 < row.nominal_radius < 0.95
    doc = json.loads(json.dumps(row.to_dict(), allow_nan=False))  # what --json prints per row
    assert doc["physics"] == "realistic" and doc["valve_lag_applies"] is False and doc["valve_lag_ms"] is None
    table = format_table(rows)
    assert "| physics |" in table and "| ndobc | rig | C | realistic | 0.899 | 1 | n/a (chamber) |" in table
    with pytest.raises(ParameterError, match="physics"):  # the hysteresis alone takes no valve lag: no rig preset
        margins([("ndobc", "rig")], ("C",), physics="hysteresis")
    with pytest.raises(ParameterError, match="radius"):  # the simulator-free map has no chamber
        margins([("ndobc", "rig")], ("C",), physics="chamber", radius="fast")


def test_cli_margins_realistic_prints_the_table(capsys):
    assert main(["margins", "--physics", "realistic", "--controller", "pid", "--plant", "C"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0].startswith("| controller | preset | plant | physics |") and len(out) == 3
    assert out[2].startswith("| pid | rig | C | realistic | 0.9") and "| n/a (chamber) |" in out[2]


@pytest.mark.parametrize(
    ("argv", "text"),
    [
        (["--physics", "hysteresis", "--preset", "rig"], "--physics: 'hysteresis' takes no valve lag"),
        (["--physics", "realistic", "--controller", "pid-plain", "--preset", "rig"], "--controller/--preset"),
    ],
)
def test_cli_margins_bad_physics_selection_is_one_line(argv, text, capsys):
    assert main(["margins", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pm-mujoco margins: error: ") and text in err[0], err


def _valve_with_gains(params: ChamberParams, pressure_pa: float, fill: float, vent: float) -> ChamberParams:
    """``params`` with the conductances scaled so that the flow per opening at the closed valve,
    at the absolute chamber pressure ``pressure_pa``, is ``fill`` times the supply path's and
    ``vent`` times the exhaust path's (each a fraction of ``(supply + exhaust)`` slopes)."""
    supply = (
        params.supply_conductance_m3_per_s_pa
        * params.supply_pa
        * flow_function(pressure_pa / params.supply_pa, params.critical_ratio, params.laminar_ratio)
    )
    exhaust = (
        params.exhaust_conductance_m3_per_s_pa
        * pressure_pa
        * flow_function(params.atmosphere_pa / pressure_pa, params.critical_ratio, params.laminar_ratio)
    )
    both = supply + exhaust
    return dataclasses.replace(
        params,
        supply_conductance_m3_per_s_pa=params.supply_conductance_m3_per_s_pa * fill * both / supply,
        exhaust_conductance_m3_per_s_pa=params.exhaust_conductance_m3_per_s_pa * vent * both / exhaust,
    )


def test_the_valve_kink_is_linearised_with_the_mean_of_its_two_gains():
    """At the fixed point the valve is closed, where filling and venting have different gains
    (2.6 times at 2 mm on C). Central differences give the radius of a valve with the mean gain
    both ways (the kink's describing-function gain) to 0.001 (docs/margins.md); either gain alone
    gives another radius: NDOBC's rig preset on C at 2 mm, chamber alone, 0.900 central, 1.080
    with the filling gain both ways, 0.918 with the venting gain."""
    controller = make_controller("ndobc", preset="rig", rig=RIG)
    config = RIG.plant_config(PlantConfig(muscle=muscle_set("C")))
    base = ChamberParams()
    p_abs = base.atmosphere_pa + holding_pressure(config.muscle, 0.002)  # the fixed point's chamber pressure

    def radius(chamber: ChamberParams) -> float:
        physics = RealisticPhysics(chamber=chamber, hysteresis=None)
        return float(lane_spectral_radii(controller, [config], [0.002], sensor=RIG.sensor(), physics=physics)[0])

    supply = (
        base.supply_conductance_m3_per_s_pa
        * base.supply_pa
        * flow_function(p_abs / base.supply_pa, base.critical_ratio, base.laminar_ratio)
    )
    exhaust = (
        base.exhaust_conductance_m3_per_s_pa
        * p_abs
        * flow_function(base.atmosphere_pa / p_abs, base.critical_ratio, base.laminar_ratio)
    )
    share = supply / (supply + exhaust)
    central = radius(base)
    mean = radius(_valve_with_gains(base, p_abs, 0.5, 0.5))
    filling = radius(_valve_with_gains(base, p_abs, share, share))
    venting = radius(_valve_with_gains(base, p_abs, 1.0 - share, 1.0 - share))
    assert round(supply / exhaust, 1) == 2.6
    assert abs(central - mean) < 1e-3, (central, mean)
    assert (round(central, 3), round(filling, 3), round(venting, 3)) == (0.900, 1.080, 0.918)


def test_stuck_play_operators_are_a_local_stiffness_of_the_pressure():
    """docs/margins.md: stuck operators give dh/dP = -(W/2N)*sum(1/r_i) = -2.5e-4 N/Pa by default,
    35 % of set C's F1; the smallest radius is 12.5 kPa; the regulator's zero ki/kp = 10 rad/s is
    exp(-0.1) = 0.905 per 10 ms period."""
    params = HysteresisParams()
    centre = 2.0e5
    state = initial_state(params, centre)
    slope = (hysteresis_force_n(params, state, centre + 1.0) - hysteresis_force_n(params, state, centre - 1.0)) / 2.0
    assert round(slope, 10) == -2.5e-4
    assert round(-slope / muscle_set("C").F1, 2) == 0.35
    assert radii_pa(params)[0] == 12.5e3
    chamber = ChamberParams()
    assert round(float(np.exp(-chamber.regulator_ki_per_pa_s / chamber.regulator_kp_per_pa * 0.01)), 3) == 0.905


def test_adrc_rig_preset_unstable_radius_is_a_safety_stop_without_coulomb_friction():
    """ADRC's rig preset reads 'unstable' (radius above 1 at 30 mm on either physics); its rollouts
    hold only because the plant's Coulomb friction (left out of the linearisation) sticks the mass:
    without it a step to 30 mm ends in the safety stop, with set C's 2 N it does not."""
    controller = make_controller("adrc", preset="rig", rig=RIG)
    for physics in ("seed", "realistic"):
        config = PlantConfig(muscle=muscle_set("C"))
        plants = [RIG.plant_config(config)]
        radius = lane_spectral_radii(controller, plants, [0.03], sensor=RIG.sensor(), physics=physics)
        assert radius[0] > 1.05, (physics, radius)
        for coulomb_n, stops in ((0.0, True), (2.0, False)):
            trajectory = run_closed_loop(
                controller,
                Step(amplitude_m=0.03),
                config.replace(coulomb_friction_n=coulomb_n),
                rig=RIG,
                physics=physics,
                duration_s=3.0,
                on_divergence="return",
            )
            assert trajectory.diverged == stops, (physics, coulomb_n)
