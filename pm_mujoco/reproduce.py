"""Reproduce the seed's Section 5 headless: every scenario, Figures 2-10, the extras, a report.

:func:`reproduce` runs

* the **seed scenarios**: controllers ``ndobc`` and ``ndobc-no-observer`` (both with the
  ``100hz`` preset) and ``pid`` (``PID_GAINS``), against plants ``C``, ``C1`` and ``C2``, on
  the 15 mm step and the sine ``0.015*sin(3t) + 0.015`` m; 100 Hz control, the controller's
  model always set C;
* the **100 Hz finding**: the ``paper`` preset (the seed's ``K = 700``, ``Kp = 500``; with and
  without the observer) at 100 Hz and at 1 kHz on plant C, both references, next to the
  ``100hz`` preset at 100 Hz (the seed-scenario rows on plant C);

records every run with the true lumped disturbance, computes the metrics of
:mod:`pm_mujoco.metrics` over ``t >= 1 s`` and the sampled-data spectral radius of every
(controller, plant, rate) of :mod:`pm_mujoco.stability`, and writes into ``out_dir``::

    REPORT.md            what was run, the seed's open assumptions, the tables, figure links
    metrics.md           the metrics table (Markdown), one row per scenario
    metrics.csv          the same rows (CSV; gains as a JSON string)
    metrics.json         {"settings": {...}, "fields": {...}, "rows": [...]}
    figures/<name>.png   each figure of FIGURES, in every requested format (png, svg, pdf)

JSON row fields
---------------
``scenario``
    Identifier ``controller/preset/plant/reference/rate``, e.g. ``ndobc/100hz/C1/sine/100Hz``.
``group``
    ``"seed"`` (the seed's scenarios) or ``"100hz-finding"`` (the extra paper-gain runs).
``controller``
    ``"ndobc"``, ``"ndobc-no-observer"`` or ``"pid"`` (:func:`controllers.presets.make_controller`).
``preset``
    NDOBC gain preset (``"100hz"``, ``"paper"``); ``null`` for PID.
``gains``
    The gains used, read from ``NDOBC_PRESETS``/``PID_GAINS`` at run time.
``plant``
    Table 1 set of the simulated plant: ``"C"``, ``"C1"`` (0.9*C) or ``"C2"`` (1.1*C).
``controller_model``
    Table 1 set of the controller's model: always ``"C"``.
``reference``, ``reference_description``
    ``"step"`` or ``"sine"``, and its full description.
``rate_hz``
    Control rate [Hz].
``diverged``, ``divergence_time_s``, ``divergence_message``
    Whether the run hit the rollout's safety stop, when [s] (``null`` if not) and why.
``spectral_radius``
    Spectral radius of the sampled-data loop linearised at a constant 15 mm reference, on this
    row's plant (Coulomb friction left out) at this row's rate; < 1 is stable; ``null`` if the
    analysis found no unsaturated fixed point.
``saturated_samples``, ``samples``
    Control samples whose command hit the pressure limits; samples recorded.
``wall_time_s``
    Wall-clock time of the rollout [s].
``rms_mm`` ... ``t_start_s``
    Every field of :meth:`pm_mujoco.metrics.TrackingMetrics.to_dict` (definitions there);
    all ``null`` for a diverged run (a truncated run has no meaningful metrics).
``observer_error_rms_n``
    RMS over ``t >= t_start_s`` of ``w_hat - w`` [N], the observer's estimate minus the true
    lumped disturbance; ``null`` for controllers without observer and for diverged runs.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import matplotlib
import mujoco
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

import controllers.presets as presets
from controllers import Controller

from . import metrics as metrics_module
from .commands import prepare_out
from .metrics import TrackingMetrics
from .params import PlantConfig, check_range, muscle_set
from .references import Reference, Sine, Step
from .rollout import Trajectory, run_closed_loop
from .stability import sampled_data_stability

__all__ = [
    "CONTROLLERS",
    "FIGURES",
    "FORMATS",
    "METRIC_FIELDS",
    "PLANTS",
    "ROW_FIELDS",
    "ReproduceSummary",
    "Scenario",
    "headline_markdown",
    "metrics_markdown",
    "reproduce",
    "scenarios",
]

#: Controllers of the seed scenarios (``make_controller`` kinds).
CONTROLLERS = ("ndobc", "ndobc-no-observer", "pid")
#: Plant parameter sets (seed Table 1).
PLANTS = ("C", "C1", "C2")
#: The seed's two references.
REFERENCES: dict[str, Reference] = {"step": Step(amplitude_m=0.015), "sine": Sine()}
#: The seed's control rate ("simulation interval 10 ms") [Hz].
SEED_RATE_HZ = 100.0
#: The fast rate of the 100 Hz finding [Hz].
FAST_RATE_HZ = 1000.0
#: The controller's model (Table 1 set).
CONTROLLER_MODEL = "C"
#: Start of the metrics window [s].
T_START_S = 1.0
#: Constant reference of the stability linearisation [m].
STABILITY_REFERENCE_M = 0.015
#: Figure output formats accepted.
FORMATS = ("png", "svg", "pdf")
#: Figure resolution [dpi] and default size [in].
DPI = 150
FIGSIZE_IN = (7.0, 4.5)

#: Metric fields, in TrackingMetrics order.
METRIC_FIELDS = tuple(f.name for f in dataclasses.fields(TrackingMetrics))

#: Every JSON row field and its meaning (also written into metrics.json as "fields").
ROW_FIELDS: dict[str, str] = {
    "scenario": "identifier controller/preset/plant/reference/rate",
    "group": "'seed' (the seed's scenarios) or '100hz-finding' (paper gains at 100 Hz and 1 kHz)",
    "controller": "make_controller kind: ndobc, ndobc-no-observer or pid",
    "preset": "NDOBC gain preset (100hz, paper); null for pid",
    "gains": "gains used, read from controllers.presets at run time",
    "plant": "Table 1 set of the simulated plant (C, C1 = 0.9*C, C2 = 1.1*C)",
    "controller_model": "Table 1 set of the controller's model (always C)",
    "reference": "step or sine",
    "reference_description": "full description of the reference",
    "rate_hz": "control rate [Hz]",
    "diverged": "true if the run hit the safety stop (end stop, non-finite state, MuJoCo warning)",
    "divergence_time_s": "time of the safety stop [s]; null if none",
    "divergence_message": "why the run stopped; null if it did not",
    "spectral_radius": "sampled-data spectral radius at a 15 mm hold on this plant and rate "
    "(< 1 stable; Coulomb friction left out); null if no unsaturated fixed point",
    "saturated_samples": "control samples whose command hit the pressure limits",
    "samples": "samples recorded",
    "wall_time_s": "wall-clock time of the rollout [s]",
    "rms_mm": "RMS error over t >= t_start_s [mm] (null if diverged)",
    "max_abs_mm": "max |error| over the window [mm] (null if diverged)",
    "final_error_mm": "signed error at the last sample [mm] (null if diverged)",
    "overshoot_percent": "step overshoot [%] (null if not a step or diverged)",
    "settling_time_s": "2 % settling time [s] (null if not a step, never settled or diverged)",
    "pressure_min_kpa": "min applied pressure over the window [kPa] (null if diverged)",
    "pressure_max_kpa": "max applied pressure over the window [kPa] (null if diverged)",
    "pressure_rate_rms_kpa_per_s": "RMS pressure rate over the window [kPa/s] (null if diverged)",
    "t_start_s": "start of the metrics window [s] (null if diverged)",
    "observer_error_rms_n": "RMS of observer estimate minus true lumped disturbance over the window [N] "
    "(null without observer or if diverged)",
}

# Okabe-Ito colours: readable by colour-blind readers and in greyscale print.
PLANT_COLORS = {"C": "#0072B2", "C1": "#E69F00", "C2": "#009E73"}
REF_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.2}
_RC = {
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 9,
    "figure.titlesize": 11,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.4,
    "svg.fonttype": "none",
    "svg.hashsalt": "pm-mujoco",
}


# ---------------------------------------------------------------------------------------
# Scenarios
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Scenario:
    """One closed-loop run of the job.

    Attributes
    ----------
    group : str
        ``"seed"`` or ``"100hz-finding"``.
    controller : str
        ``make_controller`` kind.
    preset : str or None
        NDOBC preset; ``None`` for PID.
    plant : str
        Table 1 set of the plant.
    reference : str
        ``"step"`` or ``"sine"``.
    rate_hz : float
        Control rate [Hz].
    """

    group: str
    controller: str
    preset: str | None
    plant: str
    reference: str
    rate_hz: float

    @property
    def id(self) -> str:
        """``controller/preset/plant/reference/rateHz``."""
        return f"{self.controller}/{self.preset or '-'}/{self.plant}/{self.reference}/{self.rate_hz:g}Hz"

    def stability_key(self) -> tuple:
        """What the spectral radius depends on (not the reference)."""
        return (self.controller, self.preset, self.plant, self.rate_hz)


def scenarios() -> list[Scenario]:
    """All scenarios in run order: the 18 seed scenarios, then the 8 paper-gain runs."""
    out = []
    for reference in REFERENCES:
        for controller in CONTROLLERS:
            preset = None if controller == "pid" else "100hz"
            for plant in PLANTS:
                out.append(Scenario("seed", controller, preset, plant, reference, SEED_RATE_HZ))
    for reference in REFERENCES:
        for rate in (SEED_RATE_HZ, FAST_RATE_HZ):
            for controller in ("ndobc", "ndobc-no-observer"):
                out.append(Scenario("100hz-finding", controller, "paper", "C", reference, rate))
    return out


def _gains(sc: Scenario) -> dict[str, float]:
    if sc.controller == "pid":
        return dict(presets.PID_GAINS)
    return dict(presets.NDOBC_PRESETS[sc.preset])


def _controller(sc: Scenario, config: PlantConfig) -> Controller:
    return presets.make_controller(
        sc.controller,
        preset=sc.preset or "100hz",
        control_rate_hz=sc.rate_hz,
        model=muscle_set(CONTROLLER_MODEL),
        pressure_limits_pa=(config.pressure_min_pa, config.pressure_max_pa),
    )


# ---------------------------------------------------------------------------------------
# Summary
# ---------------------------------------------------------------------------------------
@dataclass
class ReproduceSummary:
    """What :func:`reproduce` wrote.

    Attributes
    ----------
    out_dir : Path
    report : Path
        ``REPORT.md``.
    table_md, table_csv, table_json : Path
        The metrics table in three formats.
    figures : dict of str to list of Path
        Figure name -> its files (one per format).
    rows : list of dict
        The JSON rows (see the module docstring).
    settings : dict
        The JSON ``settings`` object.
    elapsed_s : float
        Wall-clock time of the whole job [s].
    trajectories : dict of str to Trajectory
        Every run, keyed by :attr:`Scenario.id`.
    """

    out_dir: Path
    report: Path
    table_md: Path
    table_csv: Path
    table_json: Path
    figures: dict[str, list[Path]]
    rows: list[dict]
    settings: dict
    elapsed_s: float
    trajectories: dict[str, Trajectory] = field(repr=False, default_factory=dict)

    @property
    def files(self) -> list[Path]:
        """Every file written."""
        figs = [p for paths in self.figures.values() for p in paths]
        return [self.report, self.table_md, self.table_csv, self.table_json, *figs]


# ---------------------------------------------------------------------------------------
# The job
# ---------------------------------------------------------------------------------------
def _check_formats(formats: Iterable[str] | str) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = [f for f in formats.split(",")]
    out = []
    for f in formats:
        f = str(f).strip().lower().lstrip(".")
        if f not in FORMATS:
            raise ValueError(f"Parameter `formats`: each must be one of {', '.join(FORMATS)}, got {f!r}")
        if f not in out:
            out.append(f)
    if not out:
        raise ValueError("Parameter `formats`: give at least one of " + ", ".join(FORMATS))
    return tuple(out)


def _spectral_radius(sc: Scenario, config: PlantConfig) -> float | None:
    try:
        res = sampled_data_stability(
            _controller(sc, config), config, control_rate_hz=sc.rate_hz, reference_m=STABILITY_REFERENCE_M
        )
    except RuntimeError:
        return None
    return res.spectral_radius if math.isfinite(res.spectral_radius) else None


def _row(sc: Scenario, traj: Trajectory, rho: float | None, flags: dict, wall: float) -> dict:
    row = {
        "scenario": sc.id,
        "group": sc.group,
        "controller": sc.controller,
        "preset": sc.preset,
        "gains": _gains(sc),
        "plant": sc.plant,
        "controller_model": CONTROLLER_MODEL,
        "reference": sc.reference,
        "reference_description": REFERENCES[sc.reference].describe(),
        "rate_hz": float(sc.rate_hz),
        "diverged": bool(traj.diverged),
        "divergence_time_s": float(traj.divergence_time_s) if traj.diverged else None,
        "divergence_message": traj.divergence if traj.diverged else None,
        "spectral_radius": rho,
        "saturated_samples": int(flags.get("saturated", 0)),
        "samples": len(traj.t_s),
        "wall_time_s": round(wall, 4),
    }
    if traj.diverged:
        row.update({name: None for name in METRIC_FIELDS})
        row["_metrics"] = None
        row["observer_error_rms_n"] = None
    else:
        m = traj.metrics(T_START_S)
        row.update(m.to_dict())
        row["_metrics"] = m  # dropped before writing; keeps inf vs NaN apart for the table
        window = traj.t_s >= T_START_S
        d = (traj.disturbance_estimate_n - traj.disturbance_true_n)[window]
        row["observer_error_rms_n"] = float(np.sqrt(np.mean(d * d))) if np.all(np.isfinite(d)) else None
    return row


def _progress(stream: TextIO | None, text: str) -> None:
    if stream is not None:
        stream.write(text + "\n")
        stream.flush()


def reproduce(
    out_dir: str | Path = "results",
    duration_s: float = 10.0,
    *,
    formats: Sequence[str] | str = ("png", "svg"),
    quiet: bool = False,
    stream: TextIO | None = None,
    base_config: PlantConfig | None = None,
) -> ReproduceSummary:
    """Run every scenario, write the figures, tables and ``REPORT.md`` into ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        Output folder (created; existing files of the same names are overwritten).
    duration_s : float
        Simulated time of every run [s], in [1.1, 3600] (metrics use ``t >= 1 s``).
    formats : sequence of str or str
        Figure formats, any of ``png``, ``svg``, ``pdf`` (a comma-separated string works too).
    quiet : bool
        No progress output.
    stream : file-like, optional
        Where progress goes (default ``sys.stderr``): one line per scenario and per stage.
    base_config : PlantConfig, optional
        Plant settings other than the muscle set (friction, limits, physics step, ...);
        default ``PlantConfig()``. Its ``muscle`` is replaced by each scenario's set.

    Returns
    -------
    ReproduceSummary

    Raises
    ------
    ValueError
        Naming the parameter: duration out of range, unknown format, bad base_config.
    """
    t_job = time.perf_counter()
    duration = check_range("duration_s", duration_s, 1.1, 3600.0, unit="s")
    fmts = _check_formats(formats)
    base = PlantConfig() if base_config is None else base_config
    if not isinstance(base, PlantConfig):
        raise ValueError(f"Parameter `base_config`: must be a PlantConfig, got {type(base).__name__}")
    out = Path(out_dir)
    fig_dir = out / "figures"
    prepare_out(fig_dir, flag="Parameter `out_dir`:")  # after validation: bad options leave nothing
    stream = None if quiet else (stream if stream is not None else sys.stderr)

    scs = scenarios()
    n = len(scs)
    _progress(stream, f"pm-mujoco reproduce: {n} scenarios, {duration:g} s each -> {out}")
    rows: list[dict] = []
    trajs: dict[str, Trajectory] = {}
    rho_cache: dict[tuple, float | None] = {}
    t_roll = t_stab = 0.0
    for i, sc in enumerate(scs, 1):
        config = base.replace(muscle=muscle_set(sc.plant))
        ctrl = _controller(sc, config)
        t0 = time.perf_counter()
        traj = run_closed_loop(
            ctrl,
            REFERENCES[sc.reference],
            config,
            control_rate_hz=sc.rate_hz,
            duration_s=duration,
            on_divergence="return",
            record_true_disturbance=True,
            controller_model=muscle_set(CONTROLLER_MODEL),
        )
        wall = time.perf_counter() - t0
        t_roll += wall
        key = sc.stability_key()
        if key not in rho_cache:
            t0 = time.perf_counter()
            rho_cache[key] = _spectral_radius(sc, config)
            t_stab += time.perf_counter() - t0
        rho = rho_cache[key]
        row = _row(sc, traj, rho, ctrl.flags, wall)
        rows.append(row)
        trajs[sc.id] = traj
        if traj.diverged:
            result = f"DIVERGED at {traj.divergence_time_s:.3g} s"
        else:
            result = f"rms {row['rms_mm']:.4g} mm"
        rho_txt = "n/a" if rho is None else f"{rho:.3g}"
        _progress(
            stream,
            f"[{i:2d}/{n}] {sc.controller:<17} {sc.preset or '-':<5} {sc.plant:<2} {sc.reference:<4} "
            f"{sc.rate_hz:>4g} Hz  {result:<24} rho {rho_txt:<6} ({wall:.2f} s)",
        )

    t0 = time.perf_counter()
    figures = _write_figures(rows, trajs, fig_dir, fmts, duration, stream)
    t_fig = time.perf_counter() - t0

    settings = _settings(base, duration, fmts)
    settings["timing_s"] = {
        "rollouts": round(t_roll, 3),
        "stability": round(t_stab, 3),
        "figures": round(t_fig, 3),
        "total": round(time.perf_counter() - t_job, 3),
    }
    table_md = out / "metrics.md"
    table_csv = out / "metrics.csv"
    table_json = out / "metrics.json"
    public = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
    table_md.write_text(metrics_markdown(rows) + "\n")
    _write_csv(table_csv, public)
    table_json.write_text(
        json.dumps({"settings": settings, "fields": ROW_FIELDS, "rows": public}, indent=2) + "\n"
    )
    report = out / "REPORT.md"
    report.write_text(_report(rows, settings, figures, out))
    elapsed = time.perf_counter() - t_job
    _progress(
        stream,
        f"done: {len(public)} scenarios, {len(figures)} figures x {','.join(fmts)} in {elapsed:.1f} s "
        f"(rollouts {t_roll:.1f} s, stability {t_stab:.1f} s, figures {t_fig:.1f} s) -> {report}",
    )
    return ReproduceSummary(
        out_dir=out,
        report=report,
        table_md=table_md,
        table_csv=table_csv,
        table_json=table_json,
        figures=figures,
        rows=public,
        settings=settings,
        elapsed_s=elapsed,
        trajectories=trajs,
    )


def _settings(base: PlantConfig, duration: float, fmts: tuple[str, ...]) -> dict:
    return {
        "duration_s": duration,
        "t_start_s": T_START_S,
        "control_rate_hz": SEED_RATE_HZ,
        "fast_rate_hz": FAST_RATE_HZ,
        "timestep_s": base.timestep_s,
        "integrator": base.integrator,
        "coulomb_friction_n": base.coulomb_friction_n,
        "viscous_friction_ns_per_m": base.viscous_friction_ns_per_m,
        "pressure_min_pa": base.pressure_min_pa,
        "pressure_max_pa": base.pressure_max_pa,
        "valve_time_constant_s": base.valve_time_constant_s,
        "tension_only": base.tension_only,
        "controller_model": CONTROLLER_MODEL,
        "plants": {p: muscle_set(p).coefficients() for p in PLANTS},
        "references": {k: r.describe() for k, r in REFERENCES.items()},
        "initial_state": "at rest at x = 0 m",
        "ndobc_presets": {k: dict(v) for k, v in presets.NDOBC_PRESETS.items()},
        "pid_gains": dict(presets.PID_GAINS),
        "stability_reference_m": STABILITY_REFERENCE_M,
        "formats": list(fmts),
        "versions": {
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
            "numpy": np.__version__,
            "matplotlib": matplotlib.__version__,
        },
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform()},
    }


# ---------------------------------------------------------------------------------------
# Tables
# ---------------------------------------------------------------------------------------
def _fmt(v, digits: int = 4) -> str:
    """Format a number for the tables; ``None``/NaN -> an em dash."""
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


def _status(row: dict) -> str:
    return f"diverged at {_fmt(row['divergence_time_s'])} s" if row["diverged"] else "ok"


#: Columns of the metrics table: (header, row field).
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


def _cell(row: dict, key: str | None) -> str:
    if key is None:
        return _status(row)
    m = row.get("_metrics")
    if key == "settling_time_s" and m is not None and math.isinf(m.settling_time_s):
        return "never"
    v = row[key]
    if key == "preset" and v is None:
        return "—"
    if isinstance(v, str):
        return f"`{v}`" if key == "scenario" else v
    return _fmt(v)


def _md_table(headers: Sequence[str], body: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines)


def metrics_markdown(rows: Sequence[dict]) -> str:
    """The metrics table of every row, as Markdown (numbers to 4 significant digits)."""
    headers = [h for h, _ in TABLE_COLUMNS]
    return _md_table(headers, ([_cell(r, k) for _, k in TABLE_COLUMNS] for r in rows))


def _find(rows: Sequence[dict], **match) -> dict | None:
    for r in rows:
        if all(r[k] == v for k, v in match.items()):
            return r
    return None


def _rms_or_status(r: dict | None) -> str:
    if r is None:
        return "—"
    return _status(r) if r["diverged"] else _fmt(r["rms_mm"])


def headline_markdown(rows: Sequence[dict]) -> str:
    """Two compact tables: the seed scenarios at 100 Hz, and the 100 Hz finding."""
    names = {"ndobc": "NDOBC", "ndobc-no-observer": "NDOBC without observer", "pid": "PID"}
    body = []
    for c in CONTROLLERS:
        for p in PLANTS:
            step = _find(rows, group="seed", controller=c, plant=p, reference="step")
            sine = _find(rows, group="seed", controller=c, plant=p, reference="sine")
            label = names[c] + (f" (`{step['preset']}`)" if step and step["preset"] else "")
            body.append(
                [
                    label,
                    p,
                    _rms_or_status(step),
                    _cell(step, "settling_time_s") if step and not step["diverged"] else "—",
                    _rms_or_status(sine),
                    _cell(sine, "max_abs_mm") if sine and not sine["diverged"] else "—",
                    _fmt(sine["spectral_radius"]) if sine else "—",
                ]
            )
    seed = _md_table(
        [
            "controller, 100 Hz",
            "plant",
            "step RMS [mm]",
            "step settling [s]",
            "sine RMS [mm]",
            "sine max [mm]",
            "spectral radius",
        ],
        body,
    )
    body = []
    for c in ("ndobc", "ndobc-no-observer"):
        for preset, rate in (("paper", SEED_RATE_HZ), ("paper", FAST_RATE_HZ), ("100hz", SEED_RATE_HZ)):
            step = _find(rows, controller=c, preset=preset, plant="C", reference="step", rate_hz=rate)
            sine = _find(rows, controller=c, preset=preset, plant="C", reference="sine", rate_hz=rate)
            if step is None and sine is None:
                continue
            some = step or sine
            body.append(
                [
                    names[c],
                    f"`{preset}`",
                    f"{rate:g}",
                    _fmt(some["spectral_radius"]),
                    _rms_or_status(step),
                    _rms_or_status(sine),
                ]
            )
    finding = _md_table(
        ["controller (plant C)", "preset", "rate [Hz]", "spectral radius", "step RMS [mm]", "sine RMS [mm]"],
        body,
    )
    return (
        "Seed scenarios (controller model C, 100 Hz control, 1 ms RK4 physics, metrics over t >= 1 s):\n\n"
        + seed
        + "\n\nThe 100 Hz finding (the seed's K = 700, Kp = 500 against the `100hz` preset):\n\n"
        + finding
    )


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


# ---------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------
#: Figure names and captions, in order (seed figure numbers where they match one).
FIGURES: dict[str, str] = {
    "fig02_step_without_ndo": "Fig. 2: step tracking without the observer (NDOBC `100hz`, 100 Hz), "
    "plants C, C1, C2",
    "fig03_step_with_ndo": "Fig. 3: step tracking with the observer",
    "fig04_step_comparison": "Fig. 4: step tracking with against without the observer",
    "fig05_step_error": "Fig. 5: step tracking error, with and without the observer",
    "fig06_sine_without_ndo": "Fig. 6: sine tracking without the observer",
    "fig07_sine_with_ndo": "Fig. 7: sine tracking with the observer",
    "fig08_sine_comparison": "Fig. 8: sine tracking with against without the observer",
    "fig09_sine_error": "Fig. 9: sine tracking error, with and without the observer",
    "fig10a_ndobc_vs_pid_step": "Fig. 10 (step): NDOBC against PID",
    "fig10b_ndobc_vs_pid_sine": "Fig. 10 (sine): NDOBC against PID",
    "fig11_pressure_step": "Not in the seed: pressure (control effort) of every step run",
    "fig12_pressure_sine": "Not in the seed: pressure (control effort) of every sine run",
    "fig13_disturbance_step": "Not in the seed: observer estimate against the true lumped disturbance, step",
    "fig14_disturbance_sine": "Not in the seed: observer estimate against the true lumped disturbance, sine",
    "fig15_100hz_finding": "The 100 Hz finding, NDOBC with observer: paper gains at 100 Hz and 1 kHz "
    "against the `100hz` preset (plant C)",
    "fig16_100hz_finding_no_observer": "The 100 Hz finding, NDOBC without observer",
}

_LABEL = {"ndobc": "NDOBC with NDO", "ndobc-no-observer": "NDOBC without NDO", "pid": "PID"}
#: Length of the transient panel of the error figures [s].
TRANSIENT_S = 0.5
_STYLE = {"ndobc": "-", "ndobc-no-observer": "-.", "pid": ":"}


def _new_figure(nrows: int = 1, height: float = FIGSIZE_IN[1], ratios=None, ncols: int = 1, sharex="col"):
    fig = Figure(figsize=(FIGSIZE_IN[0], height), dpi=DPI, layout="constrained")
    axes = fig.subplots(
        nrows, ncols, sharex=sharex, squeeze=False, gridspec_kw={"height_ratios": ratios} if ratios else None
    )
    return fig, axes


def _window_patch() -> Patch:
    return Patch(facecolor="0.85", alpha=0.5, label=f"t < {T_START_S:g} s (not in metrics)")


def _stop_marker() -> Line2D:
    return Line2D(
        [],
        [],
        color="0.3",
        marker="x",
        linestyle="none",
        markersize=8,
        markeredgewidth=2,
        label="safety stop (run diverged)",
    )


def _fig_legend(fig: Figure, ax, extra=(), ncol: int | None = None) -> None:
    handles, labels = ax.get_legend_handles_labels()
    handles = [*handles, *extra]
    labels = [*labels, *(h.get_label() for h in extra)]
    ncol = ncol or min(len(handles), 4)
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol)


def _key_legend(fig: Figure, controllers_: Sequence[str], extra=(), reference: bool = True) -> None:
    """One legend below the axes: the reference, a colour per plant, a line style per controller."""
    handles = [Line2D([], [], label="reference $x_r$", **REF_STYLE)] if reference else []
    handles += [Line2D([], [], color=PLANT_COLORS[p], label=f"plant {p}") for p in PLANTS]
    if len(controllers_) > 1:
        handles += [Line2D([], [], color="0.35", linestyle=_STYLE[c], label=_LABEL[c]) for c in controllers_]
    handles += list(extra)
    fig.legend(handles=handles, loc="outside lower center", ncol=4)


def _save(fig: Figure, fig_dir: Path, name: str, fmts: tuple[str, ...]) -> list[Path]:
    paths = []
    for f in fmts:
        p = fig_dir / f"{name}.{f}"
        fig.savefig(p, dpi=DPI, metadata={"Date": None} if f in ("svg", "pdf") else None)
        paths.append(p)
    return paths


def _mm(a: np.ndarray) -> np.ndarray:
    return 1e3 * np.asarray(a)


def _plot_end_marker(ax, traj: Trajectory, y: np.ndarray, color: str) -> None:
    if traj.diverged and len(traj.t_s):
        ax.plot(
            traj.t_s[-1], y[-1], marker="x", color=color, markersize=8, markeredgewidth=2, linestyle="none"
        )


def _shade_window(ax, t_start: float) -> None:
    ax.axvspan(0.0, t_start, color="0.85", alpha=0.5, linewidth=0, zorder=0)


def _window_ylim(ax, series: list[tuple[np.ndarray, np.ndarray]], t_start: float, pad: float = 0.15) -> None:
    """Scale y to the data with t >= t_start (the transient before may be clipped)."""
    vals = [y[(t >= t_start) & np.isfinite(y)] for t, y in series]
    vals = [v for v in vals if v.size]
    if not vals:
        return
    lo = min(float(v.min()) for v in vals)
    hi = max(float(v.max()) for v in vals)
    span = max(hi - lo, 1e-3)
    ax.set_ylim(lo - pad * span, hi + pad * span)


def _seed_traj(rows, trajs, controller: str, plant: str, reference: str) -> tuple[dict, Trajectory]:
    r = _find(rows, group="seed", controller=controller, plant=plant, reference=reference)
    return r, trajs[r["scenario"]]


def _plot_tracking(ax_pos, ax_err, items, duration: float, title: str) -> None:
    """Position (with reference) on top, error below; ``items`` = [(traj, label, color, style)]."""
    err_series = []
    t_ref = np.linspace(0.0, duration, max(2001, int(duration * 200) + 1))
    xr = items[0][0].reference.sample(t_ref)[0]
    ax_pos.plot(t_ref, _mm(xr), label="reference $x_r$", zorder=3, **REF_STYLE)
    for traj, label, color, style in items:
        ax_pos.plot(traj.t_s, _mm(traj.x_m), color=color, linestyle=style, label=label)
        _plot_end_marker(ax_pos, traj, _mm(traj.x_m), color)
        if ax_err is not None:
            e = _mm(traj.error_m)
            ax_err.plot(traj.t_s, e, color=color, linestyle=style, label=label)
            _plot_end_marker(ax_err, traj, e, color)
            err_series.append((traj.t_s, e))
    ax_pos.set_ylabel("position $x$ [mm]")
    ax_pos.set_title(title)
    if ax_err is not None:
        ax_err.axhline(0.0, color="black", linewidth=0.8)
        _shade_window(ax_err, T_START_S)
        _window_ylim(ax_err, err_series, T_START_S)
        ax_err.set_ylabel("error $x - x_r$ [mm]")
        ax_err.set_xlabel("time $t$ [s]")
    else:
        ax_pos.set_xlabel("time $t$ [s]")
    ax_pos.set_xlim(0.0, duration)


def _fig_tracking(rows, trajs, reference, controllers_, duration, title) -> Figure:
    fig, axes = _new_figure(2, ratios=[2, 1])
    items = []
    for c in controllers_:
        for p in PLANTS:
            _, tr = _seed_traj(rows, trajs, c, p, reference)
            style = _STYLE[c] if len(controllers_) > 1 else "-"
            items.append((tr, f"{_LABEL[c]}, plant {p}", PLANT_COLORS[p], style))
    _plot_tracking(axes[0, 0], axes[1, 0], items, duration, title)
    if reference == "step":
        _transient_inset(axes[0, 0], items)
    extra = [_window_patch()] + ([_stop_marker()] if any(it[0].diverged for it in items) else [])
    _key_legend(fig, controllers_, extra)
    return fig


def _transient_inset(ax, items) -> None:
    """Zoom on the first TRANSIENT_S of a step, in the empty lower right of the position axes."""
    inset = ax.inset_axes([0.47, 0.22, 0.5, 0.36])
    t_max = TRANSIENT_S
    t_ref = np.linspace(0.0, t_max, 501)
    inset.plot(t_ref, _mm(items[0][0].reference.sample(t_ref)[0]), **REF_STYLE)
    for traj, _, color, style in items:
        keep = traj.t_s <= t_max + 1e-9
        inset.plot(traj.t_s[keep], _mm(traj.x_m[keep]), color=color, linestyle=style)
    inset.set_xlim(0.0, t_max)
    inset.set_xlabel(f"t [s], first {t_max:g} s", fontsize=9, labelpad=1)
    inset.set_ylabel("x [mm]", fontsize=9, labelpad=1)
    inset.tick_params(labelsize=9)


def _fig_error(rows, trajs, reference, controllers_, duration, title) -> Figure:
    fig, axes = _new_figure(2, sharex=False)
    series = []
    any_diverged = False
    for c in controllers_:
        for p in PLANTS:
            _, tr = _seed_traj(rows, trajs, c, p, reference)
            any_diverged |= tr.diverged
            e = _mm(tr.error_m)
            series.append((tr.t_s, e))
            for ax in axes[:, 0]:
                ax.plot(
                    tr.t_s, e, color=PLANT_COLORS[p], linestyle=_STYLE[c], label=f"{_LABEL[c]}, plant {p}"
                )
                _plot_end_marker(ax, tr, e, PLANT_COLORS[p])
    top, bottom = axes[0, 0], axes[1, 0]
    fig.suptitle(title)
    t_first = min(TRANSIENT_S, duration)
    top.set_title(f"transient, first {t_first:g} s", loc="left", fontsize=9)
    top.set_ylabel("error $x - x_r$ [mm]")
    top.set_xlim(0.0, t_first)
    bottom.set_title("whole run, y zoomed to the metrics window", loc="left", fontsize=9)
    bottom.set_ylabel("error $x - x_r$ [mm]")
    bottom.set_xlabel("time $t$ [s]")
    top.set_xlabel("time $t$ [s]")
    for ax in (top, bottom):
        ax.axhline(0.0, color="black", linewidth=0.8)
    _shade_window(bottom, T_START_S)
    _window_ylim(bottom, series, T_START_S)
    bottom.set_xlim(0.0, duration)
    extra = [_window_patch()] + ([_stop_marker()] if any_diverged else [])
    _key_legend(fig, controllers_, extra, reference=False)
    return fig


def _fig_pressure(rows, trajs, reference, duration, title) -> Figure:
    fig, axes = _new_figure(3, height=6.5)
    for ax, c in zip(axes[:, 0], CONTROLLERS, strict=True):
        for p in PLANTS:
            _, tr = _seed_traj(rows, trajs, c, p, reference)
            kpa = tr.pressure_pa / 1e3
            ax.plot(tr.t_s, kpa, color=PLANT_COLORS[p], drawstyle="steps-post", label=f"plant {p}")
            _plot_end_marker(ax, tr, kpa, PLANT_COLORS[p])
        name = {"ndobc": "NDOBC with NDO", "ndobc-no-observer": "NDOBC without NDO", "pid": "PID"}[c]
        ax.set_title(name, loc="left", fontsize=10)
        ax.set_ylabel("pressure $P$ [kPa]")
    axes[-1, 0].set_xlabel("time $t$ [s]")
    axes[0, 0].set_xlim(0.0, duration)
    fig.suptitle(title)
    _key_legend(fig, ["ndobc"], reference=False)
    return fig


def _fig_disturbance(rows, trajs, reference, duration, title) -> Figure:
    fig, axes = _new_figure(3, height=6.5)
    for ax, p in zip(axes[:, 0], PLANTS, strict=True):
        _, tr = _seed_traj(rows, trajs, "ndobc", p, reference)
        ax.plot(
            tr.t_s,
            tr.disturbance_estimate_n,
            color=PLANT_COLORS[p],
            linewidth=2.6,
            alpha=0.75,
            label=r"observer estimate $\hat w$",
        )
        ax.plot(tr.t_s, tr.disturbance_true_n, color="black", linewidth=0.9, label="true $w$ (simulation)")
        ax.set_title(f"plant {p} (controller model C)", loc="left", fontsize=10)
        ax.set_ylabel("disturbance [N]")
        _window_ylim(
            ax, [(tr.t_s, tr.disturbance_true_n), (tr.t_s, tr.disturbance_estimate_n)], 0.05, pad=0.1
        )
        ax.legend(loc="best", ncol=2)
    axes[-1, 0].set_xlabel("time $t$ [s]")
    axes[0, 0].set_xlim(0.0, duration)
    fig.suptitle(title)
    return fig


def _fig_finding(rows, trajs, controller: str, duration: float, title: str) -> Figure:
    fig, axes = _new_figure(2, height=5.5, ncols=2)
    t_max = min(1.0, duration)
    cases = (
        ("paper", SEED_RATE_HZ, "#D55E00", "-"),
        ("paper", FAST_RATE_HZ, "#CC79A7", "-"),
        ("100hz", SEED_RATE_HZ, "#0072B2", "-"),
    )
    for col, reference in enumerate(REFERENCES):
        ax_x, ax_p = axes[0, col], axes[1, col]
        t_ref = np.linspace(0.0, t_max, 1001)
        xr = REFERENCES[reference].sample(t_ref)[0]
        ax_x.plot(t_ref, _mm(xr), label="reference $x_r$" if col == 0 else None, zorder=3, **REF_STYLE)
        for preset, rate, color, style in cases:
            r = _find(
                rows, controller=controller, preset=preset, plant="C", reference=reference, rate_hz=rate
            )
            tr = trajs[r["scenario"]]
            rho = "n/a" if r["spectral_radius"] is None else f"{r['spectral_radius']:.3g}"
            status = f", diverged at {r['divergence_time_s']:.2g} s" if r["diverged"] else ""
            label = f"{preset} gains, {rate:g} Hz: ρ = {rho}{status}"
            ax_x.plot(tr.t_s, _mm(tr.x_m), color=color, linestyle=style, label=label if col == 0 else None)
            _plot_end_marker(ax_x, tr, _mm(tr.x_m), color)
            kpa = tr.pressure_pa / 1e3
            ax_p.plot(tr.t_s, kpa, color=color, linestyle=style, drawstyle="steps-post")
            _plot_end_marker(ax_p, tr, kpa, color)
        ax_x.set_title(reference, loc="left", fontsize=10)
        ax_x.set_ylabel("position $x$ [mm]")
        ax_p.set_ylabel("pressure $P$ [kPa]")
        ax_p.set_xlabel("time $t$ [s]")
        ax_x.set_xlim(0.0, t_max)
    fig.suptitle(title)
    _fig_legend(fig, axes[0, 0], [_stop_marker()], ncol=2)
    return fig


def _write_figures(rows, trajs, fig_dir: Path, fmts, duration: float, stream) -> dict[str, list[Path]]:
    makers: dict[str, Callable[[], Figure]] = {
        "fig02_step_without_ndo": lambda: _fig_tracking(
            rows, trajs, "step", ["ndobc-no-observer"], duration, "Step 15 mm, NDOBC without observer, 100 Hz"
        ),
        "fig03_step_with_ndo": lambda: _fig_tracking(
            rows, trajs, "step", ["ndobc"], duration, "Step 15 mm, NDOBC with observer, 100 Hz"
        ),
        "fig04_step_comparison": lambda: _fig_tracking(
            rows,
            trajs,
            "step",
            ["ndobc", "ndobc-no-observer"],
            duration,
            "Step 15 mm: with against without NDO",
        ),
        "fig05_step_error": lambda: _fig_error(
            rows, trajs, "step", ["ndobc", "ndobc-no-observer"], duration, "Step 15 mm: tracking error"
        ),
        "fig06_sine_without_ndo": lambda: _fig_tracking(
            rows, trajs, "sine", ["ndobc-no-observer"], duration, "Sine, NDOBC without observer, 100 Hz"
        ),
        "fig07_sine_with_ndo": lambda: _fig_tracking(
            rows, trajs, "sine", ["ndobc"], duration, "Sine, NDOBC with observer, 100 Hz"
        ),
        "fig08_sine_comparison": lambda: _fig_tracking(
            rows, trajs, "sine", ["ndobc", "ndobc-no-observer"], duration, "Sine: with against without NDO"
        ),
        "fig09_sine_error": lambda: _fig_error(
            rows, trajs, "sine", ["ndobc", "ndobc-no-observer"], duration, "Sine: tracking error"
        ),
        "fig10a_ndobc_vs_pid_step": lambda: _fig_tracking(
            rows, trajs, "step", ["ndobc", "pid"], duration, "Step 15 mm: NDOBC against PID, 100 Hz"
        ),
        "fig10b_ndobc_vs_pid_sine": lambda: _fig_tracking(
            rows, trajs, "sine", ["ndobc", "pid"], duration, "Sine: NDOBC against PID, 100 Hz"
        ),
        "fig11_pressure_step": lambda: _fig_pressure(rows, trajs, "step", duration, "Pressure, step 15 mm"),
        "fig12_pressure_sine": lambda: _fig_pressure(rows, trajs, "sine", duration, "Pressure, sine"),
        "fig13_disturbance_step": lambda: _fig_disturbance(
            rows, trajs, "step", duration, "Lumped disturbance, step 15 mm (NDOBC with observer)"
        ),
        "fig14_disturbance_sine": lambda: _fig_disturbance(
            rows, trajs, "sine", duration, "Lumped disturbance, sine (NDOBC with observer)"
        ),
        "fig15_100hz_finding": lambda: _fig_finding(
            rows, trajs, "ndobc", duration, "NDOBC with observer, plant C: the seed's gains at 100 Hz"
        ),
        "fig16_100hz_finding_no_observer": lambda: _fig_finding(
            rows,
            trajs,
            "ndobc-no-observer",
            duration,
            "NDOBC without observer, plant C: the seed's gains at 100 Hz",
        ),
    }
    assert list(makers) == list(FIGURES)
    out: dict[str, list[Path]] = {}
    with matplotlib.rc_context(_RC):
        for i, (name, make) in enumerate(makers.items(), 1):
            t0 = time.perf_counter()
            fig = make()
            out[name] = _save(fig, fig_dir, name, fmts)
            _progress(stream, f"[fig {i:2d}/{len(makers)}] {name} ({time.perf_counter() - t0:.2f} s)")
    return out


# ---------------------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------------------
def _metric_definitions() -> str:
    doc = metrics_module.__doc__ or ""
    start = doc.find("Definitions\n-----------")
    end = doc.find(":meth:`TrackingMetrics.to_dict`")
    if start < 0:
        return "See `pm_mujoco/metrics.py`."
    body = doc[start + len("Definitions\n-----------") : end if end > 0 else None].strip("\n")
    lines = []
    for line in body.splitlines():
        if line and not line.startswith(" "):
            lines.append(f"- {line}:")
        elif line.strip():
            lines.append(f"  {line.strip()}")
    return "\n".join(lines)


def _paper_100hz_summary(rows: Sequence[dict]) -> str:
    runs = [r for r in rows if r["preset"] == "paper" and r["rate_hz"] == SEED_RATE_HZ]
    bad = [r for r in runs if r["diverged"]]
    if not runs:
        return "not run"
    if len(bad) == len(runs):
        times = ", ".join(f"{_fmt(r['divergence_time_s'])} s" for r in bad)
        return f"all {len(runs)} runs of those gains at 100 Hz hit the safety stop ({times})"
    return f"{len(bad)} of {len(runs)} runs of those gains at 100 Hz hit the safety stop"


def _fast_status(rows: Sequence[dict], controller: str) -> str:
    fast = [
        r
        for r in rows
        if r["controller"] == controller and r["preset"] == "paper" and r["rate_hz"] == FAST_RATE_HZ
    ]
    bad = [r["reference"] for r in fast if r["diverged"]]
    return "no run diverged" if not bad else f"the {', '.join(bad)} run(s) still diverged"


def _finding_text(rows: Sequence[dict]) -> str:
    out = []
    for c, name in (("ndobc", "With the observer"), ("ndobc-no-observer", "Without the observer")):
        slow = _find(rows, controller=c, preset="paper", plant="C", rate_hz=SEED_RATE_HZ)
        fast = _find(rows, controller=c, preset="paper", plant="C", rate_hz=FAST_RATE_HZ)
        ours = _find(rows, controller=c, preset="100hz", plant="C", rate_hz=SEED_RATE_HZ)
        if not (slow and fast and ours):
            continue
        div = [
            f"{r['reference']} at {_fmt(r['divergence_time_s'])} s"
            for r in rows
            if r["controller"] == c
            and r["preset"] == "paper"
            and r["rate_hz"] == SEED_RATE_HZ
            and r["diverged"]
        ]
        out.append(
            f"{name}, the seed's gains give a sampled-data spectral radius of "
            f"{_fmt(slow['spectral_radius'])} at {SEED_RATE_HZ:g} Hz"
            + (
                f" and the runs hit the safety stop ({', '.join(div)})"
                if div
                else " but the runs did not diverge"
            )
            + f"; at {FAST_RATE_HZ:g} Hz the radius is {_fmt(fast['spectral_radius'])} and "
            + _fast_status(rows, c)
            + "; "
            f"the `100hz` preset at {SEED_RATE_HZ:g} Hz has {_fmt(ours['spectral_radius'])}."
        )
    out.append(
        "The seed's continuous-time design places a closed-loop pole near -886 rad/s, far beyond what a "
        "10 ms zero-order hold can follow; the paper gains therefore need a fast loop, or gains designed for "
        "100 Hz."
    )
    return " ".join(out)


def _observer_text(rows: Sequence[dict]) -> str:
    slow = _find(rows, controller="ndobc", preset="100hz", plant="C", reference="sine", rate_hz=SEED_RATE_HZ)
    fast = _find(rows, controller="ndobc", preset="paper", plant="C", reference="sine", rate_hz=FAST_RATE_HZ)
    if not slow or not fast or slow["observer_error_rms_n"] is None or fast["observer_error_rms_n"] is None:
        return ""
    return (
        "The estimate follows the friction switches and the model error of C1/C2, but on the sine it departs "
        "from `w` where the speed peaks: the observer sees the state only at the samples, while the spring "
        "force changes during each hold (about K(P)*xd*T/2). The gap shrinks at a faster rate: on the "
        f"sine, plant C, ŵ − w RMS is {_fmt(slow['observer_error_rms_n'])} N at {SEED_RATE_HZ:g} Hz "
        f"(`100hz` preset) against {_fmt(fast['observer_error_rms_n'])} N at {FAST_RATE_HZ:g} Hz "
        "(paper gains)."
    )


def _report(rows: list[dict], settings: dict, figures: dict[str, list[Path]], out: Path) -> str:
    s = settings
    t = s["timing_s"]
    presets_txt = "; ".join(
        f"`{name}`: " + ", ".join(f"{k} = {v:g}" for k, v in g.items())
        for name, g in s["ndobc_presets"].items()
    )
    pid_txt = ", ".join(f"{k} = {v:g}" for k, v in s["pid_gains"].items())
    n_seed = sum(r["group"] == "seed" for r in rows)
    n_find = len(rows) - n_seed
    diverged = [r for r in rows if r["diverged"]]
    fig_lines = []
    for name, paths in figures.items():
        links = ", ".join(f"[{p.suffix[1:]}]({p.relative_to(out).as_posix()})" for p in paths)
        fig_lines.append(f"- **{name}**: {FIGURES[name]} ({links})")
    first = {name: paths[0].relative_to(out).as_posix() for name, paths in figures.items()}
    lines = [
        "# pm-mujoco: reproduction of the seed's Section 5",
        "",
        "Seed: *Nonlinear Disturbance Observer Based Robust Tracking Control of Pneumatic Muscle* (2014).",
        f"Generated by `pm-mujoco reproduce` in {t['total']:.3g} s wall-clock "
        f"(rollouts {t['rollouts']:.3g} s, stability analysis {t['stability']:.3g} s, "
        f"figures {t['figures']:.3g} s) on {s['machine']['cpu_count']} CPU(s), "
        f"Python {s['versions']['python']}, MuJoCo {s['versions']['mujoco']}.",
        "",
        "## What was run",
        "",
        f"- **Seed scenarios ({n_seed} runs):** controllers NDOBC with observer and NDOBC without observer "
        "(both the `100hz` preset) and PID, each against plants C, C1 and C2, on the step and the sine; "
        f"{s['control_rate_hz']:g} Hz control. Figures 2-10 of the seed.",
        f"- **The 100 Hz finding ({n_find} runs):** the seed's gains (`paper` preset), with and without the "
        f"observer, on plant C, both references, at {s['control_rate_hz']:g} Hz and at "
        f"{s['fast_rate_hz']:g} Hz, "
        "compared with the `100hz` preset at 100 Hz (the seed-scenario rows on plant C).",
        f"- Every run: {s['duration_s']:g} s simulated, starting {s['initial_state']}; "
        "the true lumped disturbance recorded alongside the observer's estimate.",
        f"- References: step = {s['references']['step']}; sine = {s['references']['sine']}.",
        f"- Runs that hit the safety stop: {len(diverged)}"
        + (
            " (" + ", ".join(f"`{r['scenario']}` at {_fmt(r['divergence_time_s'])} s" for r in diverged) + ")"
            if diverged
            else ""
        )
        + ".",
        "",
        "## Assumptions the seed leaves open",
        "",
        "| question | the seed | here |",
        "|---|---|---|",
        '| friction (the seed\'s only named disturbance) | "Coulomb and viscous friction", no values | '
        f"Coulomb {s['coulomb_friction_n']:g} N (joint `frictionloss`), viscous "
        f"{s['viscous_friction_ns_per_m']:g} N*s/m (joint `damping`); `PlantConfig` parameters |",
        "| observer gains c1, c2 | not given | " + presets_txt + " (`controllers/presets.py`; c1 in N/m, "
        "c2 in N*s/m, observer time constant M/c2) |",
        "| controller gains at 100 Hz | K = 700 N*s/m, Kp = 500 N/m | "
        + _paper_100hz_summary(rows)
        + " (see the finding below); the seed scenarios use the `100hz` preset |",
        f"| PID gains | not given | {pid_txt} (kp in Pa/m, ki in Pa/(m*s), kd in Pa*s/m) |",
        "| which set the plant uses, which the controller | Table 1 gives C, C1 = 0.9*C, C2 = 1.1*C | "
        f"the controller's model is always set {s['controller_model']}; the plant is C, C1 or C2 "
        "(all six coefficients scaled together) |",
        "| inflation against deflation damping | one B set | the same B for both |",
        '| control rate | "simulation interval 10 ms" | the controller samples at '
        f"{s['control_rate_hz']:g} Hz and holds its pressure (zero-order hold); the observer is "
        "integrated by forward Euler at that rate |",
        f"| physics step | not given (MATLAB/Simulink) | {s['timestep_s'] * 1e3:g} ms, MuJoCo "
        f"{s['integrator']} |",
        f"| pressure limits, valve | not given | applied pressure clamped to "
        f"{s['pressure_min_pa'] / 1e3:g}..{s['pressure_max_pa'] / 1e3:g} kPa; valve lag "
        f"{s['valve_time_constant_s']:g} s (pressure follows the command); tension-only "
        f"{'on' if s['tension_only'] else 'off'} |",
        f"| initial state | not given | {s['initial_state']}; observer estimate 0 at t = 0 |",
        "| failure | not discussed | a run that reaches an end stop (within 0.5 mm of -10 mm / +50 mm), goes "
        "non-finite or triggers a MuJoCo warning is stopped and reported as diverged (a rig's safety stop); "
        "its metrics are left empty |",
        f"| metrics window | not given | t >= {s['t_start_s']:g} s |",
        "",
        "The *true lumped disturbance* `w` [N] is what the controller's model (set C) does not explain: "
        "the plant's muscle force minus the model's at the same pressure and state, plus viscous and Coulomb "
        "friction and any end-stop force (`run_closed_loop(record_true_disturbance=True)`). The observer is "
        "designed so that `d(w_hat)/dt = (c2/M)*(w - w_hat)`.",
        "",
        "The *spectral radius* is that of the closed loop linearised over one control period at a constant "
        f"{s['stability_reference_m'] * 1e3:g} mm reference, on the row's plant and rate, with Coulomb "
        "friction left out (`pm_mujoco.stability.sampled_data_stability`): below 1 the sampled-data loop "
        "is locally stable.",
        "",
        "## Headline",
        "",
        headline_markdown(rows),
        "",
        f"![NDOBC with and without observer, sine]({first.get('fig08_sine_comparison', '')})",
        "",
        f"![The 100 Hz finding]({first.get('fig15_100hz_finding', '')})",
        "",
        "## The 100 Hz finding",
        "",
        _finding_text(rows),
        "",
        "Figures: "
        + ", ".join(
            f"[{n}]({first[n]})"
            for n in ("fig15_100hz_finding", "fig16_100hz_finding_no_observer")
            if n in first
        )
        + ".",
        "",
        "## What the seed claims but does not show",
        "",
        "- **Control effort:** the pressure of every run, "
        + ", ".join(
            f"[{n}]({first[n]})" for n in ("fig11_pressure_step", "fig12_pressure_sine") if n in first
        )
        + "; the table gives its range and RMS rate over the window.",
        "- **The observer's estimate against the true lumped disturbance:** "
        + ", ".join(
            f"[{n}]({first[n]})" for n in ("fig13_disturbance_step", "fig14_disturbance_sine") if n in first
        )
        + "; column `ŵ − w RMS`. "
        + _observer_text(rows),
        "",
        "## Metrics of every scenario",
        "",
        "Also as [metrics.csv](metrics.csv) and [metrics.json](metrics.json) (fields documented in its "
        "`fields` object). Numbers to 4 significant digits; — = not applicable (not a step, or diverged).",
        "",
        metrics_markdown(rows),
        "",
        "Metric definitions (`pm_mujoco/metrics.py`), over the window W = samples with t >= t_start_s:",
        "",
        _metric_definitions(),
        "",
        "## Figures",
        "",
        "Reference dashed black; plants C, C1, C2 in blue, orange, green; solid = NDOBC with observer, "
        "dash-dot = without observer, dotted = PID; x = where a run hit the safety stop.",
        "",
        *fig_lines,
        "",
        "## Settings",
        "",
        "```json",
        json.dumps({k: v for k, v in s.items() if k != "plants"}, indent=2),
        "```",
        "",
    ]
    return "\n".join(lines)
