"""The tables of ``pm-mujoco reproduce``: metrics as Markdown, CSV and JSON, and the headline.

Numbers go to 4 significant digits; an em dash marks what does not apply (not a step, or a
diverged run), ``never`` a step that never settled. The rows are those of
:mod:`pm_mujoco.reproduce.running`.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

from .running import ROW_FIELDS, find_row
from .scenarios import CONTROLLERS, FAST_RATE_HZ, PLANTS, SEED_RATE_HZ

__all__ = [
    "TABLE_COLUMNS",
    "fmt",
    "headline_markdown",
    "metrics_markdown",
    "public_rows",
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
)
_NAMES = {"ndobc": "NDOBC", "ndobc-no-observer": "NDOBC without observer", "pid": "PID"}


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


def _seed_table(rows: Sequence[dict]) -> str:
    body = []
    for c in CONTROLLERS:
        for p in PLANTS:
            step = find_row(rows, group="seed", controller=c, plant=p, reference="step")
            sine = find_row(rows, group="seed", controller=c, plant=p, reference="sine")
            label = _NAMES[c] + (f" (`{step['preset']}`)" if step and step["preset"] else "")
            body.append(
                [
                    label,
                    p,
                    _rms_or_status(step),
                    _cell(step, "settling_time_s") if step and not step["diverged"] else "—",
                    _rms_or_status(sine),
                    _cell(sine, "max_abs_mm") if sine and not sine["diverged"] else "—",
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
        "spectral radius",
    ]
    return _md_table(headers, body)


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
                    _NAMES[c],
                    f"`{preset}`",
                    f"{rate:g}",
                    fmt(some["spectral_radius"]),
                    _rms_or_status(step),
                    _rms_or_status(sine),
                ]
            )
    headers = ["controller (plant C)", "preset", "rate [Hz]", "spectral radius", "step RMS [mm]", "sine RMS [mm]"]
    return _md_table(headers, body)


def headline_markdown(rows: Sequence[dict]) -> str:
    """Two compact tables: the seed scenarios at 100 Hz, and the 100 Hz finding."""
    return (
        "Seed scenarios (controller model C, 100 Hz control, 1 ms RK4 physics, metrics over t >= 1 s):\n\n"
        + _seed_table(rows)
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
