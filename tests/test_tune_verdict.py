"""``pm-mujoco tune``'s uncertainty box and its verdict (issue 20, items 3 and 4).

* The box: ``--box PCT`` when given; else a muscle file's ``ci95_relative`` (written by
  ``identify``) x :data:`~pm_mujoco.jobs.tune.BOX_WIDENING`, floored at +-2 %, capped at +-50 %;
  else +-10 % (set C). It is a setting of the job: a resume with another ``--box`` is refused.
* Never empty-handed: a tune that cannot meet the margin (here: a +-40 % box, whose corners no
  candidate keeps below radius 0.95) still writes gains.json, report.md and verification.png,
  exits 3, lists the failing corners, and the same command twice writes the same gains.json.
"""

from __future__ import annotations

import json
import math

import pytest

from pm_mujoco.cli import main
from pm_mujoco.core.muscle_files import load_muscle, save_muscle
from pm_mujoco.core.params import COEFFICIENT_NAMES, corner_params, muscle_set
from pm_mujoco.design.gains_file import load_gains
from pm_mujoco.jobs.checkpoint import read_manifest
from pm_mujoco.jobs.tune import BEST_EFFORT_EXIT, BOX_CEILING, BOX_FLOOR, BOX_WIDENING, tuning_box

CI = {"F0": 0.001, "F1": 0.004, "K0": 0.02, "K1": 0.3, "B0": 0.05, "B1": 0.006}
BOX_ARGS = ["tune", "--controller", "pid", "--box", "40", "--max-evaluations", "1", "--no-progress"]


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
