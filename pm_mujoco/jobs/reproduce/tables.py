"""The tables of ``pm-mujoco reproduce``: metrics as Markdown, CSV and JSON, and the headline.

Numbers go to 4 significant digits; an em dash marks what does not apply (not a step, or a
diverged run), ``never`` a step that never settled. The rows are those of
:mod:`pm_mujoco.jobs.reproduce.running`.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

from controllers.names import display_name
from pm_mujoco.jobs.reproduce.running import ROW_FIELDS, find_row
from pm_mujoco.jobs.reproduce.scenarios import (
    CONTROLLERS,
    FAST_RATE_HZ,
    PLANTS,
    REALISTIC_CONTROLLERS,
    SEED_RATE_HZ,
)

__all__ = [
    "TABLE_COLUMNS",
    "fmt",
    "friction_markdown",
    "headline_markdown",
    "metrics_markdown",
    "public_rows",
    "ratio_range",
    "ratios_text",
    "realistic_markdown",
    "status",
    "write_tables",
]

#: Columns of the metrics table: (header, row field; ``None`` for the status).
TABLE_COLUMNS = (
    ("scenario", "scenario"),
    ("controller", "controller"),
    ("preset", "preset"),
    ("plant", "plant"),
    ("reference", "reference"),
    ("rate [Hz]", "rate_hz"),
    ("status", None),
    ("spectral radius", "spectral_radius"),
    ("RMS [mm]", "rms_mm"),
    ("max abs [mm]", "max_abs_mm"),
    ("final [mm]", "final_error_mm"),
    ("overshoot [%]", "overshoot_percent"),
    ("settling [s]", "settling_time_s"),
    ("P min [kPa]", "pressure_min_kpa"),
    ("P max [kPa]", "pressure_max_kpa"),
    ("dP/dt RMS [kPa/s]", "pressure_rate_rms_kpa_per_s"),
    ("ŵ − w RMS [N]", "observer_error_rms_n"),
    ("start overshoot [%]", "start_overshoot_percent"),
    ("start P low [kPa]", "start_pressure_low_kpa"),
    ("start P peak [kPa]", "start_pressure_peak_kpa"),
    ("start at a limit [s]", "start_time_at_limit_s"),
)


def fmt(v, digits: int = 4) -> str:
    """Format a number for the tables; ``None``/NaN -> an em dash, inf -> ``never``."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    v = float(v)
    if math.isnan(v):
        return "—"
    if math.isinf(v):
        return "never"
    return f"{v:.{digits}g}"


def status(row: dict) -> str:
    """``ok`` or ``diverged at <t> s``."""
    return f"diverged at {fmt(row['divergence_time_s'])} s" if row["diverged"] else "ok"


def _cell(row: dict, key: str | None) -> str:
    if key is None:
        return status(row)
    m = row.get("_metrics")
    if key == "settling_time_s" and m is not None and math.isinf(m.settling_time_s):
        return "never"
    v = row[key]
    if key == "preset" and v is None:
        return "—"
    if isinstance(v, str):
        return f"`{v}`" if key == "scenario" else v
    return fmt(v)


def _md_table(headers: Sequence[str], body: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines)


def metrics_markdown(rows: Sequence[dict]) -> str:
    """The metrics table of every row, as Markdown (numbers to 4 significant digits)."""
    headers = [h for h, _ in TABLE_COLUMNS]
    return _md_table(headers, ([_cell(r, k) for _, k in TABLE_COLUMNS] for r in rows))


def _rms_or_status(r: dict | None) -> str:
    if r is None:
        return "—"
    return status(r) if r["diverged"] else fmt(r["rms_mm"])


def _start_cells(step: dict | None) -> list[str]:
    """The step's start transient: overshoot, pressure range and time at a supply limit."""
    if step is None or step.get("start_pressure_peak_kpa") is None:
        return ["—", "—", "—"]
    low, peak = step["start_pressure_low_kpa"], step["start_pressure_peak_kpa"]
    return [
        fmt(step["start_overshoot_percent"], 3),
        f"{fmt(low, 3)}..{fmt(peak, 3)}",
        fmt(step["start_time_at_limit_s"], 2),
    ]


def _seed_table(rows: Sequence[dict], group: str = "seed") -> str:
    body = []
    for c in CONTROLLERS:
        for p in PLANTS:
            step = find_row(rows, group=group, controller=c, plant=p, reference="step")
            sine = find_row(rows, group=group, controller=c, plant=p, reference="sine")
            label = display_name(c) + (f" (`{step['preset']}`)" if step and step["preset"] else "")
            body.append(
                [
                    label,
                    p,
                    _rms_or_status(step),
                    _cell(step, "settling_time_s") if step and not step["diverged"] else "—",
                    _rms_or_status(sine),
                    _cell(sine, "max_abs_mm") if sine and not sine["diverged"] else "—",
                    *_start_cells(step),
                    fmt(sine["spectral_radius"]) if sine else "—",
                ]
            )
    headers = [
        "controller, 100 Hz",
        "plant",
        "step RMS [mm]",
        "step settling [s]",
        "sine RMS [mm]",
        "sine max [mm]",
        "step start overshoot [%]",
        "step start P [kPa]",
        "at a supply limit [s]",
        "spectral radius",
    ]
    return _md_table(headers, body)


def ratio_range(rows: Sequence[dict], group: str, numerator: str, denominator: str = "ndobc") -> tuple[float, float]:
    """Min and max over C, C1, C2 of the sine RMS of ``numerator`` over ``denominator`` in ``group``."""
    values = []
    for p in PLANTS:
        a = find_row(rows, group=group, controller=numerator, plant=p, reference="sine")
        b = find_row(rows, group=group, controller=denominator, plant=p, reference="sine")
        if a is None or b is None or a["diverged"] or b["diverged"]:
            return math.nan, math.nan
        values.append(a["rms_mm"] / b["rms_mm"])
    return min(values), max(values)


def ratios_text(rows: Sequence[dict], group: str) -> str:
    """One sentence: the sine RMS of the other controllers relative to NDOBC's, on C, C1, C2."""
    parts = []
    for c, what in (
        ("ndobc-no-observer", "without the observer"),
        ("pid", "the PID with the same model feedforward (the fair comparison)"),
        ("pid-plain", "the plain PID"),
    ):
        lo, hi = ratio_range(rows, group, c)
        parts.append(f"{what} {fmt(lo, 3)}-{fmt(hi, 3)}x")
    return "Sine RMS relative to NDOBC on C, C1, C2: " + "; ".join(parts) + "."


def _finding_table(rows: Sequence[dict]) -> str:
    body = []
    for c in ("ndobc", "ndobc-no-observer"):
        for preset, rate in (("paper", SEED_RATE_HZ), ("paper", FAST_RATE_HZ), ("100hz", SEED_RATE_HZ)):
            step = find_row(rows, controller=c, preset=preset, plant="C", reference="step", rate_hz=rate)
            sine = find_row(rows, controller=c, preset=preset, plant="C", reference="sine", rate_hz=rate)
            if step is None and sine is None:
                continue
            some = step or sine
            body.append(
                [
                    display_name(c),
                    f"`{preset}`",
                    f"{rate:g}",
                    fmt(some["spectral_radius"]),
                    _rms_or_status(step),
                    _rms_or_status(sine),
                ]
            )
    headers = ["controller (plant C)", "preset", "rate [Hz]", "spectral radius", "step RMS [mm]", "sine RMS [mm]"]
    return _md_table(headers, body)


def realistic_markdown(rows: Sequence[dict]) -> str:
    """The realistic group: per controller and plant, step and sine RMS and the rig group's sine RMS beside it."""
    body = []
    for c in REALISTIC_CONTROLLERS:
        for p in PLANTS:
            step = find_row(rows, group="realistic", controller=c, plant=p, reference="step")
            sine = find_row(rows, group="realistic", controller=c, plant=p, reference="sine")
            rig = find_row(rows, group="rig", controller=c, plant=p, reference="sine")
            body.append(
                [
                    display_name(c) + " (`rig`)",
                    p,
                    _rms_or_status(step),
                    _rms_or_status(sine),
                    _cell(sine, "max_abs_mm") if sine and not sine["diverged"] else "—",
                    f"{fmt(sine['pressure_min_kpa'], 3)}..{fmt(sine['pressure_max_kpa'], 3)}"
                    if sine and not sine["diverged"]
                    else "—",
                    _rms_or_status(rig),
                ]
            )
    headers = [
        "controller, 100 Hz",
        "plant",
        "step RMS [mm]",
        "sine RMS [mm]",
        "sine max [mm]",
        "sine set point [kPa]",
        "sine RMS, rig profile on the seed's physics [mm]",
    ]
    return _md_table(headers, body)


def friction_markdown(rows: Sequence[dict]) -> str:
    """The friction group: sine RMS without (the seed scenarios) and with friction in the controller's model."""
    body = []
    for c in ("ndobc", "pid"):
        for p in PLANTS:
            without = find_row(rows, group="seed", controller=c, plant=p, reference="sine")
            with_ = find_row(rows, group="friction", controller=c, plant=p, reference="sine")
            ratio = "—"
            if without and with_ and not without["diverged"] and not with_["diverged"]:
                ratio = fmt(with_["rms_mm"] / without["rms_mm"], 3)
            label = display_name(c) + (f" (`{without['preset']}`)" if without and without["preset"] else "")
            body.append(
                [
                    label,
                    p,
                    _rms_or_status(without),
                    _rms_or_status(with_),
                    ratio,
                    _cell(without, "max_abs_mm") if without and not without["diverged"] else "—",
                    _cell(with_, "max_abs_mm") if with_ and not with_["diverged"] else "—",
                ]
            )
    headers = [
        "controller, ideal loop, 100 Hz",
        "plant",
        "sine RMS without [mm]",
        "sine RMS with friction [mm]",
        "with / without",
        "sine max without [mm]",
        "sine max with [mm]",
    ]
    return _md_table(headers, body)


def headline_markdown(rows: Sequence[dict]) -> str:
    """Three compact tables: the seed scenarios in the ideal loop and on the rig, each with its
    ratios line, and the 100 Hz finding."""
    return (
        "Seed scenarios, ideal loop (controller model C, 100 Hz control, 1 ms RK4 physics, metrics "
        "over t >= 1 s; the start columns over t < 1 s of the step):\n\n"
        + _seed_table(rows, "seed")
        + "\n\n"
        + ratios_text(rows, "seed")
        + "\n\nThe same on the rig profile (position only, 10 um encoder, 5 um noise, 1-sample delay, "
        "10 ms valve lag, equilibrium start; the `rig` presets):\n\n"
        + _seed_table(rows, "rig")
        + "\n\n"
        + ratios_text(rows, "rig")
        + "\n\nThe 100 Hz finding (the seed's K = 700, Kp = 500 against the `100hz` preset):\n\n"
        + _finding_table(rows)
    )


def public_rows(rows: Sequence[dict]) -> list[dict]:
    """The rows without their private (``_``-prefixed) keys, as written to CSV and JSON."""
    return [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]


def _write_csv(path: Path, rows: Sequence[dict]) -> None:
    fields = list(ROW_FIELDS)
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(fields)
        for r in rows:
            cells = []
            for k in fields:
                v = r[k]
                if isinstance(v, dict):
                    v = json.dumps(v, sort_keys=True)
                elif v is None:
                    v = ""
                elif isinstance(v, float):
                    v = repr(v)
                cells.append(v)
            writer.writerow(cells)


def write_tables(out_dir: Path, rows: Sequence[dict], settings: dict) -> tuple[Path, Path, Path]:
    """Write ``metrics.md``, ``metrics.csv`` and ``metrics.json`` into ``out_dir``; return their paths.

    ``metrics.json`` is ``{"settings": settings, "fields": ROW_FIELDS, "rows": [...]}``.
    """
    table_md = out_dir / "metrics.md"
    table_csv = out_dir / "metrics.csv"
    table_json = out_dir / "metrics.json"
    public = public_rows(rows)
    table_md.write_text(metrics_markdown(rows) + "\n")
    _write_csv(table_csv, public)
    table_json.write_text(json.dumps({"settings": settings, "fields": ROW_FIELDS, "rows": public}, indent=2) + "\n")
    return table_md, table_csv, table_json
