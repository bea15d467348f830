"""Reproduce the seed's Section 5 headless: every scenario, Figures 2-10, the extras, a report.

:func:`reproduce` runs (:mod:`~pm_mujoco.jobs.reproduce.running`) the scenarios of
:mod:`~pm_mujoco.jobs.reproduce.scenarios`:

* the **seed scenarios**: controllers ``ndobc`` and ``ndobc-no-observer`` (both with the
  ``100hz`` preset) and ``pid`` (``PID_GAINS``), against plants ``C``, ``C1`` and ``C2``, on
  the 15 mm step and the sine ``0.015*sin(3t) + 0.015`` m; 100 Hz control, the controller's
  model always set C;
* the **100 Hz finding**: the ``paper`` preset (the seed's ``K = 700``, ``Kp = 500``; with and
  without the observer) at 100 Hz and at 1 kHz on plant C, both references, next to the
  ``100hz`` preset at 100 Hz (the seed-scenario rows on plant C);
* the **rig scenarios**, the **realistic physics** (the rig presets of NDOBC, the fair PID
  and ADRC on a regulated chamber with force hysteresis) and **friction in the controller's
  model** (NDOBC and the fair PID on the sine with ``friction=True``);

records every run with the true lumped disturbance, computes the metrics of
:mod:`pm_mujoco.core.metrics` over ``t >= 1 s`` and the sampled-data spectral radius of every
(controller, plant, rate) of :mod:`pm_mujoco.design.stability`, and writes into ``out_dir``::

    REPORT.md            what was run, the seed's open assumptions, the tables, figure links
    metrics.md           the metrics table (Markdown), one row per scenario
    metrics.csv          the same rows (CSV; gains as a JSON string)
    metrics.json         {"settings": {...}, "fields": {...}, "rows": [...]}
    figures/<name>.png   each figure of FIGURES, in every requested format (png, svg, pdf)
    timing.json          every wall-clock time of the job (the one file that depends on them)
    checkpoint/          manifest.json and chunks/: the runs, one chunk per group of scenarios

The scenarios run in groups that share a batch (controller, preset, rate); each finished group
is saved at once in ``checkpoint/`` (:mod:`pm_mujoco.jobs.checkpoint`). A job stopped by a signal
(:class:`~pm_mujoco.jobs.checkpoint.StopOnSignals`) keeps the finished groups, and
``reproduce(..., resume=True)`` runs only the others: every file but ``timing.json`` is then
byte for byte that of an uninterrupted job.

The JSON row fields are documented in :mod:`pm_mujoco.jobs.reproduce.running` (and in
``metrics.json`` itself, as ``"fields"``). The modules: ``scenarios`` (what is run),
``running`` (running it, the rows), ``tables`` (metrics tables, headline), ``figures``,
``report`` (``REPORT.md``).
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import matplotlib
import mujoco
import numpy as np

import controllers.presets as presets
from pm_mujoco.cli.common import prepare_out
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.design.margins import format_table
from pm_mujoco.design.margins import margins as compute_margins
from pm_mujoco.jobs.checkpoint import StopOnSignals, atomic_write_bytes
from pm_mujoco.jobs.reproduce.figures import FIGURES, check_formats, write_figures
from pm_mujoco.jobs.reproduce.report import report_markdown
from pm_mujoco.jobs.reproduce.running import (
    METRIC_FIELDS,
    ROW_FIELDS,
    check_base_config,
    check_duration,
    progress,
    run_scenarios,
)
from pm_mujoco.jobs.reproduce.scenarios import (
    CONTROLLER_MODEL,
    FAST_RATE_HZ,
    PLANTS,
    REALISTIC_DURATION_S,
    REFERENCES,
    SEED_RATE_HZ,
    STABILITY_REFERENCE_M,
    T_START_S,
    scenarios,
)
from pm_mujoco.jobs.reproduce.tables import TABLE_COLUMNS, headline_markdown, public_rows, write_tables
from pm_mujoco.sim.rollout import Trajectory

__all__ = [
    "CHECKPOINT_DIR",
    "FIGURES",
    "METRIC_FIELDS",
    "ROW_FIELDS",
    "TABLE_COLUMNS",
    "ReproduceSummary",
    "headline_markdown",
    "reproduce",
    "scenarios",
]


#: The checkpoint folder inside ``out_dir``: ``manifest.json`` and one chunk per group of scenarios.
CHECKPOINT_DIR = "checkpoint"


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
        The JSON rows (see :mod:`pm_mujoco.jobs.reproduce.running`).
    settings : dict
        The JSON ``settings`` object.
    elapsed_s : float
        Wall-clock time of the whole job [s].
    timing : dict
        What ``timing.json`` holds: every wall-clock time of the job [s].
    trajectories : dict of str to Trajectory
        Every run, keyed by :attr:`~pm_mujoco.jobs.reproduce.scenarios.Scenario.id`.
    margins_table : str or None
        The Markdown table of the robustness margins (``None`` with ``margins=False``).
    table_rows : list of dict
        The rows as the tables use them (with their private ``_metrics``, which tell a step
        that never settled from one without a settling time).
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
    timing: dict = field(default_factory=dict)
    margins_table: str | None = None
    table_rows: list[dict] = field(repr=False, default_factory=list)

    @property
    def files(self) -> list[Path]:
        """Every file written."""
        figs = [p for paths in self.figures.values() for p in paths]
        return [self.report, self.table_md, self.table_csv, self.table_json, self.out_dir / "timing.json", *figs]


def reproduce(
    out_dir: str | Path = "results",
    duration_s: float = 10.0,
    *,
    formats: Sequence[str] | str = ("png", "svg"),
    quiet: bool = False,
    stream: TextIO | None = None,
    base_config: PlantConfig | None = None,
    resume: bool = False,
    stop: StopOnSignals | None = None,
    figures: bool = True,
    margins: bool = True,
    physics: str = "realistic",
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
    resume : bool
        Continue an interrupted job in ``out_dir``: the finished groups of scenarios in
        ``out_dir/checkpoint`` are loaded, the others run (see the module docstring).
    stop : StopOnSignals, optional
        Polled after every control period and between figures; once set,
        :class:`~pm_mujoco.jobs.checkpoint.Interrupted` is raised (finished groups stay on disk).
    figures : bool
        Draw the figures (default); ``False`` writes the tables and the report only.
    margins : bool
        Compute the robustness margins of every shipped preset (:mod:`pm_mujoco.design.margins`, about
        a minute on 2 cores) into ``margins.json`` and ``REPORT.md`` (default).
    physics : str
        The physics profile of the realistic group (``"realistic"``, default, or ``"chamber"``:
        :data:`~pm_mujoco.jobs.reproduce.scenarios.REALISTIC_PHYSICS`); the other groups run on the
        seed's physics.

    Returns
    -------
    ReproduceSummary

    Raises
    ------
    ValueError
        Naming the parameter: duration out of range, unknown format, bad base_config.
    """
    t_job = time.perf_counter()
    duration = check_duration(duration_s)
    fmts = check_formats(formats)
    base = check_base_config(base_config)
    out = Path(out_dir)
    fig_dir = out / "figures"
    n_scenarios = len(scenarios(physics))  # checks physics
    prepare_out(fig_dir, flag="Parameter `out_dir`:")  # after validation: bad options leave nothing
    stream = None if quiet else (stream if stream is not None else sys.stderr)

    progress(stream, f"pm-mujoco reproduce: {n_scenarios} scenarios, {duration:g} s each -> {out}")
    checkpoint = out / CHECKPOINT_DIR
    rows, trajs, timing = run_scenarios(
        duration, base, stream, checkpoint=checkpoint, resume=resume, stop=stop, physics=physics
    )
    t_roll, t_stab = timing["rollouts"], timing["stability"]
    n_groups = len(timing["groups"])

    def check_stop() -> None:  # between figures: the runs are all on disk
        if stop is not None:
            stop.check(kept=n_groups, total=n_groups, directory=checkpoint)

    t0 = time.perf_counter()
    drawn = write_figures(rows, trajs, fig_dir, fmts, duration, stream, before_each=check_stop) if figures else {}
    t_fig = time.perf_counter() - t0
    check_stop()

    t0 = time.perf_counter()
    margins_table = None
    if margins:
        progress(stream, "margins: every shipped preset on C, C1, C2 (delay, valve lag, position noise)")
        margin_rows = compute_margins(progress=lambda line: progress(stream, f"margins: {line}"))
        check_stop()
        margins_table = format_table(margin_rows)
        doc = {"margins": [m.to_dict() for m in margin_rows]}
        atomic_write_bytes(out / "margins.json", (json.dumps(doc, indent=1) + "\n").encode())
    t_margins = time.perf_counter() - t0

    settings = _settings(base, duration, fmts if figures else ())
    settings["realistic_physics"] = physics
    settings["realistic_duration_s"] = min(duration, REALISTIC_DURATION_S)
    table_md, table_csv, table_json = write_tables(out, rows, settings)
    report = out / "REPORT.md"
    report.write_text(report_markdown(rows, settings, drawn, out, margins_table=margins_table))
    elapsed = time.perf_counter() - t_job
    timing_doc = {
        "note": "wall-clock times [s] of this job; every other output file is independent of them",
        "total": round(elapsed, 3),
        "rollouts": round(t_roll, 3),
        "stability": round(t_stab, 3),
        "figures": round(t_fig, 3),
        "margins": round(t_margins, 3),
        "groups": timing["groups"],
    }
    atomic_write_bytes(out / "timing.json", (json.dumps(timing_doc, indent=1) + "\n").encode())
    progress(
        stream,
        f"done: {len(rows)} scenarios, {len(drawn)} figures x {','.join(fmts)} in {elapsed:.1f} s "
        f"(rollouts {t_roll:.1f} s, stability {t_stab:.1f} s, figures {t_fig:.1f} s) -> {report}",
    )
    return ReproduceSummary(
        out_dir=out,
        report=report,
        table_md=table_md,
        table_csv=table_csv,
        table_json=table_json,
        figures=drawn,
        rows=public_rows(rows),
        settings=settings,
        elapsed_s=elapsed,
        timing=timing_doc,
        trajectories=trajs,
        margins_table=margins_table,
        table_rows=list(rows),
    )


def _settings(base: PlantConfig, duration_s: float, fmts: tuple[str, ...]) -> dict:
    """The JSON ``settings`` object: the job's constants, the plant settings, versions, machine."""
    return {
        "duration_s": duration_s,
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
        "rig_presets": {k: dict(v) for k, v in presets.RIG_PRESETS.items()},
        "rig": RIG.as_dict(),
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
