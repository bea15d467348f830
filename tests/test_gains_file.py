"""Gains files (pm_mujoco.design.gains_file): what rollout, sweep and compare make of them, and what they refuse."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pm_mujoco.cli import main


# -- gains files -----------------------------------------------------------------------------------------
def _gains_file(path: Path, kind: str, values: dict, changes: dict | None = None) -> Path:
    from pm_mujoco.core.params import muscle_set
    from pm_mujoco.design.gains_file import gains_document, write_gains

    doc = gains_document(kind, values, control_rate_hz=100.0, model_name="C", model=muscle_set("C"))
    doc.update(changes or {})
    write_gains(path, doc)
    return path


def _rollout_json(capsys, *argv: str) -> dict:
    capsys.readouterr()
    assert main(["rollout", "--json", "--duration", "3", *argv]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("controller", ["ndobc", "pid"])
def test_rollout_with_a_gains_file_equals_the_preset(tmp_path, capsys, controller):
    from controllers.presets import NDOBC_PRESETS, PID_GAINS

    preset = NDOBC_PRESETS["100hz"] if controller == "ndobc" else PID_GAINS
    path = _gains_file(tmp_path / "gains.json", controller, preset)
    by_preset = _rollout_json(capsys, "--controller", controller)
    by_file = _rollout_json(capsys, "--controller", controller, "--gains", str(path))
    metrics = ("rms_mm", "max_abs_mm", "final_error_mm", "pressure_min_kpa", "pressure_max_kpa")
    assert [by_file[k] for k in metrics] == [by_preset[k] for k in metrics]  # identical floats
    assert by_file["gains"] == by_preset["gains"] and by_file["gains_file"] == str(path)
    assert by_preset["rms_mm"] > 0
    # A different gain gives a different run: the file is really used.
    changed = dict(preset, **{next(iter(preset)): 1.2 * next(iter(preset.values()))})
    other = _rollout_json(
        capsys, "--controller", controller, "--gains", str(_gains_file(tmp_path / "o.json", controller, changed))
    )
    assert other["rms_mm"] != by_preset["rms_mm"]


BAD_GAINS = [
    ({"gains": {"Kp": 700.0, "K": 110.0, "c1": 10.0}}, "key `gains.c2`: missing"),
    ({"gains": {"Kp": -1.0, "K": 110.0, "c1": 10.0, "c2": 75.0}}, "key `gains.Kp`: must be > 0, got -1.0"),
    ({"gains": {"Kp": 700.0, "K": 110.0, "c1": 10.0, "c2": 75.0, "kd": 1.0}}, "key `gains.kd`: not a ndobc gain"),
    ({"controller": "lqr"}, "key `controller`: must be one of ndobc, pid"),
    ({"control_rate_hz": "fast"}, 'key `control_rate_hz`: must be a finite number, got "fast"'),
    ({"format": "other"}, "key `format`: must be 'pm-mujoco gains'"),
    ({"units": {"Kp": "N/mm"}}, 'key `units.Kp`: must be "N/m", got "N/mm"'),
]


@pytest.mark.parametrize(("changes", "message"), BAD_GAINS)
def test_a_bad_gains_file_exits_2_naming_the_key(tmp_path, capsys, changes, message):
    path = _gains_file(tmp_path / "bad.json", "ndobc", {"Kp": 700.0, "K": 110.0, "c1": 10.0, "c2": 75.0}, changes)
    capsys.readouterr()
    assert main(["rollout", "--duration", "2", "--gains", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--gains {str(path)!r}: {message}" in err, err


def test_gains_files_are_checked_against_their_use(tmp_path, capsys):
    from pm_mujoco.design.gains_file import load_gains

    path = _gains_file(tmp_path / "g.json", "ndobc", {"Kp": 700.0, "K": 110.0, "c1": 10.0, "c2": 75.0})
    for argv, message in (
        (["--controller", "pid"], "holds ndobc gains, not gains for the controller 'pid'"),
        (["--rate", "1000"], "the gains were tuned for 100 Hz, the control rate is 1000 Hz (use --rate 100)"),
    ):
        assert main(["rollout", "--duration", "2", "--gains", str(path), *argv]) == 2
        assert message in capsys.readouterr().err
    (tmp_path / "broken.json").write_text("{")
    assert main(["sweep", "--gains", str(tmp_path / "broken.json"), "--out", str(tmp_path / "s")]) == 2
    assert "--gains" in capsys.readouterr().err
    missing = tmp_path / "missing.json"
    with pytest.raises(ValueError, match="no such file"):
        load_gains(missing)
    # The suite task validates its gains_file keyword when it is built and carries the gains.
    from pm_mujoco.envs import suite

    env = suite.load("sine", task_kwargs={"gains_file": str(path), "time_limit": 0.1})
    assert env.task.controller_gains("ndobc") == {"Kp": 700.0, "K": 110.0, "c1": 10.0, "c2": 75.0}
    assert env.task.controller_gains("pid") is None
    with pytest.raises(ValueError, match="no such file"):
        suite.load("sine", task_kwargs={"gains_file": str(missing)})


def test_sweep_and_compare_with_the_presets_gains_files_equal_the_presets(tmp_path, capsys):
    from controllers.presets import NDOBC_PRESETS, PID_GAINS

    files = [
        str(_gains_file(tmp_path / "ndobc.json", "ndobc", NDOBC_PRESETS["100hz"])),
        str(_gains_file(tmp_path / "pid.json", "pid", PID_GAINS)),
    ]
    sweep = ["sweep", "--controllers", "ndobc,pid", "--references", "step", "--monte-carlo", "2", "--coulomb", "2"]
    sweep += ["--viscous", "5", "--duration", "0.5", "--t-start", "0.2", "--no-plots", "--no-progress"]
    assert main([*sweep, "--out", str(tmp_path / "s0")]) == 0
    assert (
        main([*sweep, "--out", str(tmp_path / "s1"), "--gains", *[x for f in files for x in ("--gains", f)][1:]]) == 0
    )
    assert (tmp_path / "s1" / "runs.csv").read_bytes() == (tmp_path / "s0" / "runs.csv").read_bytes()
    stored = json.loads((tmp_path / "s1" / "summary.json").read_text())["config"]["gains"]
    assert stored == {"ndobc": NDOBC_PRESETS["100hz"], "pid": PID_GAINS}
    compare = ["compare", "--controllers", "ndobc", "pid", "--tasks", "sine", "--plants", "C1", "--duration", "1"]
    compare += ["--no-plot", "--quiet"]
    assert main([*compare, "--out", str(tmp_path / "c0")]) == 0
    assert main([*compare, "--out", str(tmp_path / "c1"), "--gains", *files]) == 0
    assert (tmp_path / "c1" / "compare.csv").read_bytes() == (tmp_path / "c0" / "compare.csv").read_bytes()
    # A file for a controller that is not compared is refused.
    assert main(["compare", "--controllers", "ndobc", "--gains", files[1], "--out", str(tmp_path / "c2")]) == 2
    assert "holds pid gains, and no such controller is compared" in capsys.readouterr().err
