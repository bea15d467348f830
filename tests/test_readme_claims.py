"""Every number README.md and the user pages under docs/ state is pinned by a test at the precision
it is stated (issue #14).

``CLAIMS`` maps each page to the numbers it states (the text as it appears there) and each of
those to the test that pins it; many live in the modules where the quantity is measured anyway
(friction, accuracy, acceptance, ...), the rest are below.
:func:`test_every_claim_is_on_its_page_and_has_its_test` checks that each listed text is still on
its page and that each named test exists, so a changed claim fails here until its test is
changed too.

A number stated to ``n`` significant digits is checked to round to it (``_rounds_to``), a
bound ("< 1e-18") as a bound. The generated tables of docs/results.md, docs/rig.md,
docs/margins.md and ``docs/results_table.md`` are
regenerated from ``run_scenarios(10.0)`` (the session fixture ``scenario_runs`` of
tests/conftest.py, run once for every test here) and compared text for text.

Not pinned (measurements of one machine and day, stated as such): the benchmark's wall
times (only their arithmetic and targets are checked here), "about 12 s on 2 cores", the
tune times and the 80-evaluation rig search ("in one measured run", re-run by
``pm-mujoco tune --rig --controller ndobc``), and the
history of the tuning run ("36 distinct candidates", re-derived by
``pm-mujoco tune --controller ndobc --method search``
in 5-15 minutes).
"""

from __future__ import annotations

import inspect
import math
import re
import runpy
from decimal import Decimal
from pathlib import Path

import mujoco
import numpy as np
import pytest

from controllers import NDOBC_PRESETS
from pm_mujoco.core.params import SLIDER_RANGE_M, PlantConfig, corner_params, muscle_set
from pm_mujoco.design import tuning
from pm_mujoco.jobs.reproduce import FIGURES, headline_markdown
from pm_mujoco.jobs.reproduce.running import find_row
from pm_mujoco.jobs.reproduce.tables import ratio_range
from pm_mujoco.sim.bench import TARGETS
from pm_mujoco.sim.model import build_model
from pm_mujoco.sim.rollout import Trajectory, run_closed_loop

ROOT = Path(__file__).resolve().parent.parent

_RIG_FLAGS = "test_rig.py::test_rig_flag_gives_the_rig_profile_and_each_knob_overrides_it"

#: Page (path from the repository root) -> its stated text -> the test that pins it ("file::test";
#: this file when no file is given).
CLAIMS: dict[str, dict[str, str]] = {
    "README.md": {
        "0.829 kg": "test_params.py::test_table1_c_in_si",
        "end stops at -10 mm and +50 mm": "test_rig_and_procedure_constants",
        "over the 64 corners, a Monte Carlo sample and a friction grid": (
            "test_sweep.py::test_cases_cover_the_corners_the_sample_and_the_grid"
        ),
        "exits with code 2 and one line": "test_cli_rollout.py::test_bad_arguments_exit_2_with_one_line",
        "one simulated hour": "test_soak.py::test_one_simulated_hour_error_bounded_and_estimate_without_drift",
        "K(P) > 0 below 263 kPa (K0/(-K1) = 1.5010e4/5.703e-2 Pa)": "test_stiffness_band_and_runaway_above_it",
        "above it the plant runs to the upper end stop": "test_stiffness_band_and_runaway_above_it",
        "its worst ±10 % corner tracks the sine within 0.4155 mm": (
            "test_rig_design.py::test_on_the_default_box_the_design_meets_the_margin"
        ),
    },
    "docs/model.md": {
        "0.829 kg": "test_params.py::test_table1_c_in_si",
        "| F0 | -103.36 | N |": "test_params.py::test_table1_c_in_si",
        "| F1 | 7.1975e-4 | N/Pa |": "test_params.py::test_table1_c_in_si",
        "| K0 | 1.5010e4 | N/m |": "test_params.py::test_table1_c_in_si",
        "| K1 | -5.703e-2 | N/(m*Pa) |": "test_params.py::test_table1_c_in_si",
        "| B0 | 52.08 | N*s/m |": "test_params.py::test_table1_c_in_si",
        "| B1 | -1.245e-4 | N*s/(m*Pa) |": "test_params.py::test_table1_c_in_si",
        "C1 = 0.9*C and C2 = 1.1*C": "test_params.py::test_c1_c2_match_printed_table1",
        "`g` = 9.81 m/s^2": "test_params.py::test_table1_c_in_si",
        "`K0/(-K1)` = 263 kPa (1.5010e4/5.703e-2 Pa": "test_stiffness_band_and_runaway_above_it",
        "the plant runs to the upper end stop": "test_stiffness_band_and_runaway_above_it",
        "`B(P)` turns negative above\n418 kPa": "test_stiffness_band_and_runaway_above_it",
        "end stops at -10 mm and +50 mm": "test_rig_and_procedure_constants",
        "(default 2 N)": "test_params.py::test_plant_config_defaults_and_replace",
        "(default 5 N*s/m)": "test_model.py::test_mjcf_holds_the_default_numbers",
        "at 20 mm/s it gives 1.0 N instead of 2 N": "test_default_soft_friction_is_a_damper_at_low_speed",
        "`solreffriction` 0.002 s, `solimpfriction` d0 0.9999 and `noslip_iterations` 3": (
            "test_friction.py::test_friction_settings_in_model"
        ),
        "creep < 1e-18 m/s": "test_friction.py::test_below_coulomb_level_the_mass_stays_put",
        "(3.6e-8 relative)": "test_friction.py::test_sliding_mass_decelerates_as_ideal_coulomb",
        "clamped to 0..600 kPa": "test_plant.py::test_pressure_clamped_to_supply_limits",
        "valve lag is off by default": "test_params.py::test_plant_config_defaults_and_replace",
        "RK4 at 1 ms": "test_params.py::test_plant_config_defaults_and_replace",
        "the error is 2e-9 m with RK4": "test_accuracy.py::test_rk4_matches_exact_solution",
        "3e-4 m with Euler": "test_accuracy.py::test_first_order_integrators_are_much_worse",
        "`gainprm = F1 -K1 -B1`": "test_model.py::test_mjcf_holds_the_default_numbers",
        "`biasprm = F0 -K0 -B0`": "test_model.py::test_mjcf_holds_the_default_numbers",
        "bit-identical where both apply": "test_plant.py::test_hook_equals_native",
        "over t >= 1 s of a 10 s run": "test_rig_and_procedure_constants",
        "2 % settling time": "test_metrics.py::test_known_overshoot_and_settling",
        "below 0.1 mm on the chamber alone": "test_identify_realistic.py::test_chamber_only_log_is_explained",
        "below 0.35 mm on the realistic profile, at least twice": (
            "test_identify_realistic.py::test_hysteresis_leaves_a_residual"
        ),
        "5 s runs in one batch": "test_reproduce.py::test_realistic_and_friction_sections",
        "On 10 s logs of set C": "test_identify_realistic.py::test_hysteresis_leaves_a_residual",
        "what the 12 N hysteresis leaves unexplained": "test_identify_realistic.py::test_hysteresis_leaves_a_residual",
    },
    "docs/results.md": {
        "| NDOBC `100hz` + friction model | 0.0104 | 0.0097 | 0.0116 |": (
            "test_friction_model.py::test_the_friction_table_on_the_results_page_is_the_measured_one"
        ),
        "(0.0114 mm with no plant friction at all)": (
            "test_friction_model.py::test_the_100hz_floor_on_c2_without_friction"
        ),
        "Figures 2-10": "test_reproduce_writes_figures_2_to_10",
        "100 Hz control, 1 ms RK4 physics, Coulomb 2 N plus\nviscous 5 N*s/m friction, and 10 s": (
            "test_reproduce.py::test_json_parses_with_the_documented_fields"
        ),
        "| NDOBC (`100hz`) | C | 0.0004781 |": "test_headline_table_on_the_pages_is_the_regenerated_one",
        "Sine RMS relative to NDOBC on C, C1, C2:": "test_headline_table_on_the_pages_is_the_regenerated_one",
        "**The fair comparison is the PID with the model feedforward**": "test_observer_and_pid_ratios",
        "(K = 700 N*s/m, Kp = 500 N/m)": "test_gains_are_the_shipped_ones",
        "-21 and\n-886 rad/s": "test_paper_gains_continuous_poles",
        "ρ = 6.83 at 100 Hz": "test_paper_gains_radii_and_safety_stop",
        "hits the safety stop within 0.03 s": "test_paper_gains_radii_and_safety_stop",
        "ρ = 0.979 at\n1 kHz": "test_paper_gains_radii_and_safety_stop",
        "(K = 109.369 N*s/m, Kp = 1449.692 N/m, c1 = 10,\nc2 = 70.862 N*s/m)": "test_gains_are_the_shipped_ones",
        "ρ = 0.39 at a 15 mm hold on C": "test_100hz_preset_radius_on_c",
        "`w_cl` = 70 rad/s,\n`k_eso` = 5, `b0` = 2.416e-3 (m/s^2)/Pa": "test_gains_are_the_shipped_ones",
        "worst corner\nradius 0.924": "test_gain_design.py::test_the_shipped_gains_are_what_tune_writes_on_set_c",
        "at most 0.80 over the 64 corners": "test_gain_design.py::test_the_shipped_gains_are_what_tune_writes_on_set_c",
        "at 2, 15 and 30 mm": "test_rig_and_procedure_constants",
        "these ideal-loop bandwidths hit the safety stop on C,\nC1 and C2": (
            "test_rig_acceptance.py::test_adrc_on_the_rig_hits_the_safety_stop"
        ),
    },
    "docs/tuning.md": {
        "64 corners of the ±10 % box": "test_rig_and_procedure_constants",
        "at 2, 15 and 30 mm": "test_rig_and_procedure_constants",
        "more than 5 times the median RMS (+0.01 mm)": "test_rig_and_procedure_constants",
        "0.95, 0.90, ..., 0.75": "test_rig_and_procedure_constants",
        "The PID passed under 0.95.": "test_gain_design.py::test_the_shipped_gains_are_what_tune_writes_on_set_c",
        "NDOBC needed 0.80": "test_gain_design.py::test_the_shipped_gains_are_what_tune_writes_on_set_c",
        "with radius 1.0230 to 1.0597 above the limit 1.00": (
            "test_tune.py::test_tune_rig_runs_every_step_on_the_rig_from_the_rig_preset"
        ),
        "tracks the sine on it to 0.017 mm RMS": (
            "test_far_muscle.py::test_ndobc_tuned_for_the_far_muscle_tracks_the_sine_on_it"
        ),
        "`--controller pid`) at 0.038 mm": (
            "test_far_muscle.py::test_pid_tuned_for_the_far_muscle_tracks_the_sine_on_it"
        ),
        "(x1.25 here;": (
            "test_far_muscle.py::test_the_fair_pid_search_starts_from_its_documented_start_scaled_by_the_input_gain"
        ),
        "(worst radius below 0.85 for NDOBC, and\n0.994 for the PID": (
            "test_rig_design.py::test_the_rig_design_is_stable_on_every_corner_of_the_small_box"
        ),
        "tracks the sine on C, C1 and C2 below 0.10 mm": (
            "test_rig_design.py::test_the_rig_ndobc_tracks_the_sine_with_friction"
        ),
        "Its worst radius is 0.9908": "test_rig_design.py::test_on_the_default_box_the_design_meets_the_margin",
        "a worst sine RMS of 0.4155 mm": "test_rig_design.py::test_on_the_default_box_the_design_meets_the_margin",
        "-3336 against -3343 N/m learnt": (
            "test_estimator_stiffness.py::test_the_predicted_slope_is_the_slope_learnt_on_the_stiff_corner"
        ),
        "no design of the grid gets\nbelow 1.00 on every corner": (
            "test_rig_design.py::test_without_the_stiffness_term_no_default_box_design_is_under_one"
        ),
    },
    "docs/rig.md": {
        "keeps the seed's start, so its results in [Results](results.md) are unchanged": (
            "test_rig.py::test_the_ideal_profile_keeps_the_seed_start_and_its_results"
        ),
        "| transport delay of the position | `--delay N` | 1 control sample |": _RIG_FLAGS,
        "| encoder resolution | `--encoder M` | 1e-5 m |": _RIG_FLAGS,
        "| first-order chamber-pressure lag | `--valve-lag S` | 0.010 s |": _RIG_FLAGS,
        "With the exact velocity, noise and quantisation cost little": (
            "test_sensing.py::test_with_the_exact_velocity_noise_and_quantisation_cost_little"
        ),
        "diverges once the velocity is differenced from the\nposition or the measurement is one sample late": (
            "test_sensing.py::test_imperfect_sensing_ends_in_the_safety_stop_at_the_measured_time"
        ),
        "about 12 000 N/m of\npressure-dependent stiffness": "test_pressure_dependent_stiffness_at_the_sine_midpoint",
        "| NDOBC (`rig`) | C | 0.01271 |": "test_headline_table_on_the_pages_is_the_regenerated_one",
        "±10 % box is 0.2388 mm, with no safety stop": (
            "test_estimator_stiffness.py::test_the_rig_preset_passes_the_verification_with_friction_in_the_model"
        ),
        "The searched gains have a worst\nradius of 1.06 there": (
            "test_estimator_stiffness.py::test_the_rig_preset_passes_the_verification_with_friction_in_the_model"
        ),
        "(worst 0.9908)": "test_rig_design.py::test_on_the_default_box_the_design_meets_the_margin",
        "tracks the sine within 0.4155 mm": "test_rig_design.py::test_on_the_default_box_the_design_meets_the_margin",
        "C, C1 and C2 within 0.0414 mm": "test_rig_design.py::test_on_the_default_box_the_design_meets_the_margin",
        "slope (-3343 N/m\nat the end of a 10 s sine)": (
            "test_estimator_stiffness.py::test_the_predicted_slope_is_the_slope_learnt_on_the_stiff_corner"
        ),
        "(worst 0.9925), their 64-corner verification passes with no safety stop (worst sine RMS\n1.277 mm, "
        "worst step RMS 0.0760 mm), and they track C, C1 and C2 within 0.2243 mm": (
            "test_rig_design.py::test_the_rig_pid_preset_is_the_design_on_the_default_box"
        ),
        "(the chosen one: 0.1547 mm,\nagainst the preset's 0.1463 mm)": (
            "test_rig_design.py::test_on_the_default_box_the_design_meets_the_margin"
        ),
    },
    "docs/margins.md": {
        "`pm-mujoco margins [--json]`": "test_margins_table_on_its_page_is_the_regenerated_one",
        "`pm-mujoco margins --physics realistic` (or": (
            "test_realistic_margins_table_on_its_page_is_the_regenerated_one"
        ),
        "a step to 30 mm ends in the safety stop": (
            "test_margins_physics.py::test_adrc_rig_preset_unstable_radius_is_a_safety_stop_without_coulomb_friction"
        ),
        "By default that is -2.5e-4 N/Pa, 35 % of set": (
            "test_margins_physics.py::test_stuck_play_operators_are_a_local_stiffness_of_the_pressure"
        ),
        "12.5 kPa": "test_margins_physics.py::test_stuck_play_operators_are_a_local_stiffness_of_the_pressure",
        "2.6 times at 2 mm on C": (
            "test_margins_physics.py::test_the_valve_kink_is_linearised_with_the_mean_of_its_two_gains"
        ),
        "1.080 with the filling gain both ways,\n  0.918 with the venting gain": (
            "test_margins_physics.py::test_the_valve_kink_is_linearised_with_the_mean_of_its_two_gains"
        ),
        "to 1e-9": "test_margins_physics.py::test_seed_radii_are_those_of_the_map_before_the_physics_option",
        "decays per period by the radius, within 0.005": (
            "test_margins_physics.py::test_the_radius_on_the_chamber_predicts_the_decay_of_a_small_step_in_a_rollout"
        ),
        "`exp(-(ki/kp) T)` = 0.905": (
            "test_margins_physics.py::test_stuck_play_operators_are_a_local_stiffness_of_the_pressure"
        ),
        "At 1 sample it decays below 1e-9 m": (
            "test_margins_physics.py::test_a_delay_past_the_margin_grows_in_a_rollout_and_one_within_it_decays"
        ),
    },
    "docs/performance.md": {
        "| (b) `run_closed_loop`, native path | 0.0923 | 108k |": "test_benchmark_table_is_consistent",
        "(b)/(a) = 1.11 (target ≤ 1.3)": "test_benchmark_table_is_consistent",
        "(c)/(b) = 1.84 (target ≤ 2.5)": "test_benchmark_table_is_consistent",
        "98 % of (e)'s steps per second (target ≥ 85 %)": "test_benchmark_table_is_consistent",
        "(f2) gives 1.45 times the throughput of (f1)": "test_benchmark_table_is_consistent",
        "exits with\n130 or 143": "test_checkpoint.py::test_sigterm_exits_143_and_resumes_exactly",
        "It refuses a\ndiffering setting with exit 2": (
            "test_checkpoint.py::test_resume_refuses_a_different_configuration"
        ),
    },
    "docs/envs.md": {
        "| NDOBC | 871.8 | 0.019 |": (
            "test_suite.py::test_the_reward_table_on_the_environments_page_is_the_measured_one"
        ),
        "40 of the 1000 steps": (
            "test_suite.py::test_no_reward_of_the_error_alone_separates_ndobc_and_pid_by_5_percent"
        ),
    },
    "docs/identify.md": {
        "`B(P)` within 10 % and the Coulomb\nlevel within 20 %": (
            "test_excite_rig.py::test_identify_excite_rig_logs_with_the_known_delay_meet_the_tolerances"
        ),
        "more than 10 % off": "test_excite_rig.py::test_identify_an_excite_rig_log_without_the_delay_is_far_off",
        "it finds the 10 ms within one log sample": (
            "test_excite_rig.py::test_identify_auto_finds_the_rig_delay_and_fits_within_the_limits"
        ),
    },
}
#: The text of every page of :data:`CLAIMS`.
PAGES = {name: (ROOT / name).read_text() for name in CLAIMS}


def _normalise(text: str) -> str:
    return " ".join(text.split())


def _rounds_to(value: float, claim: str) -> bool:
    """True if ``value`` rounded to the significant digits of ``claim`` (e.g. "0.979") equals it."""
    exponent = Decimal(claim).as_tuple().exponent
    return Decimal(repr(float(value))).quantize(Decimal(1).scaleb(exponent)) == Decimal(claim)


def test_rounds_to():
    assert _rounds_to(6.834, "6.83") and not _rounds_to(6.836, "6.83")
    assert _rounds_to(0.3839, "0.38") and _rounds_to(11.66, "11.7") and not _rounds_to(0.32, "0.38")


def test_every_claim_is_on_its_page_and_has_its_test():
    for page, claims in CLAIMS.items():
        text = _normalise(PAGES[page])
        for claim, where in claims.items():
            assert _normalise(claim) in text, f"{page} no longer says {claim!r}: update its test and CLAIMS"
            path, _, name = where.rpartition("::")
            source = (Path(__file__).parent / (path or Path(__file__).name)).read_text()
            assert re.search(rf"^def {name}\(", source, re.M), f"{where} (pinning {claim!r}) does not exist"


# -- the headline table ------------------------------------------------------------------------
def _tables(text: str) -> list[str]:
    """The Markdown tables of ``text`` (runs of lines starting with ``|``), in order."""
    tables, current = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            current.append(line)
        elif current:
            tables.append("\n".join(current))
            current = []
    return tables


def _section(text: str, title: str) -> str:
    """The body of the ``## title`` section of ``text``."""
    body = text.split(f"\n## {title}\n", 1)[1]
    return body.split("\n## ", 1)[0]


def _docs_script() -> dict:
    return runpy.run_path(str(ROOT / "scripts" / "make_docs_figures.py"))


def test_headline_table_on_the_pages_is_the_regenerated_one(scenario_runs):
    rows, _, _ = scenario_runs
    seed_table, rig_table, finding_table = _tables(headline_markdown(rows))
    assert _tables(_section(PAGES["docs/results.md"], "Headline result")) == [seed_table], (
        "docs/results.md's headline table differs from headline_markdown(run_scenarios(10.0)): "
        "run `python scripts/make_docs_figures.py`"
    )
    assert _tables(_section(PAGES["docs/rig.md"], "Results on the rig")) == [rig_table]
    assert "diverged at" in finding_table  # the 100 Hz finding is in docs/results_table.md only
    # what the script would write: both tables and both ratio lines
    page_with_tables = _docs_script()["page_with_tables"]
    for name in ("results.md", "rig.md"):
        assert page_with_tables(name, PAGES[f"docs/{name}"], rows) == PAGES[f"docs/{name}"], name


def test_results_table_file_is_the_regenerated_one(scenario_runs):
    """docs/results_table.md equals what scripts/make_docs_figures.py writes now, up to the MuJoCo
    version it names (the one it was generated with; the numbers must not depend on it)."""
    rows, _, _ = scenario_runs
    text = (ROOT / "docs" / "results_table.md").read_text()
    stated = re.search(r", MuJoCo (\S+)\)\. ", text)
    assert stated, "docs/results_table.md names no MuJoCo version"
    config = PlantConfig()
    settings = {
        "duration_s": 10.0,
        "coulomb_friction_n": config.coulomb_friction_n,
        "viscous_friction_ns_per_m": config.viscous_friction_ns_per_m,
        "versions": {"mujoco": stated.group(1)},
    }
    expected = _docs_script()["results_table_text"](rows, settings)
    assert text == expected, "docs/results_table.md is stale: run `python scripts/make_docs_figures.py`"


def _sine_rms(rows, controller: str, plant: str) -> float:
    return find_row(rows, group="seed", controller=controller, plant=plant, reference="sine")["rms_mm"]


def test_observer_and_pid_ratios(scenario_runs):
    """docs/results.md: the fair ratio is against the PID with the model feedforward, the plain one beside it.

    The ratio lines themselves are generated (tests above); here what the prose says of them: the
    fair PID is within the issue's 0.06 mm, the observer still wins against it, and the plain
    PID's ratio is several times the fair one.
    """
    rows, _, _ = scenario_runs
    fair = [_sine_rms(rows, "pid", p) for p in ("C", "C1", "C2")]
    assert max(fair) <= 0.06, fair  # measured 0.037-0.044 mm
    fair_lo, fair_hi = ratio_range(rows, "seed", "pid")
    plain_lo, _ = ratio_range(rows, "seed", "pid-plain")
    assert 1.5 < fair_lo <= fair_hi < 3.0 and plain_lo > 3 * fair_hi, (fair_lo, fair_hi, plain_lo)


def test_margins_table_on_its_page_is_the_regenerated_one():
    """docs/margins.md's table equals ``format_table(margins())`` now (about a minute)."""
    from pm_mujoco.design.margins import format_table, margins

    table = format_table(margins())
    assert _tables(_section(PAGES["docs/margins.md"], "The shipped presets")) == [table], (
        "docs/margins.md's table is stale: run `python scripts/make_docs_figures.py`"
    )


def test_realistic_margins_table_on_its_page_is_the_regenerated_one():
    """docs/margins.md's realistic table equals ``pm-mujoco margins --physics realistic``'s (the rig
    presets; about 10 s of CPU)."""
    from pm_mujoco.design.margins import SHIPPED, format_table, margins

    table = format_table(margins([s for s in SHIPPED if s[1] == "rig"], physics="realistic"))
    assert _tables(_section(PAGES["docs/margins.md"], "On the realistic physics")) == [table], (
        "docs/margins.md's realistic table is stale: paste `pm-mujoco margins --physics realistic`"
    )


# -- the 100 Hz finding ------------------------------------------------------------------------
def test_paper_gains_continuous_poles():
    """Independent reference: the designed error ODE M*edd + (B0 + K)*ed + (K0 + Kp)*e = 0 on set C."""
    mp, g = muscle_set("C"), NDOBC_PRESETS["paper"]
    poles = np.roots([mp.mass_kg, mp.B0 + g["K"], mp.K0 + g["Kp"]])
    assert np.all(poles.imag == 0.0)
    assert sorted(round(float(p)) for p in poles.real) == [-886, -21]


def test_paper_gains_radii_and_safety_stop(scenario_runs):
    """docs/results.md: "ρ = 6.83 at 100 Hz, where the rollout hits the safety stop within 0.03 s;
    ρ = 0.979 at 1 kHz"."""
    rows, _, _ = scenario_runs
    at_100 = [r for r in rows if r["controller"] == "ndobc" and r["preset"] == "paper" and r["rate_hz"] == 100.0]
    at_1k = [r for r in rows if r["controller"] == "ndobc" and r["preset"] == "paper" and r["rate_hz"] == 1000.0]
    assert {r["reference"] for r in at_100} == {r["reference"] for r in at_1k} == {"step", "sine"}
    for r in at_100:
        assert _rounds_to(r["spectral_radius"], "6.83"), r["scenario"]
        assert r["diverged"] and _rounds_to(r["divergence_time_s"], "0.03"), (r["scenario"], r["divergence_time_s"])
        assert ": end stop: " in r["divergence_message"]
    for r in at_1k:
        assert _rounds_to(r["spectral_radius"], "0.979") and not r["diverged"], r["scenario"]


def test_100hz_preset_radius_on_c(scenario_runs):
    """docs/results.md: "The `100hz` preset ... gives ρ = 0.39 at a 15 mm hold on C"."""
    rows, _, _ = scenario_runs
    row = find_row(rows, group="seed", controller="ndobc", preset="100hz", plant="C", reference="sine")
    assert _rounds_to(row["spectral_radius"], "0.39"), row["spectral_radius"]


def test_gains_are_the_shipped_ones():
    """The gains docs/results.md states are those of controllers.presets and controllers.adrc, to the digits stated."""
    paper, fast = NDOBC_PRESETS["paper"], NDOBC_PRESETS["100hz"]
    assert (paper["K"], paper["Kp"]) == (700.0, 500.0)
    stated = {"K": "109.369", "Kp": "1449.692", "c1": "10", "c2": "70.862"}
    for name, text in stated.items():
        assert _rounds_to(fast[name], text), (name, fast[name])
    from controllers.adrc import ADRC_GAINS

    for name, text in {"w_cl": "70", "k_eso": "5", "b0": "2.416e-3"}.items():
        assert _rounds_to(ADRC_GAINS[name], text), (name, ADRC_GAINS[name])


def test_rig_and_procedure_constants():
    """Constants the pages name: end stops, metric window and run length, the tuning procedure."""
    assert SLIDER_RANGE_M == (-0.010, 0.050)
    run = inspect.signature(run_closed_loop).parameters
    assert run["duration_s"].default == 10.0 and run["control_rate_hz"].default == 100.0
    assert inspect.signature(Trajectory.metrics).parameters["t_start_s"].default == 1.0
    corners = list(corner_params())
    assert len(corners) == 64
    c = muscle_set("C")
    for _label, p in corners:
        for name in ("F0", "F1", "K0", "K1", "B0", "B1"):
            scale = getattr(p, name) / getattr(c, name)
            assert scale == pytest.approx(0.9, rel=1e-12) or scale == pytest.approx(1.1, rel=1e-12), (name, scale)
    assert tuning.OPERATING_POINTS_M == (0.002, 0.015, 0.030)
    assert (tuning.CORNER_SPREAD_LIMIT, tuning.CORNER_RMS_FLOOR_MM) == (5.0, 0.01)
    assert tuning.RADIUS_LIMITS == (0.95, 0.90, 0.85, 0.80, 0.75) and tuning.RADIUS_LIMIT == 0.95


def test_reproduce_writes_figures_2_to_10():
    """docs/results.md: "Figures 2-10, plus pressure and disturbance-estimate plots" (the seed's Fig. 10
    has two panels)."""
    seed = [name for name in FIGURES if int(re.match(r"fig(\d+)", name).group(1)) <= 10]
    numbers = sorted({int(re.match(r"fig(\d+)", name).group(1)) for name in seed})
    assert numbers == list(range(2, 11))
    extra = [name for name in FIGURES if name not in seed]
    assert any("pressure" in n for n in extra) and any("disturbance" in n for n in extra)


# -- the model ---------------------------------------------------------------------------------
def test_default_soft_friction_is_a_damper_at_low_speed():
    """docs/model.md: "MuJoCo's default soft friction acts like a damper at low speed: at 20 mm/s it gives
    1.0 N instead of 2 N".

    The default plant (Coulomb 2 N, viscous 5 N*s/m) with MuJoCo's default friction settings
    (``solreffriction`` 0.02 1, ``solimpfriction`` 0.9 0.95 0.001 0.5 2, no noslip): the mass
    at 15 mm under its holding pressure, sliding up at 20 mm/s; the friction force is the
    joint's constraint force. With the model's settings it is the full Coulomb level.
    """

    def friction_n(model: mujoco.MjModel, v: float) -> float:
        data = mujoco.MjData(model)
        data.qpos[0], data.qvel[0] = 0.015, v
        data.ctrl[0] = muscle_set("C").holding_pressure_pa(0.015)
        mujoco.mj_forward(model, data)
        return -float(data.qfrc_constraint[0])

    tuned = build_model(PlantConfig(), "native")
    soft = build_model(PlantConfig(), "native")
    soft.dof_solref[0] = (0.02, 1.0)
    soft.dof_solimp[0] = (0.9, 0.95, 0.001, 0.5, 2.0)
    soft.opt.noslip_iterations = 0
    assert friction_n(tuned, 0.02) == pytest.approx(2.0, abs=1e-9)
    f = friction_n(soft, 0.02)
    assert _rounds_to(f, "1.0"), f
    # a damper: proportional to the speed below the Coulomb level
    assert friction_n(soft, 0.002) == pytest.approx(f / 10.0, rel=1e-6)


def test_stiffness_band_and_runaway_above_it():
    """README and docs/model.md: K(P) = K0 + K1*P > 0 below 263 kPa (K0/(-K1) = 1.5010e4/5.703e-2 Pa,
    the same for C, C1, C2), B(P) < 0 above 418 kPa, and above the band the plant runs to the
    upper end stop: a constant pressure just above it, or the supply's top, takes the mass from
    rest anywhere in the range to +50 mm."""
    c = muscle_set("C")
    assert (c.K0, -c.K1) == (1.5010e4, 5.703e-2)
    for name in ("C", "C1", "C2"):
        m = muscle_set(name)
        band = m.K0 / (-m.K1)
        assert _rounds_to(band / 1e3, "263"), (name, band)
        assert m.K0 + m.K1 * (band - 1.0) > 0.0 > m.K0 + m.K1 * (band + 1.0), name
        assert _rounds_to(m.B0 / (-m.B1) / 1e3, "418"), name
    model = build_model(PlantConfig(), "native")
    data = mujoco.MjData(model)
    top = SLIDER_RANGE_M[1]
    for pressure_pa in (c.K0 / (-c.K1) + 1e3, 600e3):
        for x0 in (-0.009, 0.015, 0.045):
            mujoco.mj_resetData(model, data)
            data.qpos[0], data.ctrl[0] = x0, pressure_pa
            for _ in range(2000):  # 2 s at 1 ms
                mujoco.mj_step(model, data)
            assert data.qpos[0] > top - 1e-3, (pressure_pa, x0, data.qpos[0])


# -- sensing -----------------------------------------------------------------------------------
def test_pressure_dependent_stiffness_at_the_sine_midpoint():
    """docs/rig.md: dividing by H1(x) "cancels about 12 000 N/m of pressure-dependent stiffness":
    -K1*P at the holding pressure of the sine's mid-point (15 mm) on set C."""
    c = muscle_set("C")
    stiffness = -c.K1 * c.holding_pressure_pa(0.015)
    assert _rounds_to(stiffness, "1.2e4"), stiffness


# -- the benchmark table -----------------------------------------------------------------------
def _interval(text: str) -> tuple[float, float]:
    """The values a number printed as ``text`` (e.g. "0.107", "119k") can have been."""
    scale = 1e3 if text.endswith("k") else 1.0
    d = Decimal(text.rstrip("k"))
    half = Decimal(5).scaleb(d.as_tuple().exponent - 1)
    return float(d - half) * scale, float(d + half) * scale


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] <= b[1] and b[0] <= a[1]


def test_benchmark_table_is_consistent():
    """The benchmark figures are one day's measurement and are not re-measured here; what is
    checked: the steps/s follow from the wall times (10 s at 1 ms; N = 1000 for (d), (e); 4 runs
    for (f1), (f2)), the
    ratios from the rows, the targets are those of pm_mujoco.sim.bench, and each stated ratio meets
    its target."""
    section = _section(PAGES["docs/performance.md"], "Benchmark")
    rows = {}
    for line in _tables(section)[0].splitlines()[2:]:
        label, wall, rate = (c.strip() for c in line.strip("|").split("|"))
        rows[label[1 : label.index(")")]] = (_interval(wall), _interval(rate))
    assert set(rows) == {"a", "b", "c", "d", "e", "f1", "f2"}
    steps = {k: 10_000 * (1000 if k in "de" else 4 if k.startswith("f") else 1) for k in rows}
    for k, (wall, rate) in rows.items():
        assert _overlap((steps[k] / wall[1], steps[k] / wall[0]), rate), k

    def ratio(text: str) -> tuple[float, float]:
        return _interval(re.search(text, section).group(1))

    def quotient(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
        return a[0] / b[1], a[1] / b[0]

    native_bare = ratio(r"\(b\)/\(a\) = ([\d.]+) \(target ≤ 1\.3\)")
    hook_native = ratio(r"\(c\)/\(b\) = ([\d.]+) \(target ≤ 2\.5\)")
    batched = ratio(r"\(d\) reaches (\d+) % of \(e\)'s steps per second \(target ≥ 85 %\)")
    assert _overlap(native_bare, quotient(rows["b"][0], rows["a"][0]))
    assert _overlap(hook_native, quotient(rows["c"][0], rows["b"][0]))
    assert _overlap(tuple(100 * v for v in quotient(rows["d"][1], rows["e"][1])), batched)
    assert (TARGETS["native/bare"], TARGETS["hook/native"], TARGETS["batched/rollout"]) == (1.3, 2.5, 0.85)
    assert math.fsum(native_bare) / 2 <= 1.3 and math.fsum(hook_native) / 2 <= 2.5 and math.fsum(batched) / 2 >= 85
    threads = ratio(r"\(f2\) gives ([\d.]+) times the throughput of \(f1\)")
    assert _overlap(threads, quotient(rows["f1"][0], rows["f2"][0]))
