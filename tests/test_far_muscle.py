"""A muscle far from set C, tuned by ``pm-mujoco tune`` (issue "Your own muscle", closing the loop).

``tests/fixtures/far_muscle.json`` is set C with every coefficient 20 % off (F0, K0, B0 x1.2;
F1, K1, B1 x0.8): its holding pressure at 15 mm is 319 kPa instead of 214 kPa.
``tests/fixtures/far_muscle_ndobc_gains.json`` is what
``pm-mujoco tune --controller ndobc --model tests/fixtures/far_muscle.json`` wrote (152 s on 2
cores; found under the radius limit 0.95, worst corner radius 0.9498).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pm_mujoco.cli import main
from pm_mujoco.commands.tune import model_from_arg
from pm_mujoco.muscle_files import resolve_muscle

FIXTURES = Path(__file__).parent / "fixtures"
MUSCLE = FIXTURES / "far_muscle.json"
NDOBC_GAINS = FIXTURES / "far_muscle_ndobc_gains.json"


def test_tune_takes_a_muscle_file_as_its_model():
    name, muscle = model_from_arg(str(MUSCLE))
    assert name == "far" and muscle == resolve_muscle(str(MUSCLE)).muscle
    with pytest.raises(ValueError, match=r"--model: .*no such file"):
        model_from_arg("no/such/muscle.json")


def test_the_tuned_gains_file_is_the_tunes_on_this_muscle():
    doc = json.loads(NDOBC_GAINS.read_text())
    assert doc["controller"] == "ndobc" and doc["model"]["name"] == "far"
    assert doc["model"]["muscle"]["F1"] == json.loads(MUSCLE.read_text())["F1"]
    assert doc["tuning"]["procedure"].startswith("pm_mujoco.tuning") and doc["radius_limit"] == 0.95


def test_ndobc_tuned_for_the_far_muscle_tracks_the_sine_on_it(capsys):
    code = main(
        [
            "rollout",
            "--controller",
            "ndobc",
            "--plant",
            str(MUSCLE),
            "--model",
            str(MUSCLE),
            "--gains",
            str(NDOBC_GAINS),
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and not out["diverged"]
    assert out["rms_mm"] <= 0.03, out["rms_mm"]  # the target; measured 0.0169 mm


def test_sweep_about_the_far_muscle_with_its_tuned_gains(tmp_path, capsys):
    """``sweep --plant FILE --model FILE --gains FILE``: the 64 corners about the far muscle."""
    out = tmp_path / "sweep"
    argv = ["sweep", "--controllers", "ndobc", "--references", "sine", "--monte-carlo", "0", "--coulomb", "2"]
    argv += ["--viscous", "5", "--duration", "3", "--plant", str(MUSCLE), "--model", str(MUSCLE)]
    assert main([*argv, "--gains", str(NDOBC_GAINS), "--out", str(out), "--no-plots"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    far = resolve_muscle(str(MUSCLE)).muscle
    assert summary["config"]["model"]["F1"] == far.F1 == summary["config"]["plant_muscle"]["F1"]
    (row,) = summary["summary"]
    assert row["n_runs"] == 65 and row["n_failed"] == 0  # 64 corners about the far muscle + 1 friction case
    assert row["rms_worst_mm"] < 0.1  # the tune's verification: worst corner 0.060 mm over 10 s
