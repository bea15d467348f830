"""``pm-mujoco tune`` (pm_mujoco.jobs.tune): the rig variant, the uncertainty box, the verdict, resume.

The rig tune runs the project's procedure with every step on :data:`pm_mujoco.core.rig_profile.RIG` from the
shipped ``rig`` presets, under the radius limits 1.00, 0.98, 0.96. docs/decisions.md (section 18)
records that no candidate of this family passes on set C's corners (best worst-corner radius
about 1.02); the checks here are that the rig path computes what the rig analysis computes
independently, that its files are tied to the profile, and the refusals. The resume test
interrupts a real tune (SIGINT to a CLI subprocess once it has written a few chunks); the resumed
tune must write the same ``gains.json`` and ``report.md`` as an uninterrupted one, byte for byte.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from controllers import make_controller
from controllers.presets import RIG_PRESETS
from pm_mujoco.cli import main
from pm_mujoco.core.muscle_files import load_muscle, save_muscle
from pm_mujoco.core.params import COEFFICIENT_NAMES, corner_params, muscle_set
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.design.gains_file import gains_document, load_gains, write_gains
from pm_mujoco.design.tuning import corner_radii
from pm_mujoco.jobs.checkpoint import read_manifest
from pm_mujoco.jobs.tune import BEST_EFFORT_EXIT, BOX_CEILING, BOX_FLOOR, BOX_WIDENING, RIG_RADIUS_LIMITS, tuning_box

from interrupting import STOP_LATENCY_S, chunk_files, interrupt_after


def test_tune_rig_runs_every_step_on_the_rig_from_the_rig_preset(tmp_path, capsys):
    out = tmp_path / "tune"
    argv = ["tune", "--rig", "--method", "search", "--controller", "ndobc", "--max-evaluations", "1"]
    code = main([*argv, "--no-progress", "--out", str(out)])
    err = capsys.readouterr().err
    # the shipped rig preset is above radius 1 on some corners: no candidate under any rig limit,
    # so the files hold the best effort (exit 3), with the corners above radius 1 listed
    assert code == 3 and "no candidate passed the verification under radius limits (1.0, 0.98, 0.96)" in err, err
    doc = json.loads((out / "gains.json").read_text())
    assert doc["verdict"] == "best effort" and doc["radius_limit"] is None
    above = [row["corner"] for row in doc["tuning"]["corners"] if row["radius"] >= 1.0]
    assert above and [line.split(":")[0] for line in doc["tuning"]["failures"] if "radius" in line] == above
    # docs/tuning.md: the 8 corners F1+ K0- K1+ above radius 1 (1.0230 to 1.0597), every rollout passing
    assert len(doc["tuning"]["failures"]) == len(above) == 8 and all("F1+ K0- K1+" in c for c in above)
    radii_above = [row["radius"] for row in doc["tuning"]["corners"] if row["radius"] >= 1.0]
    assert (f"{min(radii_above):.4f}", f"{max(radii_above):.4f}") == ("1.0230", "1.0597")
    assert (out / "verification.png").stat().st_size > 0 and "best effort" in (out / "report.md").read_text()
    config = read_manifest(out)["config"]["tune"]
    assert config["rig_profile"] == dataclasses.asdict(RIG)
    assert config["radius_limits"] == list(RIG_RADIUS_LIMITS)
    assert config["fixed"] == {"start_blend_s": 0.5, "stiffness_rate": 1e4}
    chunk = sorted((out / "chunks").glob("*.npz"))[0]  # then the best effort's cost and full verification
    stored = float(np.load(chunk)["radius"])
    # independently: the rig analysis of the shipped preset (sensor memory, valve, estimator)
    radii = corner_radii(lambda: make_controller("ndobc", preset="rig", rig=RIG), rig=RIG)
    # (the search's gains are 10**log10 of the preset's, rounded to 12 digits: equal to ~1e-8)
    assert stored == pytest.approx(max(radii), rel=1e-6)
    assert round(stored, 3) == 1.06, stored  # docs/tuning.md's worst corner (the slope frozen per corner)


def test_tune_rig_refuses_the_plain_pid(tmp_path, capsys):
    assert main(["tune", "--rig", "--controller", "pid-plain", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--rig: pid-plain has no rig variant" in err, err


def _rig_gains_file(path, rig=RIG, **changes):
    doc = gains_document(
        "ndobc", RIG_PRESETS["ndobc"], control_rate_hz=100.0, model_name="C", model=muscle_set("C"), rig=rig
    )
    doc.update(changes)
    return write_gains(path, doc)


def _rollout(capsys, *argv):
    capsys.readouterr()
    code = main(["rollout", "--duration", "2", "--json", *argv])
    captured = capsys.readouterr()
    return code, (json.loads(captured.out) if code == 0 else captured.err)


def test_a_rig_gains_file_builds_the_rig_variant_and_only_on_its_profile(tmp_path, capsys):
    path = _rig_gains_file(tmp_path / "rig.json")
    loaded = load_gains(path)
    assert loaded.rig == RIG and loaded.gains == RIG_PRESETS["ndobc"]
    assert json.loads(path.read_text())["units"]["bandwidth_rad_s"] == "rad/s"
    code, by_file = _rollout(capsys, "--rig", "--gains", str(path))
    code_preset, by_preset = _rollout(capsys, "--rig")
    assert code == code_preset == 0
    assert by_file["rms_mm"] == by_preset["rms_mm"] > 0.0  # the same controller, to the bit
    code, err = _rollout(capsys, "--gains", str(path))  # the ideal loop
    assert code == 2 and "tuned on the rig profile" in err and "the run is on the ideal loop" in err, err
    code, err = _rollout(capsys, "--rig", "--delay", "2", "--gains", str(path))  # another profile
    assert code == 2 and "tuned on the rig profile" in err, err
    ideal = tmp_path / "ideal.json"
    write_gains(
        ideal,
        gains_document(
            "ndobc",
            {"Kp": 760.0, "K": 110.0, "c1": 10.0, "c2": 75.0},
            control_rate_hz=100.0,
            model_name="C",
            model=muscle_set("C"),
        ),
    )
    code, err = _rollout(capsys, "--rig", "--gains", str(ideal))
    assert code == 2 and "tuned on the ideal loop" in err, err


@pytest.mark.parametrize(
    ("rig", "message"),
    [({"delay_samples": 99}, "key `rig`: Parameter `delay_samples`"), ({"lag": 1}, "key `rig`: unknown field 'lag'")],
)
def test_a_bad_rig_section_exits_2_naming_the_key(tmp_path, capsys, rig, message):
    path = _rig_gains_file(tmp_path / "bad.json")
    doc = json.loads(path.read_text())
    doc["rig"] = rig
    path.write_text(json.dumps(doc))
    code, err = _rollout(capsys, "--rig", "--gains", str(path))
    assert code == 2 and message in err, err


def test_tune_takes_the_rig_knobs_and_a_resume_must_keep_them(tmp_path, capsys):
    out = tmp_path / "tune"
    argv = [
        "tune",
        "--controller",
        "pid",
        "--method",
        "search",
        "--delay",
        "2",
        "--valve-lag",
        "0.02",
        "--max-evaluations",
        "1",
    ]
    assert main([*argv, "--no-progress", "--out", str(out)]) == 3  # no candidate, as on RIG: a best effort
    profile = read_manifest(out)["config"]["tune"]["rig_profile"]
    # a knob alone on the ideal base: position only, with that delay and lag (as rollout's flags)
    assert profile["delay_samples"] == 2 and profile["valve_time_constant_s"] == 0.02 and profile["position_only"]
    capsys.readouterr()
    assert main(["tune", "--out", str(out), "--resume", "--delay", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.count("delay_samples=2") == 1 and "the flags give the rig profile" in err, err
    assert "delay_samples=1" in err and "--rig: the tuning in" in err, err


def test_a_zero_knob_is_a_given_knob_and_a_resume_names_the_rig_flags(tuned, tmp_path, capsys):
    """``--delay 0`` is a position-only rig on tune as on rollout (0 is a value, not "not given"); a
    resume of the ideal-loop tuning ``tuned`` with ``--rig`` is refused."""
    from pm_mujoco.cli import build_parser
    from pm_mujoco.cli.tune import _rig_profile_arg
    from pm_mujoco.core.rig_profile import rig_from_args

    parser = build_parser()
    args = parser.parse_args(["tune", "--controller", "ndobc", "--delay", "0", "--out", "t"])
    assert _rig_profile_arg(args) == dataclasses.asdict(rig_from_args(args)) and rig_from_args(args).position_only
    capsys.readouterr()
    assert main(["tune", "--controller", "pid-plain", "--delay", "0", "--out", str(tmp_path / "p")]) == 2
    assert "--rig: pid-plain has no rig variant" in capsys.readouterr().err
    # a resume of an ideal-loop tuning with rig flags is refused, naming --rig and both loops
    before = [p.stat().st_mtime_ns for p in chunk_files(tuned)]
    capsys.readouterr()
    assert main(["tune", "--out", str(tuned), "--resume", "--rig"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--rig: the tuning in" in err and "was run on the ideal loop" in err, err
    assert [p.stat().st_mtime_ns for p in chunk_files(tuned)] == before  # a refusal changes nothing


def test_a_gains_file_and_a_preset_of_the_other_variant_are_refused_naming_the_preset(tmp_path, capsys):
    path = _rig_gains_file(tmp_path / "rig.json")
    code, err = _rollout(capsys, "--rig", "--preset", "100hz", "--gains", str(path))
    assert code == 2 and "--preset 100hz: the gains file" in err and "rig variant" in err, err
    with pytest.raises(ValueError, match="describes the ideal loop"):
        bad = tmp_path / "ideal_rig.json"
        doc = json.loads(path.read_text())
        doc["rig"] = {}
        bad.write_text(json.dumps(doc))
        load_gains(bad)
    from pm_mujoco.core.rig_profile import IDEAL

    doc = gains_document(
        "pid",
        {"kp": 1.0, "ki": 1.0, "kd": 1.0},
        control_rate_hz=100.0,
        model_name="C",
        model=muscle_set("C"),
        rig=IDEAL,
    )
    assert "rig" not in doc and set(doc["gains"]) == {"kp", "ki", "kd"}  # the ideal loop has no rig section


def test_tuning_counts_each_rejected_candidate_once(monkeypatch):
    """A candidate rejected under 0.95 and ranked again under 0.90 counts once.

    A one-gain stand-in problem: cost ``|a - 1|``, the start ``a = 1`` has radius 0.93 (so
    it drops out under 0.90), and the verification rejects every candidate closer than
    0.0008 to 1. Under 0.95 the six candidates Nelder-Mead evaluates are all verified and
    rejected; under 0.90 two of them are ranked again (the code before counted 8) before a
    new one passes.
    """
    from pm_mujoco.design import tuning

    class Fake:
        def __init__(self, a):
            self.a = a

    failed = set()

    def rollouts(make, stop_at_divergence=False, references=(), **where):
        a = make().a
        ok = abs(a - 1.0) >= 0.0008
        if not ok:
            failed.add(a)
        return [("sine", "c", not ok, 0.01 if ok else math.nan), ("step", "c", not ok, 0.001 if ok else math.nan)]

    monkeypatch.setattr(
        tuning, "corner_radii", lambda make, chord=None, model=None, rig=None, **kw: [0.93 if make().a == 1.0 else 0.5]
    )
    monkeypatch.setattr(tuning, "scenario_cost", lambda make, **where: abs(make().a - 1.0))
    monkeypatch.setattr(tuning, "corner_rollouts", rollouts)
    result = tuning.tune(
        lambda g: Fake(g["a"]), {"a": 1.0}, max_evaluations=6, max_verifications=6, radius_limits=(0.95, 0.90)
    )
    assert result.radius_limit == 0.90 and abs(result.gains["a"] - 1.0) >= 0.0008
    assert result.rejected == len(failed) == 6


TUNE_ARGS = ["tune", "--controller", "pid", "--method", "search", "--max-evaluations", "4", "--no-progress"]


TUNE_FILES = ("gains.json", "report.md", "verification.png")


# -- tune -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tuned(tmp_path_factory) -> Path:
    """The uninterrupted reference tuning (in this process)."""
    out = tmp_path_factory.mktemp("tune") / "uninterrupted"
    assert main([*TUNE_ARGS, "--out", str(out)]) == 0
    return out


def test_tune_interrupted_by_sigint_then_resumed_equals_the_uninterrupted_run(tuned, tmp_path, capsys):
    out = tmp_path / "tune"
    done, latency = interrupt_after([*TUNE_ARGS, "--out", str(out)], out, 3, tmp_path)
    assert done.returncode == 130, done.stderr
    assert latency < STOP_LATENCY_S, latency
    kept = len(chunk_files(out))
    assert 3 <= kept < len(chunk_files(tuned)), (kept, done.stderr)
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
    before = [p.stat().st_mtime_ns for p in chunk_files(tuned)]
    assert main(["tune", "--out", str(tuned), "--resume", "--max-evaluations", "5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"--resume: the tuning in '{tuned}' was run with --max-evaluations 4, not 5" in err
    assert main(["tune", "--out", str(tuned), "--resume", "--controller", "ndobc"]) == 2
    assert 'was run with --controller "pid", not "ndobc"' in capsys.readouterr().err
    assert [p.stat().st_mtime_ns for p in chunk_files(tuned)] == before  # a refusal changes nothing
    assert read_manifest(tuned)["kind"] == "tune"


CI = {"F0": 0.001, "F1": 0.004, "K0": 0.02, "K1": 0.3, "B0": 0.05, "B1": 0.006}


BOX_ARGS = [
    "tune",
    "--controller",
    "pid",
    "--method",
    "search",
    "--box",
    "40",
    "--max-evaluations",
    "1",
    "--no-progress",
]


def test_the_box_from_intervals_is_widened_floored_and_capped():
    box = tuning_box(CI)
    assert box.source == "confidence intervals" and box.ci95_relative == CI
    assert box.spread == {
        "F0": BOX_FLOOR,  # 3 x 0.1 % = 0.3 %: floored at 2 %
        "F1": BOX_FLOOR,  # 1.2 %: floored
        "K0": pytest.approx(0.06),  # 3 x 2 %
        "K1": BOX_CEILING,  # 90 %: capped at 50 %
        "B0": pytest.approx(0.15),
        "B1": BOX_FLOOR,  # 1.8 %: floored
    }
    assert BOX_WIDENING == 3.0 and BOX_FLOOR == 0.02
    given = tuning_box(CI, box_pct=5.0)  # --box wins over the file
    assert given.source == "--box" and given.spread == dict.fromkeys(COEFFICIENT_NAMES, 0.05)
    default = tuning_box()
    assert default.source == "default" and default.spread == dict.fromkeys(COEFFICIENT_NAMES, 0.1)
    with pytest.raises(ValueError, match=r"`box_pct`: must be in \(0, 50\]"):
        tuning_box(box_pct=50.5)


def test_a_per_coefficient_box_builds_its_corners_and_the_uniform_one_is_the_default_bit_for_bit():
    c = muscle_set("C")
    spread = tuning_box(CI).spread
    corners = dict(corner_params(c, spread))
    low = corners[" ".join(f"{n}-" for n in COEFFICIENT_NAMES)]
    for name in COEFFICIENT_NAMES:
        assert getattr(low, name) == getattr(c, name) * (1 - spread[name])
    assert corner_params(c, dict.fromkeys(COEFFICIENT_NAMES, 0.1)) == corner_params(c)
    with pytest.raises(ValueError, match="`spread`"):
        corner_params(c, {"F0": 0.1})


def test_a_muscle_file_keeps_its_intervals(tmp_path):
    path = save_muscle(tmp_path / "m.json", muscle_set("C1"), coulomb_n=2.0, ci95_relative=CI)
    spec = load_muscle(path)
    assert spec.ci95_relative == CI and spec.muscle == muscle_set("C1")
    data = json.loads(path.read_text())
    del data["ci95_relative"]["B1"]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="key `ci95_relative` must be an object with exactly the keys"):
        load_muscle(path)


@pytest.mark.parametrize(
    ("model", "box_flag", "source", "spread"),
    [
        ("file", [], "confidence intervals", tuning_box(CI).spread),
        ("file", ["--box", "7"], "--box", dict.fromkeys(COEFFICIENT_NAMES, 0.07)),
        ("C1", [], "default", dict.fromkeys(COEFFICIENT_NAMES, 0.1)),
    ],
)
def test_tune_takes_its_box_from_the_model_file_unless_box_is_given(
    tmp_path, monkeypatch, model, box_flag, source, spread
):
    import pm_mujoco.jobs.tune as job

    seen = {}

    class Stop(Exception):
        pass

    def fake_run_tuning(kind, **kw):
        seen.update(kw)
        raise Stop

    monkeypatch.setattr(job, "run_tuning", fake_run_tuning)
    if model == "file":
        model = str(save_muscle(tmp_path / "m.json", muscle_set("C2"), ci95_relative=CI))
    with pytest.raises(Stop):
        main(["tune", "--controller", "ndobc", "--model", model, *box_flag, "--out", str(tmp_path / "t")])
    assert seen["box"].source == source and seen["box"].spread == spread


@pytest.fixture(scope="module")
def best_effort(tmp_path_factory):
    """The same impossible tune run twice (about 30 s each on 2 cores)."""
    root = tmp_path_factory.mktemp("best_effort")
    codes = [main([*BOX_ARGS, "--out", str(root / name)]) for name in ("a", "b")]
    return codes, root / "a", root / "b"


def test_a_tune_that_cannot_meet_the_margin_writes_its_best_effort_and_exits_3(best_effort):
    codes, out, _ = best_effort
    assert codes[0] == BEST_EFFORT_EXIT == 3
    assert all((out / name).stat().st_size > 0 for name in ("gains.json", "report.md", "verification.png"))
    doc = json.loads((out / "gains.json").read_text())
    assert doc["verdict"] == "best effort" and load_gains(out / "gains.json").best_effort
    assert doc["tuning"]["box"]["relative_half_width"] == dict.fromkeys(COEFFICIENT_NAMES, 0.4)
    corners = doc["tuning"]["corners"]
    assert len(corners) == 64 and all(set(row) == {"corner", "radius", "sine_rms_mm", "step_rms_mm"} for row in corners)
    # the failures are the corners above the first radius limit, each with by how much
    too_wide = [row for row in corners if row["radius"] >= 0.95]
    assert too_wide, "a +-40 % box should defeat the limit 0.95"
    report = (out / "report.md").read_text()
    assert "**Verdict: best effort.**" in report and "+-40 % per coefficient (`--box 40`)" in report
    for row in too_wide:
        line = (
            f"- {row['corner']}: radius {row['radius']:.4f}, not below the limit 0.95 (by {row['radius'] - 0.95:+.4f})"
        )
        assert line in report, line
        assert line[2:] in doc["tuning"]["failures"]
    assert doc["radius_limit"] is None or math.isfinite(doc["radius_limit"])
    assert read_manifest(out)["config"]["tune"]["box_pct"] == 40.0


def test_the_same_tune_twice_writes_the_same_gains_file(best_effort):
    codes, a, b = best_effort
    assert codes == [BEST_EFFORT_EXIT, BEST_EFFORT_EXIT]
    assert (a / "gains.json").read_bytes() == (b / "gains.json").read_bytes()
    assert (a / "report.md").read_bytes() == (b / "report.md").read_bytes()


def test_a_resume_with_another_box_is_refused_naming_box(best_effort, capsys):
    _, out, _ = best_effort
    capsys.readouterr()
    assert main(["tune", "--out", str(out), "--resume", "--box", "30"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "was run with --box 40.0, not 30.0" in err, err


def test_rollout_uses_a_best_effort_gains_file_with_a_warning(best_effort, capsys):
    _, out, _ = best_effort
    capsys.readouterr()
    main(["rollout", "--controller", "pid", "--gains", str(out / "gains.json"), "--duration", "0.5", "--json"])
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if "best-effort gains" in line]
    assert len(warnings) == 1 and warnings[0].startswith("pm-mujoco rollout: warning:"), err


def test_a_gains_file_with_an_unknown_verdict_is_refused(best_effort, tmp_path):
    _, out, _ = best_effort
    doc = json.loads((out / "gains.json").read_text())
    doc["verdict"] = "fine"
    (tmp_path / "g.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="key `verdict`: must be one of"):
        load_gains(tmp_path / "g.json")


def test_tune_designs_by_default_for_the_kinds_it_covers_and_searches_elsewhere(tmp_path):
    """``default_method``: the design for the kinds it covers in the ideal loop and on a rig; the search
    for a plug-in (only its bounds are known) and with ``--resume`` (only the search is checkpointed)."""
    from pm_mujoco.core.rig_profile import Rig
    from pm_mujoco.design.gain_design import DESIGN_KINDS
    from pm_mujoco.design.gains_file import GAIN_UNITS
    from pm_mujoco.jobs.tune import TUNING_SETUPS, default_method, setup_for

    assert set(DESIGN_KINDS) == set(TUNING_SETUPS) == {"ndobc", "pid", "pid-plain", "adrc"}
    assert all(default_method(kind) == default_method(kind, Rig()) == "design" for kind in DESIGN_KINDS)
    assert default_method("ndobc", RIG) == default_method("pid", RIG) == "design"
    assert default_method("adrc", RIG) == default_method("pid-plain", RIG) == "search"
    plugin = Path(__file__).parent.parent / "examples" / "my_controller.py"
    assert default_method(f"{plugin}:make") == "search"
    assert list(setup_for("adrc").start) == list(GAIN_UNITS["adrc"])  # the search's coordinates are its gains


def test_gains_json_records_a_start_only_for_the_search():
    """A design starts from no gains, so its ``gains.json`` has no ``tuning.start``/``tuning.fixed``; a
    search's has its documented start and held gains."""
    from pm_mujoco.design.tuning import TuningResult
    from pm_mujoco.jobs.tune import gains_json, setup_for

    result = TuningResult(
        gains=dict(RIG_PRESETS["ndobc"]),
        cost_mm=0.1,
        worst_radius=0.9,
        radius_limit=1.0,
        evaluations=1,
        rejected=0,
        corner_median_rms_mm=0.1,
        corner_worst_rms_mm=0.2,
        step_corner_median_rms_mm=0.01,
        step_corner_worst_rms_mm=0.02,
        meets_margin=True,
    )
    model = muscle_set("C")
    design = gains_json(result, "ndobc", model_name="C", model=model, control_rate_hz=100.0, rig=RIG, method="design")
    search = gains_json(result, "ndobc", model_name="C", model=model, control_rate_hz=100.0, rig=RIG, method="search")
    assert "start" not in design["tuning"] and "fixed" not in design["tuning"]
    assert design["tuning"]["method"] == "design (pm_mujoco.design.rig_design)"
    setup = setup_for("ndobc", RIG)
    assert search["tuning"]["start"] == setup.start and search["tuning"]["fixed"] == setup.fixed
