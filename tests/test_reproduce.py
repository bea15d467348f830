"""End-to-end tests of ``pm-mujoco reproduce`` (pm_mujoco.jobs.reproduce), on short runs."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import re
import struct
from pathlib import Path

import pytest

from pm_mujoco import cli
from pm_mujoco.cli import main
from pm_mujoco.core.metrics import TrackingMetrics
from pm_mujoco.jobs.reproduce import (
    FIGURES,
    METRIC_FIELDS,
    ROW_FIELDS,
    TABLE_COLUMNS,
    reproduce,
    scenarios,
)

from interrupting import STOP_LATENCY_S, chunk_files, interrupt_after

DURATION_S = 2.0


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    """One short run of the whole job, with its progress output."""
    out = tmp_path_factory.mktemp("reproduce")
    progress = io.StringIO()
    summary = reproduce(out, DURATION_S, formats=("png", "svg"), stream=progress, margins=False)
    return summary, progress.getvalue()


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    return struct.unpack(">II", head[16:24])


def _json(summary) -> dict:
    return json.loads(summary.table_json.read_text())


def _md_rows(text: str, first_header: str) -> list[dict[str, str]]:
    """Parse the Markdown table whose first header cell is ``first_header``."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {first_header} |"))
    headers = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = []
    for ln in lines[start + 2 :]:
        if not ln.startswith("|"):
            break
        cells = [c.strip() for c in ln.strip("|").split("|")]
        assert len(cells) == len(headers), ln
        rows.append(dict(zip(headers, cells, strict=True)))
    return rows


def _matches(cell: str, value) -> bool:
    """A 4-significant-digit table cell against the JSON value (null <-> a dash or 'never')."""
    if value is None:
        return cell in ("—", "never")
    if isinstance(value, str):
        return cell.strip("`") == value
    return cell == f"{float(value):.4g}"


# ---------------------------------------------------------------------------------------
def test_every_promised_file_exists_and_is_non_trivial(job):
    summary, _ = job
    out = summary.out_dir
    for name in ("REPORT.md", "metrics.md", "metrics.csv", "metrics.json"):
        assert (out / name).is_file() and (out / name).stat().st_size > 1000, name
    assert list(summary.figures) == list(FIGURES)
    for name in FIGURES:
        png = out / "figures" / f"{name}.png"
        svg = out / "figures" / f"{name}.svg"
        assert summary.figures[name] == [png, svg]
        width, height = _png_size(png)
        assert width >= 1000 and height >= 650, (name, width, height)  # ~7 x 4.5 in at 150 dpi
        assert png.stat().st_size > 20_000, name
        text = svg.read_text()
        assert "<svg" in text and "time" in text and len(text) > 10_000, name
    assert all(p.is_file() for p in summary.files)


def test_tables_have_a_row_for_every_scenario(job):
    summary, _ = job
    ids = [sc.id for sc in scenarios()]
    assert len(ids) == len(set(ids)) == 80  # 24 seed, 24 rig, 8 of the 100 Hz finding, 18 realistic, 6 friction
    md = _md_rows(summary.table_md.read_text(), "scenario")
    assert [r["scenario"].strip("`") for r in md] == ids
    with summary.table_csv.open() as fh:
        reader = csv.DictReader(fh)
        assert reader.fieldnames == list(ROW_FIELDS)
        assert [r["scenario"] for r in reader] == ids
    # every controller x plant x reference of the seed, at 100 Hz
    for group, profile in (("seed", "ideal"), ("rig", "rig")):
        runs = {(r["controller"], r["plant"], r["reference"]) for r in summary.rows if r["group"] == group}
        assert runs == {
            (c, p, ref)
            for c in ("ndobc", "ndobc-no-observer", "pid", "pid-plain")
            for p in ("C", "C1", "C2")
            for ref in ("step", "sine")
        }
        assert {r["profile"] for r in summary.rows if r["group"] == group} == {profile}


def test_json_parses_with_the_documented_fields(job):
    summary, _ = job
    data = _json(summary)
    assert set(data) == {"settings", "fields", "rows"}
    assert data["fields"] == ROW_FIELDS
    assert set(METRIC_FIELDS) == {f for f in TrackingMetrics.__dataclass_fields__}
    assert set(METRIC_FIELDS) <= set(ROW_FIELDS)
    settings = data["settings"]
    assert settings["duration_s"] == DURATION_S
    assert settings["control_rate_hz"] == 100.0 and settings["timestep_s"] == 1e-3
    assert settings["integrator"] == "RK4" and settings["controller_model"] == "C"
    assert settings["coulomb_friction_n"] == 2.0 and settings["viscous_friction_ns_per_m"] == 5.0
    assert "timing_s" not in settings  # wall-clock times are kept apart, in timing.json
    timing = json.loads((summary.out_dir / "timing.json").read_text())
    assert {"rollouts", "stability", "figures", "margins", "total", "groups"} <= set(timing)
    assert summary.margins_table is None and not (summary.out_dir / "margins.json").exists()  # margins=False
    assert sorted(i for g in timing["groups"] for i in g["scenarios"]) == sorted(r["scenario"] for r in data["rows"])
    for row in data["rows"]:
        assert list(row) == list(ROW_FIELDS), row["scenario"]
        assert row["controller_model"] == "C"
        if row["diverged"]:
            assert row["divergence_time_s"] > 0 and row["divergence_message"]
            assert all(row[f] is None for f in METRIC_FIELDS)
        else:
            assert row["divergence_time_s"] is None
            assert math.isfinite(row["rms_mm"]) and row["t_start_s"] == 1.0
            assert row["pressure_min_kpa"] <= row["pressure_max_kpa"]
            assert (row["overshoot_percent"] is None) == (row["reference"] == "sine")
        has_observer = row["controller"] == "ndobc" and not row["diverged"]  # the rig NDOBC's estimator too
        assert (row["observer_error_rms_n"] is not None) == has_observer
        assert row["spectral_radius"] is None or row["spectral_radius"] > 0
    assert data["rows"] == json.loads(json.dumps(summary.rows))


def test_the_100hz_finding(job):
    summary, _ = job
    for row in summary.rows:
        if row["preset"] != "paper":
            continue
        if row["rate_hz"] == 100.0:
            assert row["diverged"] and row["spectral_radius"] > 1.0, row["scenario"]
        else:
            assert not row["diverged"] and row["spectral_radius"] < 1.0, row["scenario"]


def test_report_numbers_equal_the_json(job):
    summary, _ = job
    report = summary.report.read_text()
    rows = {r["scenario"]: r for r in _json(summary)["rows"]}
    table = _md_rows(report, "scenario")
    assert len(table) == len(rows)
    checked = 0
    for cells in table:
        row = rows[cells["scenario"].strip("`")]
        for header, key in TABLE_COLUMNS:
            cell = cells[header]
            if key is None:
                if row["diverged"]:
                    m = re.fullmatch(r"diverged at (\S+) s", cell)
                    assert m and _matches(m.group(1), row["divergence_time_s"]), (row["scenario"], cell)
                else:
                    assert cell == "ok"
                continue
            assert _matches(cell, row[key]), (row["scenario"], header, cell, row[key])
            checked += 1
    assert checked > 300
    # the finding table's spectral radii, and the timing line
    for cells in _md_rows(report, "controller (plant C)"):
        kind = "ndobc" if cells["controller (plant C)"] == "NDOBC" else "ndobc-no-observer"
        preset = cells["preset"].strip("`")
        match = [
            r
            for r in rows.values()
            if r["controller"] == kind
            and r["preset"] == preset
            and r["plant"] == "C"
            and f"{r['rate_hz']:g}" == cells["rate [Hz]"]
        ]
        assert match and all(_matches(cells["spectral radius"], r["spectral_radius"]) for r in match)
    assert "[timing.json](timing.json)" in report and "wall-clock" in report
    # every figure is linked
    for name in FIGURES:
        assert f"figures/{name}.png" in report and f"figures/{name}.svg" in report


def test_realistic_and_friction_sections(job):
    """The realistic group (rig presets on the realistic physics, chamber pressure recorded) and the
    friction group (friction in the controller's model) have their rows, tables and figures."""
    summary, _ = job
    rows = {r["scenario"]: r for r in _json(summary)["rows"]}
    realistic = [r for r in rows.values() if r["group"] == "realistic"]
    assert {(r["controller"], r["plant"], r["reference"]) for r in realistic} == {
        (c, p, ref) for c in ("ndobc", "pid", "adrc") for p in ("C", "C1", "C2") for ref in ("step", "sine")
    }
    for r in realistic:
        assert r["physics"] == "realistic" and r["preset"] == "rig" and r["spectral_radius"] is None
        assert not r["diverged"], r["scenario"]
        assert r["rms_mm"] < (6.0 if r["controller"] == "adrc" else 1.0), r["scenario"]  # measured 4.3, 0.64 at most
        tr = summary.trajectories[r["scenario"]]
        p = tr.chamber_pressure_pa
        # the chamber lags the set point: its pressure is recorded and is not the command
        assert p is not None and p.shape == tr.t_s.shape and 1e5 < p[-1] < 3e5
        assert max(abs(p - tr.pressure_pa)) > 1e3
    assert all(tr.chamber_pressure_pa is None for k, tr in summary.trajectories.items() if "/realistic" not in k)
    from pm_mujoco.jobs.reproduce.running import scenario_groups
    from pm_mujoco.jobs.reproduce.scenarios import REALISTIC_DURATION_S

    assert REALISTIC_DURATION_S == 5.0  # docs/model.md: "5 s runs in one batch"
    assert [len(g) for g in scenario_groups(scenarios()) if g[0].group == "realistic"] == [18]
    friction = [r for r in rows.values() if r["group"] == "friction"]
    assert len(friction) == 6 and all(r["friction_comp"] and r["physics"] == "seed" for r in friction)
    assert all(not r["friction_comp"] for r in rows.values() if r["group"] != "friction")
    report = summary.report.read_text()
    for cells in _md_rows(report, "controller, ideal loop, 100 Hz"):
        kind = "ndobc" if cells["controller, ideal loop, 100 Hz"].startswith("NDOBC") else "pid"
        preset = "100hz" if kind == "ndobc" else "-"
        base = rows[f"{kind}/{preset}/{cells['plant']}/sine/100Hz"]
        with_ = rows[f"{kind}/{preset}/{cells['plant']}/sine/100Hz/friction"]
        assert _matches(cells["sine RMS without [mm]"], base["rms_mm"])
        assert _matches(cells["sine RMS with friction [mm]"], with_["rms_mm"])
        assert with_["spectral_radius"] == base["spectral_radius"]  # friction of the reference: the hold is the same
    table = _md_rows(report, "controller, 100 Hz")  # the first such table is the seed headline's
    assert table
    lines = _md_rows(report.split("## Realistic physics", 1)[1], "controller, 100 Hz")
    assert len(lines) == 9
    for cells in lines:
        kind = {"NDOBC": "ndobc", "PID": "pid", "ADRC": "adrc"}[cells["controller, 100 Hz"].split()[0]]
        assert _matches(cells["sine RMS [mm]"], rows[f"{kind}/rig/{cells['plant']}/sine/100Hz/realistic"]["rms_mm"])
        assert _matches(cells["step RMS [mm]"], rows[f"{kind}/rig/{cells['plant']}/step/100Hz/realistic"]["rms_mm"])


def test_progress_has_one_line_per_scenario(job):
    _, progress = job
    n = len(scenarios())
    lines = [ln for ln in progress.splitlines() if re.match(r"\[\s*\d+/\d+\] ", ln)]
    assert len(lines) == n
    assert lines[0].startswith(f"[ 1/{n}] ndobc ") and "rms" in lines[0] and lines[0].endswith(" s)")
    assert any("DIVERGED at" in ln for ln in lines)
    assert "done:" in progress.splitlines()[-1]


def test_cli_runs_and_rejects_bad_options(tmp_path):
    out = tmp_path / "res"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = cli.main(["reproduce", "--out", str(out), "--duration", "1.2", "--formats", "png", "--quiet"])
    assert code == 0
    assert stdout.getvalue().strip() == str(out / "REPORT.md")
    assert "[ 1/" not in stderr.getvalue()  # --quiet
    assert (out / "figures" / "fig02_step_without_ndo.png").is_file()
    assert not (out / "figures" / "fig02_step_without_ndo.svg").exists()
    for argv in (["--formats", "gif"], ["--duration", "0.5"]):
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            assert cli.main(["reproduce", "--out", str(tmp_path / "bad"), *argv]) == 2
        assert "error" in err.getvalue() and "Traceback" not in err.getvalue()
    assert not (tmp_path / "bad").exists()


def test_function_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="duration_s"):
        reproduce(tmp_path, 0.5)
    with pytest.raises(ValueError, match="formats"):
        reproduce(tmp_path, 2.0, formats="png,gif")
    with pytest.raises(ValueError, match="base_config"):
        reproduce(tmp_path, 2.0, base_config="C")
    with pytest.raises(ValueError, match="Parameter `physics`"):  # the realistic section needs a chamber or hysteresis
        reproduce(tmp_path / "p", 2.0, physics="seed")
    assert not (tmp_path / "p").exists()
    with pytest.raises(SystemExit) as exc:
        cli.main(["reproduce", "--out", str(tmp_path / "p"), "--physics", "seed"])
    assert exc.value.code == 2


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
    n = len(chunk_files(expected / "checkpoint"))
    assert n == 14  # one chunk per group (controller, preset, rate): 4 ideal, 4 rig, 4 paper; realistic; friction
    out = tmp_path / "reproduce"
    done, latency = interrupt_after([*REPRODUCE_ARGS, "--out", str(out)], out / "checkpoint", 2, tmp_path)
    assert done.returncode == 130 and latency < STOP_LATENCY_S, (latency, done.stderr)
    kept = len(chunk_files(out / "checkpoint"))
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
