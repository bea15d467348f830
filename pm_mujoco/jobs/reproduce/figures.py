"""The figures of ``pm-mujoco reproduce``: the seed's Figures 2-10 and the extras.

Every figure is drawn in the style of :mod:`pm_mujoco.views.style` with its helpers and saved
by :func:`pm_mujoco.views.style.save_figure`. Colours: plants C, C1, C2 in blue, orange, green;
line style: solid = NDOBC with observer, dash-dot = without, dotted = PID; reference dashed
black; ``x`` = where a run hit the safety stop. Units: time [s], position and error [mm],
pressure [kPa], disturbance [N].
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TextIO

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from controllers.names import display_name
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.jobs.reproduce.running import find_row, progress
from pm_mujoco.jobs.reproduce.scenarios import (
    CONTROLLERS,
    FAST_RATE_HZ,
    PLANTS,
    REALISTIC_CONTROLLERS,
    REFERENCES,
    SEED_RATE_HZ,
    T_START_S,
)
from pm_mujoco.sim.rollout import Trajectory
from pm_mujoco.views.style import (
    FIGURE_WIDTH_IN,
    LABELS,
    PALETTE,
    REFERENCE_STYLE,
    figure_legend,
    kpa,
    mark_stop,
    mm,
    new_figure,
    plot_reference,
    save_figure,
    shade_before_window,
    stop_handle,
    style,
    window_handle,
    window_ylim,
)

__all__ = ["FIGURES", "FIGURE_HEIGHT_IN", "FORMATS", "PLANT_COLORS", "TRANSIENT_S", "check_formats", "write_figures"]

#: Figure output formats accepted.
FORMATS = ("png", "svg", "pdf")
#: Default figure height [in] (the width is :data:`pm_mujoco.views.style.FIGURE_WIDTH_IN`).
FIGURE_HEIGHT_IN = 4.5
#: Colour of each plant.
PLANT_COLORS = dict(zip(PLANTS, PALETTE, strict=False))
#: Length of the transient panel of the error figures and of the step inset [s].
TRANSIENT_S = 0.5

_LINESTYLE = {"ndobc": "-", "ndobc-no-observer": "-.", "pid": ":", "pid-plain": (0, (5, 2, 1, 2))}
#: The 100 Hz finding's cases: (preset, rate [Hz], colour).
_FINDING_CASES = (
    ("paper", SEED_RATE_HZ, PALETTE[3]),
    ("paper", FAST_RATE_HZ, PALETTE[4]),
    ("100hz", SEED_RATE_HZ, PALETTE[0]),
)

Rows = Sequence[dict]
Trajectories = dict[str, Trajectory]


def check_formats(formats: Iterable[str] | str) -> tuple[str, ...]:
    """The figure formats, lower case, without repeats; a comma-separated string works too.

    Raises
    ------
    ValueError
        Naming ``formats``: an unknown format, or none.
    """
    if isinstance(formats, str):
        formats = formats.split(",")
    out = []
    for f in formats:
        f = str(f).strip().lower().lstrip(".")
        if f not in FORMATS:
            raise ParameterError("formats", f"each must be one of {', '.join(FORMATS)}, got {f!r}")
        if f not in out:
            out.append(f)
    if not out:
        raise ParameterError("formats", "give at least one of " + ", ".join(FORMATS))
    return tuple(out)


def _seed_traj(
    rows: Rows, trajs: Trajectories, controller: str, plant: str, reference: str, group: str = "seed"
) -> Trajectory:
    r = find_row(rows, group=group, controller=controller, plant=plant, reference=reference)
    return trajs[r["scenario"]]


def _key_legend(fig: Figure, controllers: Sequence[str], extra=(), reference: bool = True) -> None:
    """One legend below the axes: the reference, a colour per plant, a line style per controller."""
    handles = [Line2D([], [], label="reference $x_r$", **REFERENCE_STYLE)] if reference else []
    handles += [Line2D([], [], color=PLANT_COLORS[p], label=f"plant {p}") for p in PLANTS]
    if len(controllers) > 1:
        handles += [Line2D([], [], color="0.35", linestyle=_LINESTYLE[c], label=display_name(c)) for c in controllers]
    figure_legend(fig, [*handles, *extra], ncol=4)


def _extra_handles(trajectories) -> list:
    """The legend entries of the window shading and, if a run diverged, of the safety stop."""
    return [window_handle(T_START_S)] + ([stop_handle()] if any(tr.diverged for tr in trajectories) else [])


def _error_axis(ax, series) -> None:
    """Zero line, shading before the metrics window, y zoomed to the window."""
    ax.axhline(0.0, color="black", linewidth=0.8)
    shade_before_window(ax, 0.0, T_START_S)
    window_ylim(ax, series, T_START_S)


def _plot_tracking(ax_pos, ax_err, items, duration_s: float, title: str) -> None:
    """Position (with reference) on top, error below; ``items`` = [(traj, label, color, linestyle)]."""
    t_ref = np.linspace(0.0, duration_s, max(2001, int(duration_s * 200) + 1))
    plot_reference(ax_pos, t_ref, items[0][0].reference.sample(t_ref)[0])
    err_series = []
    for traj, label, color, linestyle in items:
        ax_pos.plot(traj.t_s, mm(traj.x_m), color=color, linestyle=linestyle, label=label)
        mark_stop(ax_pos, traj.t_s, mm(traj.x_m), color, traj.diverged)
        e = mm(traj.error_m)
        ax_err.plot(traj.t_s, e, color=color, linestyle=linestyle, label=label)
        mark_stop(ax_err, traj.t_s, e, color, traj.diverged)
        err_series.append((traj.t_s, e))
    ax_pos.set_ylabel(LABELS["position"])
    ax_pos.set_title(title)
    _error_axis(ax_err, err_series)
    ax_err.set_ylabel(LABELS["error"])
    ax_err.set_xlabel(LABELS["time"])
    ax_pos.set_xlim(0.0, duration_s)


def _transient_inset(ax, items) -> None:
    """Zoom on the first TRANSIENT_S of a step, in the empty lower right of the position axes."""
    inset = ax.inset_axes([0.47, 0.22, 0.5, 0.36])
    t_ref = np.linspace(0.0, TRANSIENT_S, 501)
    plot_reference(inset, t_ref, items[0][0].reference.sample(t_ref)[0], label=None)
    for traj, _, color, linestyle in items:
        keep = traj.t_s <= TRANSIENT_S + 1e-9
        inset.plot(traj.t_s[keep], mm(traj.x_m[keep]), color=color, linestyle=linestyle)
    inset.set_xlim(0.0, TRANSIENT_S)
    inset.set_xlabel(f"t [s], first {TRANSIENT_S:g} s", fontsize=9, labelpad=1)
    inset.set_ylabel("x [mm]", fontsize=9, labelpad=1)
    inset.tick_params(labelsize=9)


def _fig_tracking(
    rows: Rows, trajs: Trajectories, duration_s: float, title: str, reference: str, controllers, group: str = "seed"
) -> Figure:
    fig, axes = new_figure(FIGURE_WIDTH_IN, FIGURE_HEIGHT_IN, 2, height_ratios=[2, 1])
    items = []
    for c in controllers:
        for p in PLANTS:
            linestyle = _LINESTYLE[c] if len(controllers) > 1 else "-"
            items.append(
                (
                    _seed_traj(rows, trajs, c, p, reference, group),
                    f"{display_name(c)}, plant {p}",
                    PLANT_COLORS[p],
                    linestyle,
                )
            )
    _plot_tracking(axes[0, 0], axes[1, 0], items, duration_s, title)
    if reference == "step":
        _transient_inset(axes[0, 0], items)
    _key_legend(fig, controllers, _extra_handles(it[0] for it in items))
    return fig


def _fig_error(rows: Rows, trajs: Trajectories, duration_s: float, title: str, reference: str, controllers) -> Figure:
    fig, axes = new_figure(FIGURE_WIDTH_IN, FIGURE_HEIGHT_IN, 2, sharex=False, title=title)
    top, bottom = axes[0, 0], axes[1, 0]
    series, runs = [], []
    for c in controllers:
        for p in PLANTS:
            tr = _seed_traj(rows, trajs, c, p, reference)
            runs.append(tr)
            e = mm(tr.error_m)
            series.append((tr.t_s, e))
            for ax in (top, bottom):
                ax.plot(
                    tr.t_s, e, color=PLANT_COLORS[p], linestyle=_LINESTYLE[c], label=f"{display_name(c)}, plant {p}"
                )
                mark_stop(ax, tr.t_s, e, PLANT_COLORS[p], tr.diverged)
    t_first = min(TRANSIENT_S, duration_s)
    top.set_title(f"transient, first {t_first:g} s", loc="left", fontsize=9)
    top.axhline(0.0, color="black", linewidth=0.8)
    top.set_xlim(0.0, t_first)
    bottom.set_title("whole run, y zoomed to the metrics window", loc="left", fontsize=9)
    _error_axis(bottom, series)
    bottom.set_xlim(0.0, duration_s)
    for ax in (top, bottom):
        ax.set_ylabel(LABELS["error"])
        ax.set_xlabel(LABELS["time"])
    _key_legend(fig, controllers, _extra_handles(runs), reference=False)
    return fig


def _fig_pressure(
    rows: Rows, trajs: Trajectories, duration_s: float, title: str, reference: str, group: str = "seed"
) -> Figure:
    fig, axes = new_figure(FIGURE_WIDTH_IN, 8.0, len(CONTROLLERS), title=title)
    for ax, c in zip(axes[:, 0], CONTROLLERS, strict=True):
        for p in PLANTS:
            tr = _seed_traj(rows, trajs, c, p, reference, group)
            ax.plot(tr.t_s, kpa(tr.pressure_pa), color=PLANT_COLORS[p], drawstyle="steps-post", label=f"plant {p}")
            mark_stop(ax, tr.t_s, kpa(tr.pressure_pa), PLANT_COLORS[p], tr.diverged)
        ax.set_title(display_name(c), loc="left", fontsize=10)
        ax.set_ylabel(LABELS["pressure"])
    axes[-1, 0].set_xlabel(LABELS["time"])
    axes[0, 0].set_xlim(0.0, duration_s)
    _key_legend(fig, ["ndobc"], reference=False)
    return fig


def _fig_disturbance(
    rows: Rows, trajs: Trajectories, duration_s: float, title: str, reference: str, group: str = "seed"
) -> Figure:
    fig, axes = new_figure(FIGURE_WIDTH_IN, 6.5, 3, title=title)
    estimate = "rig estimator's" if group == "rig" else "observer"
    for ax, p in zip(axes[:, 0], PLANTS, strict=True):
        tr = _seed_traj(rows, trajs, "ndobc", p, reference, group)
        ax.plot(
            tr.t_s,
            tr.disturbance_estimate_n,
            color=PLANT_COLORS[p],
            linewidth=2.6,
            alpha=0.75,
            label=estimate + r" estimate $\hat w$",
        )
        ax.plot(tr.t_s, tr.disturbance_true_n, color="black", linewidth=0.9, label="true $w$ (simulation)")
        ax.set_title(f"plant {p} (controller model C)", loc="left", fontsize=10)
        ax.set_ylabel("disturbance [N]")
        window_ylim(ax, [(tr.t_s, tr.disturbance_true_n), (tr.t_s, tr.disturbance_estimate_n)], 0.05, pad=0.1)
        ax.legend(loc="best", ncol=2)
    axes[-1, 0].set_xlabel(LABELS["time"])
    axes[0, 0].set_xlim(0.0, duration_s)
    return fig


def _fig_finding(rows: Rows, trajs: Trajectories, duration_s: float, title: str, controller: str) -> Figure:
    fig, axes = new_figure(FIGURE_WIDTH_IN, 5.5, 2, 2, title=title)
    t_max = min(1.0, duration_s)
    t_ref = np.linspace(0.0, t_max, 1001)
    for col, reference in enumerate(REFERENCES):
        ax_x, ax_p = axes[0, col], axes[1, col]
        plot_reference(
            ax_x, t_ref, REFERENCES[reference].sample(t_ref)[0], label="reference $x_r$" if col == 0 else None
        )
        for preset, rate, color in _FINDING_CASES:
            r = find_row(rows, controller=controller, preset=preset, plant="C", reference=reference, rate_hz=rate)
            tr = trajs[r["scenario"]]
            rho = "n/a" if r["spectral_radius"] is None else f"{r['spectral_radius']:.3g}"
            status = f", diverged at {r['divergence_time_s']:.2g} s" if r["diverged"] else ""
            label = f"{preset} gains, {rate:g} Hz: ρ = {rho}{status}"
            ax_x.plot(tr.t_s, mm(tr.x_m), color=color, label=label if col == 0 else None)
            mark_stop(ax_x, tr.t_s, mm(tr.x_m), color, tr.diverged)
            ax_p.plot(tr.t_s, kpa(tr.pressure_pa), color=color, drawstyle="steps-post")
            mark_stop(ax_p, tr.t_s, kpa(tr.pressure_pa), color, tr.diverged)
        ax_x.set_title(reference, loc="left", fontsize=10)
        ax_x.set_ylabel(LABELS["position"])
        ax_p.set_ylabel(LABELS["pressure"])
        ax_p.set_xlabel(LABELS["time"])
        ax_x.set_xlim(0.0, t_max)
    figure_legend(fig, [*axes[0, 0].get_legend_handles_labels()[0], stop_handle()], ncol=2)
    return fig


def _fig_realistic(rows: Rows, trajs: Trajectories, duration_s: float, title: str, reference: str) -> Figure:
    """The realistic group: tracking error (top) and chamber pressure (bottom) per controller, plants in colour."""
    fig, axes = new_figure(FIGURE_WIDTH_IN, 5.5, 2, len(REALISTIC_CONTROLLERS), title=title)
    runs = []
    for col, c in enumerate(REALISTIC_CONTROLLERS):
        ax_e, ax_p = axes[0, col], axes[1, col]
        series = []
        for p in PLANTS:
            tr = _seed_traj(rows, trajs, c, p, reference, "realistic")
            runs.append(tr)
            e = mm(tr.error_m)
            series.append((tr.t_s, e))
            ax_e.plot(tr.t_s, e, color=PLANT_COLORS[p], label=f"plant {p}")
            mark_stop(ax_e, tr.t_s, e, PLANT_COLORS[p], tr.diverged)
            if tr.chamber_pressure_pa is not None:
                pc = kpa(tr.chamber_pressure_pa)
                ax_p.plot(tr.t_s, pc, color=PLANT_COLORS[p], label=f"plant {p}")
                mark_stop(ax_p, tr.t_s, pc, PLANT_COLORS[p], tr.diverged)
        _error_axis(ax_e, series)
        ax_e.set_title(display_name(c), loc="left", fontsize=10)
        ax_p.set_xlabel(LABELS["time"])
        for ax in (ax_e, ax_p):
            ax.set_xlim(0.0, max(tr.t_s[-1] for tr in runs))
        if col == 0:
            ax_e.set_ylabel(LABELS["error"])
            ax_p.set_ylabel("chamber pressure, gauge [kPa]")
    _key_legend(fig, ["ndobc"], _extra_handles(runs), reference=False)
    return fig


def _fig_measured(rows: Rows, trajs: Trajectories, duration_s: float, title: str, reference: str) -> Figure:
    """The rig NDOBC: true against measured position (delayed, noisy, quantised), per plant."""
    fig, axes = new_figure(FIGURE_WIDTH_IN, 6.5, 3, title=title)
    t_max = min(2.0, duration_s)
    for ax, p in zip(axes[:, 0], PLANTS, strict=True):
        tr = _seed_traj(rows, trajs, "ndobc", p, reference, "rig")
        keep = tr.t_s <= t_max + 1e-9
        t_ref = np.linspace(0.0, t_max, 1001)
        plot_reference(ax, t_ref, tr.reference.sample(t_ref)[0])
        if tr.x_measured_m is not None:
            ax.plot(
                tr.t_s[keep],
                mm(tr.x_measured_m[keep]),
                color="0.45",
                linestyle="none",
                marker=".",
                markersize=3,
                label="measured (1 sample late, 5 um noise, 10 um encoder)",
            )
        ax.plot(tr.t_s[keep], mm(tr.x_m[keep]), color=PLANT_COLORS[p], label="true position (simulation)")
        ax.set_title(f"plant {p}", loc="left", fontsize=10)
        ax.set_ylabel(LABELS["position"])
        ax.legend(loc="lower right", fontsize=8)
    axes[-1, 0].set_xlabel(LABELS["time"])
    axes[0, 0].set_xlim(0.0, t_max)
    return fig


#: Figure names and captions, in order (seed figure numbers where they match one).
FIGURES: dict[str, str] = {
    "fig02_step_without_ndo": "Fig. 2: step tracking without the observer (NDOBC `100hz`, 100 Hz), plants C, C1, C2",
    "fig03_step_with_ndo": "Fig. 3: step tracking with the observer",
    "fig04_step_comparison": "Fig. 4: step tracking with against without the observer",
    "fig05_step_error": "Fig. 5: step tracking error, with and without the observer",
    "fig06_sine_without_ndo": "Fig. 6: sine tracking without the observer",
    "fig07_sine_with_ndo": "Fig. 7: sine tracking with the observer",
    "fig08_sine_comparison": "Fig. 8: sine tracking with against without the observer",
    "fig09_sine_error": "Fig. 9: sine tracking error, with and without the observer",
    "fig10a_ndobc_vs_pid_step": "Fig. 10 (step): NDOBC against the PID with the model feedforward and the plain PID",
    "fig10b_ndobc_vs_pid_sine": "Fig. 10 (sine): NDOBC against both PIDs",
    "fig11_pressure_step": "Not in the seed: pressure (control effort) of every step run",
    "fig12_pressure_sine": "Not in the seed: pressure (control effort) of every sine run",
    "fig13_disturbance_step": "Not in the seed: observer estimate against the true lumped disturbance, step",
    "fig14_disturbance_sine": "Not in the seed: observer estimate against the true lumped disturbance, sine",
    "fig15_100hz_finding": "The 100 Hz finding, NDOBC with observer: paper gains at 100 Hz and 1 kHz "
    "against the `100hz` preset (plant C)",
    "fig16_100hz_finding_no_observer": "The 100 Hz finding, NDOBC without observer",
    "fig17_rig_step_comparison": "The rig profile: step tracking of NDOBC and both PIDs (`rig` presets)",
    "fig18_rig_sine_comparison": "The rig profile: sine tracking of NDOBC and both PIDs",
    "fig19_rig_measured_position": "The rig profile: what the controller measures against the true position "
    "(rig NDOBC, sine, first 2 s)",
    "fig20_rig_disturbance_sine": "The rig profile: the estimator's disturbance estimate against the true lumped "
    "disturbance (rig NDOBC, sine)",
    "fig21_rig_pressure_sine": "The rig profile: pressure of every sine run",
    "fig22_realistic_step": "Realistic physics (regulator, valve, chamber, force hysteresis): step tracking error "
    "and chamber pressure of NDOBC, the fair PID and ADRC (`rig` presets on the rig profile)",
    "fig23_realistic_sine": "Realistic physics: sine tracking error and chamber pressure",
}

_WITH_WITHOUT = ("ndobc", "ndobc-no-observer")
_NO_NDO, _NDO, _VS_PID = ("ndobc-no-observer",), ("ndobc",), ("ndobc", "pid", "pid-plain")
#: name -> (figure function, title, the function's last arguments), in the order of FIGURES.
_MAKERS: dict[str, tuple[Callable[..., Figure], str, tuple]] = {
    "fig02_step_without_ndo": (_fig_tracking, "Step 15 mm, NDOBC without observer, 100 Hz", ("step", _NO_NDO)),
    "fig03_step_with_ndo": (_fig_tracking, "Step 15 mm, NDOBC with observer, 100 Hz", ("step", _NDO)),
    "fig04_step_comparison": (_fig_tracking, "Step 15 mm: with against without the observer", ("step", _WITH_WITHOUT)),
    "fig05_step_error": (_fig_error, "Step 15 mm: tracking error", ("step", _WITH_WITHOUT)),
    "fig06_sine_without_ndo": (_fig_tracking, "Sine, NDOBC without observer, 100 Hz", ("sine", _NO_NDO)),
    "fig07_sine_with_ndo": (_fig_tracking, "Sine, NDOBC with observer, 100 Hz", ("sine", _NDO)),
    "fig08_sine_comparison": (_fig_tracking, "Sine: with against without the observer", ("sine", _WITH_WITHOUT)),
    "fig09_sine_error": (_fig_error, "Sine: tracking error", ("sine", _WITH_WITHOUT)),
    "fig10a_ndobc_vs_pid_step": (_fig_tracking, "Step 15 mm: NDOBC against both PIDs, 100 Hz", ("step", _VS_PID)),
    "fig10b_ndobc_vs_pid_sine": (_fig_tracking, "Sine: NDOBC against both PIDs, 100 Hz", ("sine", _VS_PID)),
    "fig11_pressure_step": (_fig_pressure, "Pressure, step 15 mm", ("step",)),
    "fig12_pressure_sine": (_fig_pressure, "Pressure, sine", ("sine",)),
    "fig13_disturbance_step": (_fig_disturbance, "Lumped disturbance, step 15 mm (NDOBC with observer)", ("step",)),
    "fig14_disturbance_sine": (_fig_disturbance, "Lumped disturbance, sine (NDOBC with observer)", ("sine",)),
    "fig15_100hz_finding": (_fig_finding, "NDOBC with observer, plant C: the seed's gains at 100 Hz", ("ndobc",)),
    "fig16_100hz_finding_no_observer": (
        _fig_finding,
        "NDOBC without observer, plant C: the seed's gains at 100 Hz",
        ("ndobc-no-observer",),
    ),
    "fig17_rig_step_comparison": (
        _fig_tracking,
        "Rig profile, step 15 mm: NDOBC against both PIDs",
        ("step", _VS_PID, "rig"),
    ),
    "fig18_rig_sine_comparison": (
        _fig_tracking,
        "Rig profile, sine: NDOBC against both PIDs",
        ("sine", _VS_PID, "rig"),
    ),
    "fig19_rig_measured_position": (_fig_measured, "Rig profile, sine: measured against true position", ("sine",)),
    "fig20_rig_disturbance_sine": (
        _fig_disturbance,
        "Rig profile, sine: lumped disturbance (rig NDOBC)",
        ("sine", "rig"),
    ),
    "fig21_rig_pressure_sine": (_fig_pressure, "Rig profile, pressure, sine", ("sine", "rig")),
    "fig22_realistic_step": (_fig_realistic, "Realistic physics, rig profile and rig presets, step 15 mm", ("step",)),
    "fig23_realistic_sine": (_fig_realistic, "Realistic physics, rig profile and rig presets, sine", ("sine",)),
}
assert list(_MAKERS) == list(FIGURES)


def write_figures(
    rows: Rows,
    trajectories: Trajectories,
    fig_dir: Path,
    formats: Sequence[str],
    duration_s: float,
    stream: TextIO | None = None,
    before_each: Callable[[], None] | None = None,
) -> dict[str, list[Path]]:
    """Draw every figure of :data:`FIGURES` and save it into ``fig_dir`` in every format.

    Parameters
    ----------
    rows, trajectories
        What :func:`pm_mujoco.jobs.reproduce.running.run_scenarios` returns.
    fig_dir : Path
        Existing folder; files ``<name>.<format>``.
    formats : sequence of str
        Checked formats (``png``, ``svg``, ``pdf``).
    duration_s : float
        Simulated time of the runs [s] (the time axes).
    stream : file-like, optional
        Progress, one line per figure.
    before_each : callable, optional
        Called before each figure (it may raise to stop, e.g. on a signal).

    Returns
    -------
    dict of str to list of Path
        Figure name -> its files, one per format.
    """
    out: dict[str, list[Path]] = {}
    with style():
        for i, (name, (make, title, args)) in enumerate(_MAKERS.items(), 1):
            if before_each is not None:
                before_each()
            t0 = time.perf_counter()
            fig = make(rows, trajectories, duration_s, title, *args)
            out[name] = [save_figure(fig, fig_dir / f"{name}.{f}") for f in formats]
            progress(stream, f"[fig {i:2d}/{len(_MAKERS)}] {name} ({time.perf_counter() - t0:.2f} s)")
    return out
