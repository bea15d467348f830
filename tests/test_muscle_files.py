"""Muscle files (pm_mujoco.core.muscle_files) and --plant/--model FILE.json on the command line."""

from __future__ import annotations

import json

import pytest

from pm_mujoco.cli import main
from pm_mujoco.core.muscle_files import load_muscle, resolve_muscle, save_muscle
from pm_mujoco.core.params import COEFFICIENT_NAMES, muscle_set


def _write(path, data):
    path.write_text(json.dumps(data))
    return path


def test_round_trip_is_bit_exact(tmp_path):
    muscle = muscle_set("C").scaled(F0=1.0123456789, K1=0.87654321, B1=1.2)
    path = save_muscle(tmp_path / "m.json", muscle, coulomb_n=1.5, viscous_ns_per_m=3.25)
    spec = load_muscle(path)
    assert spec.muscle == muscle and spec.coulomb_n == 1.5 and spec.viscous_ns_per_m == 3.25
    config = spec.plant_config()
    assert config.coulomb_friction_n == 1.5 and config.viscous_friction_ns_per_m == 3.25
    assert spec.plant_config(coulomb_n=0.0).coulomb_friction_n == 0.0  # an explicit value wins


def test_optional_keys_and_defaults(tmp_path):
    base = muscle_set("C").coefficients()
    spec = load_muscle(_write(tmp_path / "a.json", base))
    assert spec.muscle == muscle_set("C") and spec.coulomb_n is None
    assert spec.plant_config().coulomb_friction_n == 2.0  # PlantConfig's default
    spec = load_muscle(_write(tmp_path / "b.json", {**base, "B0d": 60.0, "mass_kg": 1.5, "name": "mine"}))
    assert spec.muscle.B0d == 60.0 and spec.muscle.mass_kg == 1.5 and spec.label == "mine"


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"K2": 1.0}, "unknown key `K2`"),
        ({"F1": -1e-4}, "key `F1`: must be in (0, inf]"),
        ({"K0": "stiff"}, "key `K0` must be a number, got 'stiff'"),
        ({"B1": True}, "key `B1` must be a number, got True"),
        ({"coulomb_n": 101.0}, "key `coulomb_n`: must be in [0, 100] N"),
        ({"viscous_ns_per_m": -1.0}, "key `viscous_ns_per_m`: must be in [0, 1000] N*s/m"),
        ({"mass_kg": 0.0}, "key `mass_kg`: must be in (0, 100] kg"),
        ({"name": 3}, "key `name` must be a string"),
    ],
)
def test_bad_values_name_the_key(tmp_path, change, needle):
    path = _write(tmp_path / "m.json", {**muscle_set("C").coefficients(), **change})
    with pytest.raises(ValueError, match=r"m\.json") as info:
        load_muscle(path)
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_missing_key_bad_json_and_no_file(tmp_path):
    data = muscle_set("C").coefficients()
    del data["B1"]
    with pytest.raises(ValueError, match="missing key `B1`"):
        load_muscle(_write(tmp_path / "m.json", data))
    (tmp_path / "bad.json").write_text("{F0: 1")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_muscle(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="no such file"):
        resolve_muscle(str(tmp_path / "none.json"))
    assert resolve_muscle("C2").muscle == muscle_set("C2")


def test_rollout_plant_and_model_files(tmp_path, capsys):
    """--plant FILE simulates it (with its friction), --model FILE is the controller's model."""
    c2 = save_muscle(tmp_path / "c2.json", muscle_set("C2"), coulomb_n=0.0, viscous_ns_per_m=0.0)
    base = ["rollout", "--duration", "2", "--json"]

    def run(*argv):
        assert main([*base, *argv]) == 0
        return json.loads(capsys.readouterr().out)

    by_name = run("--plant", "C2", "--coulomb", "0", "--viscous", "0")
    by_file = run("--plant", str(c2))
    assert by_file["rms_mm"] == by_name["rms_mm"]  # the same plant, the file's friction used
    assert by_file["coulomb_n"] == 0.0 and by_file["plant"] == str(c2)
    model_file = run("--plant", "C2", "--coulomb", "0", "--viscous", "0", "--model", str(c2))
    model_name = run("--plant", "C2", "--coulomb", "0", "--viscous", "0", "--model", "C2")
    assert model_file["rms_mm"] == model_name["rms_mm"] != by_name["rms_mm"]
    assert model_file["controller_model"] == str(c2)


def test_cli_bad_muscle_file_is_one_line_exit_2(tmp_path, capsys):
    data = {k: v for k, v in muscle_set("C").coefficients().items() if k != "K0"}
    path = _write(tmp_path / "m.json", data)
    for argv in (["rollout", "--plant", str(path)], ["rollout", "--model", str(path)]):
        with pytest.raises(SystemExit) as info:
            main(argv)
        err = capsys.readouterr().err
        assert info.value.code == 2 and err.count("\n") == 1 and "missing key `K0`" in err


def test_suite_task_takes_a_muscle_file(tmp_path):
    from pm_mujoco.envs.suite.pneumatic_muscle import make_plant_config

    path = save_muscle(tmp_path / "m.json", muscle_set("C1"), coulomb_n=1.0)
    config = make_plant_config(str(path))
    assert config.muscle == muscle_set("C1") and config.coulomb_friction_n == 1.0
    assert set(COEFFICIENT_NAMES) <= set(json.loads(path.read_text()))
