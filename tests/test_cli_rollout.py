"""Tests of ``pm-mujoco rollout`` (pm_mujoco.cli.rollout).

Runs are short (1.5-2 s at 100 Hz) and call ``main(argv)`` in-process, except a few that go
through ``python -m pm_mujoco.cli`` to check the real exit codes and streams.
"""

from __future__ import annotations

import json
import math
import re
import struct
import subprocess
import sys

import matplotlib.image
import pytest

from controllers.presets import NDOBC_PRESETS, PID_GAINS, make_controller
from pm_mujoco.cli import main
from pm_mujoco.core.metrics import TrackingMetrics
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import make_reference
from pm_mujoco.sim.rollout import run_closed_loop

SHORT = ("--duration", "2")
METRICS = tuple(TrackingMetrics.__dataclass_fields__)
DIVERGED_LINE = re.compile(r"^pm-mujoco rollout: diverged at t=\d+\.\d{3} s: \S.*$")


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    """``main(["rollout", *argv])`` -> (exit code, stdout, stderr); argparse exits are caught."""
    try:
        code = main(["rollout", *argv])
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _json(capsys, *argv: str) -> tuple[int, dict, str]:
    code, out, err = _run(capsys, *argv, "--json")
    assert out.count("\n") == 1, out  # exactly one JSON object on one line
    return code, json.loads(out), err


# -- JSON output ------------------------------------------------------------------------
def test_json_fields_and_types(capsys):
    code, res, err = _json(capsys, *SHORT)
    assert code == 0
    assert err == ""
    for name in ("rms_mm", "max_abs_mm", "final_error_mm"):
        assert isinstance(res[name], float) and math.isfinite(res[name])
    assert res["rms_mm"] >= 0.0 and res["max_abs_mm"] >= res["rms_mm"]
    assert set(METRICS) <= set(res)
    assert res["overshoot_percent"] is None and res["settling_time_s"] is None  # a sine, not a step
    assert res["t_start_s"] == 1.0
    assert res["diverged"] is False
    assert res["divergence"] is None and res["divergence_time_s"] is None
    assert res["controller"] == "ndobc" and res["preset"] == "100hz"
    assert res["gains"] == NDOBC_PRESETS["100hz"]
    assert res["plant"] == "C" and res["reference"] == "sine"
    assert res["rate_hz"] == 100.0 and res["duration_s"] == 2.0
    assert res["backend"] == "native"
    assert res["coulomb_n"] == 2.0 and res["viscous_ns_per_m"] == 5.0
    assert res["samples"] == 201
    assert res["out"] is None


def test_json_rms_equals_run_closed_loop(capsys):
    code, res, _ = _json(capsys, *SHORT, "--plant", "C1", "--coulomb", "1.5", "--viscous", "3", "--reference", "chirp")
    assert code == 0
    config = PlantConfig(muscle=muscle_set("C1"), coulomb_friction_n=1.5, viscous_friction_ns_per_m=3.0)
    controller = make_controller("ndobc", preset="100hz", control_rate_hz=100.0, model=muscle_set("C"))
    traj = run_closed_loop(controller, make_reference("chirp"), config, control_rate_hz=100.0, duration_s=2.0)
    m = traj.metrics(t_start_s=1.0)
    assert res["rms_mm"] == pytest.approx(m.rms_mm, rel=1e-12)
    assert res["max_abs_mm"] == pytest.approx(m.max_abs_mm, rel=1e-12)
    assert res["final_error_mm"] == pytest.approx(m.final_error_mm, rel=1e-12, abs=1e-15)
    assert res["pressure_rate_rms_kpa_per_s"] == pytest.approx(m.pressure_rate_rms_kpa_per_s, rel=1e-12)


def test_t_start_moves_the_window(capsys):
    _, early, _ = _json(capsys, *SHORT, "--t-start", "0.5")
    _, late, _ = _json(capsys, *SHORT)
    assert early["t_start_s"] == 0.5
    assert early["rms_mm"] != late["rms_mm"]


def test_gain_changes_the_result(capsys):
    _, base, _ = _json(capsys, *SHORT)
    _, tuned, _ = _json(capsys, *SHORT, "--gain", "Kp=300", "--gain", "c2=40")
    assert tuned["gains"] == {**NDOBC_PRESETS["100hz"], "Kp": 300.0, "c2": 40.0}
    assert tuned["rms_mm"] != base["rms_mm"]


def test_pid_gain_override(capsys):
    _, base, _ = _json(capsys, *SHORT, "--controller", "pid")
    _, tuned, _ = _json(capsys, *SHORT, "--controller", "pid", "--gain", "kd=2e4")
    assert base["preset"] == "100hz"  # the PIDs have one gain set for the paper and 100hz presets
    assert base["gains"] == PID_GAINS
    assert tuned["gains"]["kd"] == 2.0e4
    assert tuned["rms_mm"] != base["rms_mm"]


@pytest.mark.parametrize(
    ("argv", "controller_name"),
    [
        (("--controller", "ndobc-no-observer", "--reference", "multistep"), "NDOBC without observer (100hz)"),
        (("--controller", "constant", "--reference", "square"), "constant"),
        (("--controller", "ndobc", "--backend", "hook", "--plant", "C2"), "NDOBC (100hz)"),
    ],
)
def test_other_controllers_references_and_backends(capsys, argv, controller_name):
    code, res, _ = _json(capsys, "--duration", "1.5", *argv)
    assert code == 0
    assert res["controller_name"] == controller_name
    assert math.isfinite(res["rms_mm"])


def test_step_reports_overshoot_and_settling(capsys):
    code, res, _ = _json(capsys, *SHORT, "--reference", "step")
    assert code == 0
    assert isinstance(res["overshoot_percent"], float) and res["overshoot_percent"] >= 0.0
    assert isinstance(res["settling_time_s"], float)


def test_human_summary(capsys):
    code, out, err = _run(capsys, *SHORT)
    assert code == 0 and err == ""
    lines = out.strip().splitlines()
    assert 2 <= len(lines) <= 6
    assert "RMS" in out and "mm" in out and "kPa" in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)


# -- divergence --------------------------------------------------------------------------
def test_paper_preset_at_100hz_diverges(capsys):
    code, res, err = _json(capsys, *SHORT, "--preset", "paper")
    assert code == 1
    assert err.count("\n") == 1 and DIVERGED_LINE.match(err.rstrip("\n")), err
    assert res["diverged"] is True
    assert res["divergence"].startswith("diverged at t=")
    assert isinstance(res["divergence_time_s"], float) and 0.0 < res["divergence_time_s"] < 2.0
    for name in ("rms_mm", "max_abs_mm", "final_error_mm"):
        assert res[name] is None
    assert res["samples"] < 201
    assert f"t={res['divergence_time_s']:.3f} s" in err


def test_diverged_run_without_json(capsys):
    code, out, err = _run(capsys, *SHORT, "--preset", "paper")
    assert code == 1
    assert DIVERGED_LINE.match(err.rstrip("\n")) and err.count("\n") == 1
    assert "DIVERGED" in out


# -- bad arguments -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (("--gain", "Kp=abc"), "--gain"),
        (("--gain", "foo=1"), "foo"),
        (("--gain", "Kp"), "NAME=VALUE"),
        (("--gain", "K=nan"), "--gain"),
        (("--gain", "K=-5"), "--gain K"),
        (("--controller", "pid", "--gain", "Kp=1"), "PID"),
        (("--controller", "constant", "--gain", "kp=1"), "constant"),
        (("--rate", "300"), "--rate"),
        (("--rate", "0"), "--rate"),
        (("--rate", "fast"), "--rate"),
        (("--duration", "-1"), "--duration"),
        (("--duration", "0.5"), "--t-start"),
        (("--t-start", "-1"), "--t-start"),
        (("--coulomb", "nan"), "--coulomb"),
        (("--coulomb", "-1"), "--coulomb"),
        (("--viscous", "inf"), "--viscous"),
        (("--plant", "C3"), "--plant"),
        (("--controller", "lqr"), "--controller"),
        (("--reference", "ramp"), "--reference"),
        (("--backend", "gpu"), "--backend"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(capsys, argv, needle):
    code, out, err = _run(capsys, "--duration", "1.5", *argv)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith("pm-mujoco rollout: error: ")
    assert "Traceback" not in err
    assert needle in err


def test_duration_shorter_than_window_says_why(capsys):
    code, _, err = _run(capsys, "--duration", "0.5")
    assert code == 2
    assert "at least 2" in err and "--t-start" in err


def test_unwritable_out_exits_2(capsys, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    code, out, err = _run(capsys, "--duration", "1.5", "--out", str(blocker / "sub"))
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and "--out" in err and "Traceback" not in err


# -- files ---------------------------------------------------------------------------------
def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_out_writes_csv_and_png(capsys, tmp_path):
    out_dir = tmp_path / "new" / "run"  # created, parents included
    code, res, _ = _json(capsys, *SHORT, "--out", str(out_dir))
    assert code == 0
    csv_path, png_path = out_dir / "trajectory.csv", out_dir / "trajectory.png"
    assert res["out"] == {"csv": str(csv_path), "png": str(png_path)}
    rows = csv_path.read_text().strip().splitlines()
    assert rows[0].startswith("t_s,x_m,")
    assert len(rows) - 1 == res["samples"] == 201
    width, height = _png_size(png_path.read_bytes())
    image = matplotlib.image.imread(png_path)
    assert image.shape[:2] == (height, width)
    assert width >= 600 and height >= 500


def test_out_for_a_diverged_run(capsys, tmp_path):
    code, res, _ = _json(capsys, *SHORT, "--preset", "paper", "--out", str(tmp_path))
    assert code == 1
    rows = (tmp_path / "trajectory.csv").read_text().strip().splitlines()
    assert len(rows) - 1 == res["samples"]
    _png_size((tmp_path / "trajectory.png").read_bytes())


# -- the real entry point ------------------------------------------------------------------
def _subprocess(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pm_mujoco.cli", "rollout", *argv],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_module_entry_point_json():
    proc = _subprocess("--duration", "1.5", "--json")
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert res["diverged"] is False and math.isfinite(res["rms_mm"])


def test_module_entry_point_diverged_and_bad_argument():
    proc = _subprocess("--duration", "1.5", "--preset", "paper")
    assert proc.returncode == 1
    assert DIVERGED_LINE.match(proc.stderr.rstrip("\n")) and proc.stderr.count("\n") == 1
    proc = _subprocess("--rate", "300")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


# -- --friction-comp ------------------------------------------------------------------------
def test_friction_comp_is_off_by_default_and_recorded(capsys):
    from pm_mujoco.core.friction import FrictionModel

    code, off, _ = _json(capsys, *SHORT)
    assert code == 0 and off["friction_comp"] is None and off["controller_name"] == "NDOBC (100hz)"
    code, on, _ = _json(capsys, *SHORT, "--friction-comp")
    assert code == 0
    assert on["friction_comp"] == FrictionModel().to_dict()
    assert on["controller_name"] == "NDOBC (100hz) + friction model"
    direct = run_closed_loop(make_controller("ndobc", friction=FrictionModel()), make_reference("sine"), duration_s=2.0)
    assert on["rms_mm"] == direct.metrics().rms_mm
    assert on["rms_mm"] < off["rms_mm"]


def test_friction_comp_takes_the_model_files_friction(capsys, tmp_path):
    from pm_mujoco.core.muscle_files import save_muscle

    path = tmp_path / "muscle.json"
    save_muscle(path, muscle_set("C"), coulomb_n=1.25, viscous_ns_per_m=3.5)
    code, res, _ = _json(capsys, *SHORT, "--friction-comp", "--model", str(path))
    assert code == 0
    assert res["friction_comp"]["coulomb_n"] == 1.25 and res["friction_comp"]["viscous_ns_per_m"] == 3.5


@pytest.mark.parametrize("kind", ["pid-plain", "constant", "adrc"])
def test_friction_comp_refused_for_kinds_without_a_model(capsys, kind):
    code, out, err = _run(capsys, *SHORT, "--controller", kind, "--friction-comp")
    assert code == 2 and out == ""
    assert err.strip().endswith(
        f"--friction-comp: only for ndobc, ndobc-no-observer, pid (controllers with a model "
        f"along the reference), not {kind!r}"
    )


def test_friction_comp_must_match_the_gains_file(capsys, tmp_path):
    from pm_mujoco.core.friction import FrictionModel
    from pm_mujoco.design.gains_file import gains_document, write_gains

    plain = write_gains(
        tmp_path / "plain.json",
        gains_document("ndobc", NDOBC_PRESETS["100hz"], control_rate_hz=100.0, model_name="C", model=muscle_set("C")),
    )
    with_f = write_gains(
        tmp_path / "friction.json",
        gains_document(
            "ndobc",
            NDOBC_PRESETS["100hz"],
            control_rate_hz=100.0,
            model_name="C",
            model=muscle_set("C"),
            friction=FrictionModel(),
        ),
    )
    assert _run(capsys, *SHORT, "--gains", str(plain))[0] == 0
    assert _run(capsys, *SHORT, "--gains", str(with_f), "--friction-comp")[0] == 0
    code, _, err = _run(capsys, *SHORT, "--gains", str(plain), "--friction-comp")
    assert code == 2 and "tuned without friction in the model; drop --friction-comp" in err
    code, _, err = _run(capsys, *SHORT, "--gains", str(with_f))
    assert code == 2 and "tuned with friction in the model; add --friction-comp" in err
