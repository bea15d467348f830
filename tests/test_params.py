"""Table 1 coefficients, derived values, scaling, corners and validation (pm_mujoco.core.params)."""

from __future__ import annotations

import dataclasses
import math
from decimal import Decimal

import pytest

from pm_mujoco.core import force_law
from pm_mujoco.core.params import (
    COEFFICIENT_NAMES,
    GRAVITY_M_PER_S2,
    MASS_KG,
    TABLE1_C,
    MuscleParams,
    PlantConfig,
    corner_params,
    muscle_set,
)

# Table 1 of the seed converted to SI by hand (docs/design.md, "The plant"), the independent reference.
SI_TABLE1_C = {
    "F0": -103.36,  # N
    "F1": 7.1975e-4,  # N/Pa
    "K0": 1.5010e4,  # N/m
    "K1": -5.703e-2,  # N/(m*Pa)
    "B0": 52.08,  # N*s/m
    "B1": -1.245e-4,  # N*s/(m*Pa)
}

# The seed's printed C1 / C2 columns, as strings so that the printed precision is known.
PRINTED_C1 = {
    "F0": "-0.9302e2",
    "F1": "647.78e-6",
    "K0": "1.351e4",
    "K1": "-5.133e-2",
    "B0": "46.87",
    "B1": "-112.1e-6",
}
PRINTED_C2 = {
    "F0": "-1.137e2",
    "F1": "791.73e-6",
    "K0": "1.651e4",
    "K1": "-6.2733e-2",
    "B0": "57.29",
    "B1": "-137.0e-6",
}


def _half_unit_of_last_digit(printed: str) -> float:
    """Half a unit of the last printed digit: the rounding error a printed value can carry."""
    return 0.5 * 10.0 ** Decimal(printed).as_tuple().exponent


# -- Table 1 --------------------------------------------------------------------------------


def test_table1_c_in_si():
    assert TABLE1_C == SI_TABLE1_C
    mp = MuscleParams()
    assert mp.coefficients() == SI_TABLE1_C
    assert mp.mass_kg == 0.829 == MASS_KG
    assert mp.gravity_m_per_s2 == 9.81 == GRAVITY_M_PER_S2
    assert mp.weight_n == pytest.approx(0.829 * 9.81, rel=1e-15)
    assert muscle_set("C") == mp
    # Default: one damping set for inflation and deflation (the seed lists one).
    assert mp.symmetric_damping
    assert (mp.deflation_B0, mp.deflation_B1) == (mp.B0, mp.B1)


@pytest.mark.parametrize(("name", "printed", "scale"), [("C1", PRINTED_C1, 0.9), ("C2", PRINTED_C2, 1.1)])
def test_c1_c2_match_printed_table1(name, printed, scale):
    mp = muscle_set(name)
    for coef in COEFFICIENT_NAMES:
        value = getattr(mp, coef)
        assert value == pytest.approx(scale * SI_TABLE1_C[coef], rel=1e-14), coef
        ref = float(printed[coef])
        tol = _half_unit_of_last_digit(printed[coef])
        # The printed value is our value rounded to the printed digits (a few are exact halves).
        assert abs(value - ref) <= tol * (1 + 1e-9), (coef, value, printed[coef])
    assert mp.mass_kg == MASS_KG and mp.gravity_m_per_s2 == GRAVITY_M_PER_S2


def test_printed_tolerance_is_tight_enough_to_tell_sets_apart():
    # Guard for the test above: the tolerance derived from the digits must reject a wrong scale.
    for coef in COEFFICIENT_NAMES:
        tol = _half_unit_of_last_digit(PRINTED_C1[coef])
        assert abs(0.91 * SI_TABLE1_C[coef] - float(PRINTED_C1[coef])) > tol, coef


def test_unknown_set_raises():
    with pytest.raises(ValueError, match="`name`"):
        muscle_set("C3")


# -- holding pressures (docs/design.md, "The plant") --------------------------------------------


@pytest.mark.parametrize(("x_m", "p_kpa", "tol_kpa"), [(0.0, 154.9, 0.05), (0.015, 213.7, 0.05), (0.030, 231.0, 0.5)])
def test_holding_pressure(x_m, p_kpa, tol_kpa):
    mp = MuscleParams()
    p = mp.holding_pressure_pa(x_m)
    assert abs(p / 1e3 - p_kpa) <= tol_kpa
    # Independent check: at that pressure the static muscle force carries the weight.
    f = force_law.muscle_force(mp, p, x_m, 0.0)
    assert f == pytest.approx(mp.weight_n, abs=1e-9)


def test_holding_pressure_undefined_raises():
    # F1 - K1*x <= 0 for x <= F1/K1 = -12.6 mm: no pressure can hold the mass there.
    with pytest.raises(ValueError, match="`x_m`"):
        MuscleParams().holding_pressure_pa(-0.02)
    with pytest.raises(ValueError, match="`x_m`"):
        MuscleParams().holding_pressure_pa(math.nan)


# -- scaling ---------------------------------------------------------------------------------


@pytest.mark.parametrize("coef", COEFFICIENT_NAMES)
def test_per_coefficient_scaling(coef):
    base = MuscleParams()
    s = base.scaled(**{coef: 1.07})
    for other in COEFFICIENT_NAMES:
        expected = SI_TABLE1_C[other] * (1.07 if other == coef else 1.0)
        assert getattr(s, other) == pytest.approx(expected, rel=1e-15), other
    assert s.mass_kg == base.mass_kg
    assert base.coefficients() == SI_TABLE1_C  # the original is untouched


@pytest.mark.parametrize(("group", "members"), [("F", ("F0", "F1")), ("K", ("K0", "K1")), ("B", ("B0", "B1"))])
def test_group_scaling(group, members):
    s = MuscleParams().scaled(**{group: 0.85})
    for coef in COEFFICIENT_NAMES:
        expected = SI_TABLE1_C[coef] * (0.85 if coef in members else 1.0)
        assert getattr(s, coef) == pytest.approx(expected, rel=1e-15), coef


def test_group_and_coefficient_scales_multiply():
    s = MuscleParams().scaled(F=1.1, F1=1.1)
    assert s.F0 == pytest.approx(1.1 * SI_TABLE1_C["F0"], rel=1e-15)
    assert s.F1 == pytest.approx(1.21 * SI_TABLE1_C["F1"], rel=1e-15)


def test_scaling_scales_deflation_set():
    mp = MuscleParams(B0d=60.0, B1d=-1.0e-4)
    s = mp.scaled(B=1.1)
    assert s.B0d == pytest.approx(66.0, rel=1e-15)
    assert s.B1d == pytest.approx(-1.1e-4, rel=1e-15)
    assert not s.symmetric_damping
    assert (s.deflation_B0, s.deflation_B1) == (s.B0d, s.B1d)
    # Without an explicit deflation set the copy stays symmetric.
    assert MuscleParams().scaled(B=1.1).symmetric_damping


def test_scaling_validation():
    with pytest.raises(ValueError, match="`Q0`"):
        MuscleParams().scaled(Q0=1.0)
    with pytest.raises(ValueError, match="scale K0"):
        MuscleParams().scaled(K0=0.0)
    with pytest.raises(ValueError, match="scale B"):
        MuscleParams().scaled(B=11.0)
    with pytest.raises(ValueError, match="scale F1"):
        MuscleParams().scaled(F1=math.nan)


# -- corners -----------------------------------------------------------------------------------


def test_64_distinct_corners():
    corners = corner_params()
    assert len(corners) == 64
    labels = [label for label, _ in corners]
    assert len(set(labels)) == 64
    values = {tuple(p.coefficients().values()) for _, p in corners}
    assert len(values) == 64
    sign_patterns = set()
    for label, p in corners:
        tokens = label.split()
        assert [t[:2] for t in tokens] == list(COEFFICIENT_NAMES)
        signs = []
        for tok in tokens:
            coef, sign = tok[:2], tok[2]
            factor = 1.1 if sign == "+" else 0.9
            assert getattr(p, coef) == pytest.approx(factor * SI_TABLE1_C[coef], rel=1e-14), label
            signs.append(sign)
        sign_patterns.add(tuple(signs))
    assert len(sign_patterns) == 64
    # The uniform corners are the seed's C1 and C2.
    by_label = dict(corners)
    c1 = by_label["F0- F1- K0- K1- B0- B1-"].coefficients()
    c2 = by_label["F0+ F1+ K0+ K1+ B0+ B1+"].coefficients()
    for coef in COEFFICIENT_NAMES:
        assert c1[coef] == pytest.approx(getattr(muscle_set("C1"), coef), rel=1e-15)
        assert c2[coef] == pytest.approx(getattr(muscle_set("C2"), coef), rel=1e-15)


def test_corners_custom_spread_and_validation():
    corners = corner_params(MuscleParams(), spread=0.2)
    assert {round(p.K0 / SI_TABLE1_C["K0"], 12) for _, p in corners} == {0.8, 1.2}
    for bad in (0.0, 1.0, -0.1, math.nan):
        with pytest.raises(ValueError, match="`spread`"):
            corner_params(spread=bad)


# -- validation ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"F0": math.nan}, "F0"),
        ({"K1": math.inf}, "K1"),
        ({"B1": -math.inf}, "B1"),
        ({"F1": math.nan}, "F1"),
        ({"F1": 0.0}, "F1"),
        ({"F1": -7e-4}, "F1"),
        ({"K0": 0.0}, "K0"),
        ({"B0": -1.0}, "B0"),
        ({"B0d": 0.0}, "B0d"),
        ({"B1d": math.nan}, "B1d"),
        ({"mass_kg": -0.829}, "mass_kg"),
        ({"mass_kg": 0.0}, "mass_kg"),
        ({"mass_kg": math.inf}, "mass_kg"),
        ({"gravity_m_per_s2": -9.81}, "gravity_m_per_s2"),
        ({"F0": "abc"}, "F0"),
    ],
)
def test_muscle_params_validation_names_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=f"Parameter `{name}`"):
        MuscleParams(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"coulomb_friction_n": math.nan}, "coulomb_friction_n"),
        ({"coulomb_friction_n": -1.0}, "coulomb_friction_n"),
        ({"viscous_friction_ns_per_m": math.inf}, "viscous_friction_ns_per_m"),
        ({"pressure_min_pa": -1.0}, "pressure_min_pa"),
        ({"pressure_max_pa": math.nan}, "pressure_max_pa"),
        ({"pressure_min_pa": 3e5, "pressure_max_pa": 2e5}, "pressure_max_pa"),
        ({"pressure_min_pa": 2e5, "pressure_max_pa": 2e5}, "pressure_max_pa"),
        ({"valve_time_constant_s": -0.01}, "valve_time_constant_s"),
        ({"timestep_s": 0.0}, "timestep_s"),
        ({"timestep_s": -1e-3}, "timestep_s"),
        ({"timestep_s": 0.02}, "timestep_s"),
        ({"timestep_s": math.nan}, "timestep_s"),
        ({"integrator": "rk4"}, "integrator"),
        ({"integrator": "Verlet"}, "integrator"),
        ({"tension_only": 1}, "tension_only"),
        ({"muscle": {"F0": -103.36}}, "muscle"),
    ],
)
def test_plant_config_validation_names_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=f"Parameter `{name}`"):
        PlantConfig(**kwargs)


def test_plant_config_defaults_and_replace():
    c = PlantConfig()
    assert c.muscle == MuscleParams()
    assert (c.coulomb_friction_n, c.viscous_friction_ns_per_m) == (2.0, 5.0)
    assert (c.pressure_min_pa, c.pressure_max_pa) == (0.0, 6.0e5)
    assert (c.valve_time_constant_s, c.tension_only) == (0.0, False)
    assert (c.timestep_s, c.integrator) == (1.0e-3, "RK4")
    c2 = c.replace(coulomb_friction_n=3.0)
    assert c2.coulomb_friction_n == 3.0 and c.coulomb_friction_n == 2.0
    with pytest.raises(ValueError, match="`timestep_s`"):
        c.replace(timestep_s=0.5)
    # Bounds are inclusive where documented: 10 ms is the largest allowed step.
    assert PlantConfig(timestep_s=0.01).timestep_s == 0.01


def test_inputs_converted_to_float():
    mp = MuscleParams(F0=-103, K0=15010)
    assert type(mp.F0) is float and type(mp.K0) is float
    c = PlantConfig(pressure_max_pa=500000)
    assert type(c.pressure_max_pa) is float


def test_dataclasses_are_frozen():
    mp = MuscleParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        mp.F1 = 1.0  # type: ignore[misc]
    c = PlantConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.timestep_s = 0.002  # type: ignore[misc]
    assert mp.F1 == SI_TABLE1_C["F1"] and c.timestep_s == 1e-3
    # Hashable, so parameter sets can key caches and dicts.
    assert len({MuscleParams(), MuscleParams(), muscle_set("C1")}) == 2


def test_checks_raise_a_parameter_error_that_names_the_parameter_and_pickles():
    import pickle

    from pm_mujoco.core.errors import ParameterError
    from pm_mujoco.core.params import check_finite, check_range

    with pytest.raises(ParameterError) as info:
        check_range("control_rate_hz", -1.0, 0.0, 1.0e4, low_open=True, unit="Hz")
    exc = info.value
    assert isinstance(exc, ValueError)
    assert (exc.name, exc.detail) == ("control_rate_hz", "must be in (0, 10000] Hz, got -1.0")
    assert str(exc) == "Parameter `control_rate_hz`: must be in (0, 10000] Hz, got -1.0"
    again = pickle.loads(pickle.dumps(exc))
    assert (type(again), again.name, str(again)) == (ParameterError, exc.name, str(exc))
    with pytest.raises(ParameterError, match="must be finite") as info:
        check_finite("K", float("nan"))
    assert info.value.name == "K"


def test_the_cli_names_a_parameter_by_its_flag_from_one_table():
    from pm_mujoco.cli.common import PARAMETER_FLAGS, flag_message
    from pm_mujoco.core.errors import ParameterError

    assert PARAMETER_FLAGS["control_rate_hz"] == "--rate"
    assert flag_message(ParameterError("control_rate_hz", "must be > 0 Hz")) == "--rate: must be > 0 Hz"
    assert flag_message(ParameterError("band_m[1]", "must be > 0 m")) == "--band[1]: must be > 0 m"
    assert flag_message(ParameterError("Kp", "bad"), {"Kp": "--gain Kp"}) == "--gain Kp: bad"
    assert flag_message(ParameterError("spread_x", "bad")) == "Parameter `spread_x`: bad"
    assert flag_message(ValueError("plain")) == "plain"
