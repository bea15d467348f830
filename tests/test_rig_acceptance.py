"""Acceptance of the rig presets (issue "A real rig"): no safety stop, accuracy, transient, CLI.

The rig presets run behind the estimator on :data:`pm_mujoco.core.rig_profile.RIG` (position only, 10 um
encoder, 5 um noise, one-sample delay, 10 ms valve lag, equilibrium start).
"""

from __future__ import annotations

import json

import pytest

from controllers import make_controller
from pm_mujoco import PlantConfig, muscle_set
from pm_mujoco.cli import main
from pm_mujoco.core.params import corner_params
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.core.rig_profile import IDEAL, RIG
from pm_mujoco.sim.batch import run_closed_loop_batch

SETS = ("C", "C1", "C2")
CORNERS = [params for _label, params in corner_params()]


def _corners(kind: str, rig, coulomb_n: float, friction: bool = False):
    """Every corner on the sine and on the step, 10 s, one batch (``friction``: in the controller's model)."""
    plants = [PlantConfig(muscle=p, coulomb_friction_n=coulomb_n) for p in CORNERS] * 2
    refs = [Sine()] * len(CORNERS) + [Step()] * len(CORNERS)
    controller = make_controller(kind, preset="rig", friction=friction)
    return run_closed_loop_batch(controller, refs, plants, rig=rig)


# the rig NDOBC with friction in the model: tests/test_rig_design.py's verification of its designed gains
@pytest.mark.parametrize(("kind", "friction"), [("ndobc", False), ("pid", False), ("pid", True)])
def test_no_safety_stop_on_any_corner_for_step_and_sine(kind, friction):
    result = _corners(kind, RIG, 2.0, friction)
    assert not result.diverged.any(), [m for m in result.divergence if m]


@pytest.mark.parametrize("friction", [False, True], ids=["no-friction-model", "friction-model"])
@pytest.mark.parametrize("kind", ["ndobc", "pid"])
def test_no_safety_stop_with_a_15_ms_valve_lag_and_4_n_coulomb(kind, friction):
    """The controllers keep their 10 ms design; the plant's valve is slower and the friction doubled.
    Also with friction in the controller's model (the rig NDOBC then runs its designed gains; with the
    rig's own 10 ms and 2 N their 64 corners are tests/test_rig_design.py's verification). Measured
    worst sine RMS with the friction model: NDOBC 0.78 mm, the PID 4.3 mm."""
    result = _corners(kind, RIG.replace(valve_time_constant_s=0.015), 4.0, friction)
    assert not result.diverged.any(), [m for m in result.divergence if m]


@pytest.fixture(scope="module")
def seed_sets():
    configs = [PlantConfig(muscle=muscle_set(n)) for n in SETS]
    out = {}
    for kind in ("ndobc", "pid"):
        for ref in (Sine(), Step()):
            out[kind, ref.name] = run_closed_loop_batch(make_controller(kind, preset="rig"), ref, configs, rig=RIG)
    return out


def test_rig_ndobc_sine_accuracy_and_against_the_rig_pid(seed_sets):
    ndobc = [seed_sets["ndobc", "sine"].metrics(i).rms_mm for i in range(3)]
    pid = [seed_sets["pid", "sine"].metrics(i).rms_mm for i in range(3)]
    assert max(ndobc) <= 0.15, ndobc  # the floor on C, C1, C2
    ratios = [p / n for p, n in zip(pid, ndobc, strict=True)]
    assert min(ratios) > 1.3, ratios  # NDOBC beats the PID on the sine on every set


@pytest.mark.parametrize("kind", ["ndobc", "pid"])
def test_step_overshoot_at_most_20_percent_without_bang_bang(seed_sets, kind):
    for ref in ("step", "sine"):
        for i in range(3):
            start = seed_sets[kind, ref].transient(i)
            assert not start.bang_bang and start.time_at_limit_s == 0.0, (kind, ref, SETS[i], start)
            if ref == "step":
                assert start.overshoot_percent <= 20.0, (kind, SETS[i], start)


def _rollout_json(capsys, *argv):
    code = main(["rollout", "--duration", "2", "--json", *argv])
    out = capsys.readouterr().out
    return code, json.loads(out)


def test_cli_rig_rollouts(capsys):
    code, ndobc = _rollout_json(capsys, "--controller", "ndobc", "--rig", "--plant", "C1", "--reference", "sine")
    assert code == 0 and not ndobc["diverged"] and ndobc["preset"] == "rig"
    assert ndobc["rig"] == RIG.as_dict() and ndobc["transient"]["bang_bang"] is False
    code, pid = _rollout_json(capsys, "--controller", "pid", "--rig")
    assert code == 0 and pid["controller_name"] == "PID (rig)"


@pytest.mark.parametrize(
    ("flag", "value", "field", "expected"),
    [
        ("--noise", "2e-6", "position_noise_std_m", 2e-6),
        ("--encoder", "5e-6", "encoder_resolution_m", 5e-6),
        ("--delay", "2", "delay_samples", 2),
        ("--valve-lag", "0.012", "valve_time_constant_s", 0.012),
        ("--sensor-seed", "7", "sensor_seed", 7),
    ],
)
def test_every_knob_works_alone_and_over_the_rig(capsys, flag, value, field, expected):
    code, alone = _rollout_json(capsys, "--controller", "pid", flag, value)
    assert code in (0, 1) and alone["rig"][field] == expected  # alone: the ideal loop with that change
    assert alone["rig"]["equilibrium_start"] is False
    code, over = _rollout_json(capsys, "--controller", "pid", "--rig", flag, value)
    assert code == 0 and over["rig"] == {**RIG.as_dict(), field: expected}, over["divergence"]
    assert over["rig"] != alone["rig"] and IDEAL.as_dict()[field] != expected


def test_adrc_on_the_rig_hits_the_safety_stop():
    """docs/results.md: ADRC's ideal-loop bandwidths are not a rig design (its rig preset is ADRC_RIG_GAINS)."""
    configs = [PlantConfig(muscle=muscle_set(n)) for n in SETS]
    result = run_closed_loop_batch(make_controller("adrc", preset="100hz"), Sine(), configs, rig=RIG)
    assert result.diverged.all(), result.divergence
    assert all(": end stop: " in m for m in result.divergence)


def test_sweep_and_compare_take_the_rig(tmp_path, capsys):
    """``sweep --rig`` and ``compare --rig``: the rig presets on the rig profile, recorded in the outputs."""
    out = tmp_path / "sweep"
    argv = ["sweep", "--controllers", "pid", "--references", "sine", "--monte-carlo", "0", "--coulomb", "2"]
    argv += ["--viscous", "5", "--duration", "2", "--rig", "--out", str(out), "--no-plots"]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["preset"] == "rig" and summary["config"]["rig"] == RIG.as_dict()
    capsys.readouterr()
    cmp_out = tmp_path / "compare"
    argv = ["compare", "--controllers", "ndobc", "--tasks", "sine", "--plants", "C1", "--duration", "2", "--rig"]
    assert main([*argv, "--out", str(cmp_out), "--no-plot", "--quiet"]) == 0
    table = capsys.readouterr().out
    assert "NDOBC" in table and "ok" in table
