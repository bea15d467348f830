"""Resumable ``pm-mujoco tune`` and ``pm-mujoco reproduce`` (issue 14), and gains files (issue 12, item 4).

Both jobs are interrupted for real: SIGINT sent to a CLI subprocess once it has written a few
chunks. The resumed job must write the same files as an uninterrupted one, byte for byte
(``gains.json`` and ``report.md`` of the tune; every file of reproduce but ``timing.json``,
which holds the wall-clock times and nothing else). The tune runs the PID's procedure with
a budget of 4 Nelder-Mead evaluations (4 radii, 1 cost, 1 verification of 128 rollouts).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import pm_mujoco
from pm_mujoco.cli import main
from pm_mujoco.jobs.checkpoint import read_manifest

STOP_LATENCY_S = 2.0  # the bound: stop within a second or two
TUNE_ARGS = ["tune", "--controller", "pid", "--max-evaluations", "4", "--no-progress"]
TUNE_FILES = ("gains.json", "report.md", "verification.png")


def _chunks(folder: Path) -> list[Path]:
    return sorted((folder / "chunks").glob("*.npz"))


def _interrupt_after(argv: list[str], chunk_dir: Path, n: int, cwd: Path) -> tuple[subprocess.CompletedProcess, float]:
    """Start the CLI with ``argv``, send SIGINT once ``n`` chunks are in ``chunk_dir``; (result, latency [s])."""
    # The subprocess imports the pm_mujoco under test (a source tree or an installed copy).
    root = str(Path(pm_mujoco.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
    proc = subprocess.Popen(
        [sys.executable, "-m", "pm_mujoco.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env=env,
    )
    deadline = time.monotonic() + 120
    while len(_chunks(chunk_dir)) < n:
        if proc.poll() is not None:
            pytest.fail(f"the job ended before {n} chunks were written: {proc.communicate()}")
        if time.monotonic() > deadline:
            pytest.fail(f"fewer than {n} chunks in {chunk_dir} after 120 s")
        time.sleep(0.005)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err), time.monotonic() - t0


# -- tune -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tuned(tmp_path_factory) -> Path:
    """The uninterrupted reference tuning (in this process)."""
    out = tmp_path_factory.mktemp("tune") / "uninterrupted"
    assert main([*TUNE_ARGS, "--out", str(out)]) == 0
    return out


def test_tune_interrupted_by_sigint_then_resumed_equals_the_uninterrupted_run(tuned, tmp_path, capsys):
    out = tmp_path / "tune"
    done, latency = _interrupt_after([*TUNE_ARGS, "--out", str(out)], out, 3, tmp_path)
    assert done.returncode == 130, done.stderr
    assert latency < STOP_LATENCY_S, latency
    kept = len(_chunks(out))
    assert 3 <= kept < len(_chunks(tuned)), (kept, done.stderr)
    assert (
        f"pm-mujoco tune: interrupted by SIGINT: kept {kept} computed steps" in done.stderr
        and f"in {out}; resume with: pm-mujoco tune --out {out} --resume" in done.stderr
    ), done.stderr
    assert "Traceback" not in done.stderr and not (out / "gains.json").exists()
    capsys.readouterr()
    assert main(["tune", "--out", str(out), "--resume", "--no-progress"]) == 0  # settings from the checkpoint
    for name in TUNE_FILES:
        assert (out / name).read_bytes() == (tuned / name).read_bytes(), name
    gains = json.loads((out / "gains.json").read_text())
    assert gains["controller"] == "pid" and gains["model"]["name"] == "C" and gains["control_rate_hz"] == 100.0
    assert set(gains["gains"]) == {"kp", "ki", "kd"} and gains["units"]["kp"] == "Pa/m"
    report = (out / "report.md").read_text()
    assert f"| radius limit used | {gains['radius_limit']:.2f} |" in report
    assert report.count("| F0") == 64  # the verification table: one row per corner
    print(f"tune: stopped {latency:.3f} s after SIGINT, {kept} chunks kept")


def test_tune_resume_refuses_a_different_configuration(tuned, capsys):
    before = [p.stat().st_mtime_ns for p in _chunks(tuned)]
    assert main(["tune", "--out", str(tuned), "--resume", "--max-evaluations", "5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"--resume: the tuning in '{tuned}' was run with --max-evaluations 4, not 5" in err
    assert main(["tune", "--out", str(tuned), "--resume", "--controller", "ndobc"]) == 2
    assert 'was run with --controller "pid", not "ndobc"' in capsys.readouterr().err
    assert [p.stat().st_mtime_ns for p in _chunks(tuned)] == before  # a refusal changes nothing
    assert read_manifest(tuned)["kind"] == "tune"


# -- reproduce --------------------------------------------------------------------------------------------
REPRODUCE_ARGS = ["reproduce", "--duration", "3", "--no-figures", "--no-margins", "--quiet"]


def _outputs(folder: Path) -> dict[str, bytes]:
    """Every output file but the checkpoint and timing.json."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != "timing.json" and "checkpoint" not in p.parts
    }


def test_reproduce_interrupted_by_sigint_then_resumed_equals_the_uninterrupted_run(tmp_path, capsys):
    expected = tmp_path / "uninterrupted"
    assert main([*REPRODUCE_ARGS, "--out", str(expected)]) == 0
    n = len(_chunks(expected / "checkpoint"))
    assert n == 12  # one chunk per group of scenarios (controller, preset, rate): 4 ideal, 4 rig, 4 paper
    out = tmp_path / "reproduce"
    done, latency = _interrupt_after([*REPRODUCE_ARGS, "--out", str(out)], out / "checkpoint", 2, tmp_path)
    assert done.returncode == 130 and latency < STOP_LATENCY_S, (latency, done.stderr)
    kept = len(_chunks(out / "checkpoint"))
    assert 2 <= kept < n
    assert (
        f"pm-mujoco reproduce: interrupted by SIGINT: kept {kept} of {n} chunks in {out / 'checkpoint'}; "
        f"resume with: pm-mujoco reproduce --out {out} --resume"
    ) in done.stderr
    capsys.readouterr()
    assert main(["reproduce", "--out", str(out), "--resume", "--no-figures", "--no-margins", "--quiet"]) == 0
    files = _outputs(out)
    assert set(files) == {"REPORT.md", "metrics.md", "metrics.csv", "metrics.json"}
    assert files == _outputs(expected)
    timing = json.loads((out / "timing.json").read_text())
    assert len(timing["groups"]) == n and timing["total"] > 0
    assert main(["reproduce", "--out", str(out), "--resume", "--duration", "4", "--no-figures", "--no-margins"]) == 2
    assert f"--resume: the reproduce job in '{out / 'checkpoint'}' was run with --duration 3.0, not 4.0" in (
        capsys.readouterr().err
    )
    print(f"reproduce: stopped {latency:.3f} s after SIGINT, {kept} of {n} chunks kept")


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
