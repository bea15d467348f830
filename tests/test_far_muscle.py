"""A muscle far from set C, tuned by ``pm-mujoco tune`` (issue "Your own muscle", closing the loop).

``tests/fixtures/far_muscle.json`` is set C with every coefficient 20 % off (F0, K0, B0 x1.2;
F1, K1, B1 x0.8): its holding pressure at 15 mm is 319 kPa instead of 214 kPa.
``tests/fixtures/far_muscle_ndobc_gains.json`` is what
``pm-mujoco tune --controller ndobc --model tests/fixtures/far_muscle.json`` wrote (62 s on 2 idle
cores, 107 s for the PID below; found under the radius limit 0.95, worst corner radius 0.9498), and
``tests/fixtures/far_muscle_pid_gains.json`` what ``pm-mujoco tune --controller pid`` wrote for
the same model (the PID around the model's feedforward, searched from ``PID_SEARCH_START`` x 1.25).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from pm_mujoco.cli import main
from pm_mujoco.cli.common import muscle_spec
from pm_mujoco.core.muscle_files import resolve_muscle
from pm_mujoco.core.params import muscle_set
from pm_mujoco.jobs.tune import PID_SEARCH_START, TUNING_SETUPS, input_gain_ratio

FIXTURES = Path(__file__).parent / "fixtures"
MUSCLE = FIXTURES / "far_muscle.json"
NDOBC_GAINS = FIXTURES / "far_muscle_ndobc_gains.json"
PID_GAINS_FILE = FIXTURES / "far_muscle_pid_gains.json"


def test_tune_takes_a_muscle_file_as_its_model():
    spec = muscle_spec(str(MUSCLE), "--model")
    assert spec.label == "far" and spec.muscle == resolve_muscle(str(MUSCLE)).muscle
    with pytest.raises(ValueError, match=r"--model: .*no such file"):
        muscle_spec("no/such/muscle.json", "--model")


def test_the_tuned_gains_file_is_the_tunes_on_this_muscle():
    doc = json.loads(NDOBC_GAINS.read_text())
    assert doc["controller"] == "ndobc" and doc["model"]["name"] == "far"
    assert doc["model"]["muscle"]["F1"] == json.loads(MUSCLE.read_text())["F1"]
    assert doc["tuning"]["procedure"].startswith("pm_mujoco.design.tuning") and doc["radius_limit"] == 0.95


def _sine_on_far_muscle(kind: str, gains: Path, capsys) -> dict:
    argv = ["rollout", "--controller", kind, "--plant", str(MUSCLE), "--model", str(MUSCLE)]
    code = main([*argv, "--gains", str(gains), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and not out["diverged"]
    return out


def test_ndobc_tuned_for_the_far_muscle_tracks_the_sine_on_it(capsys):
    out = _sine_on_far_muscle("ndobc", NDOBC_GAINS, capsys)
    assert out["rms_mm"] <= 0.03, out["rms_mm"]  # the target
    assert out["rms_mm"] == pytest.approx(0.0169, abs=5e-4)  # docs/tuning.md's 0.017 mm


def test_pid_tuned_for_the_far_muscle_tracks_the_sine_on_it(capsys):
    doc = json.loads(PID_GAINS_FILE.read_text())
    assert doc["controller"] == "pid" and doc["model"]["name"] == "far"
    # the documented start: PID_SEARCH_START x (set C's dF/dP over the far muscle's) = x 1/0.8
    assert doc["tuning"]["start"] == pytest.approx({k: v / 0.8 for k, v in PID_SEARCH_START.items()}, rel=1e-12)
    out = _sine_on_far_muscle("pid", PID_GAINS_FILE, capsys)
    assert out["rms_mm"] <= 0.10, out["rms_mm"]  # the target
    assert out["rms_mm"] == pytest.approx(0.0385, abs=5e-4)  # docs/tuning.md's 0.038 mm


def test_the_fair_pid_search_starts_from_its_documented_start_scaled_by_the_input_gain():
    setup = TUNING_SETUPS["pid"]
    assert setup.start_for(muscle_set("C")) == PID_SEARCH_START  # set C: the ratio is 1 exactly
    far = resolve_muscle(str(MUSCLE)).muscle
    # F1 and K1 are set C's x0.8, so dF/dP = F1 - K1*x is x0.8 at every x: the ratio is 1/0.8
    assert input_gain_ratio(far) == pytest.approx(1.25, rel=1e-12)
    c = muscle_set("C")
    # C1 scales F1 and K1 by 0.9, so the ratio is 1/0.9 (an independent check of the average)
    assert input_gain_ratio(c.scaled(F1=0.9, K1=0.9)) == pytest.approx(1 / 0.9, rel=1e-12)
    assert TUNING_SETUPS["pid-plain"].start_for(far) == TUNING_SETUPS["pid-plain"].start  # not scaled
    with pytest.raises(ValueError, match=r"Parameter `model`: .*F1 - K1\*x must be > 0 N/Pa"):
        input_gain_ratio(dataclasses.replace(c, K1=0.05))  # F1 - K1*x < 0 beyond 14 mm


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
