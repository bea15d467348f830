"""Every figure of the package: one style, one way to create and save, the shared helpers.

* **Style.** :data:`STYLE` is the one ``rcParams`` dict; :func:`style` applies it, as a
  context manager, around the creation and the saving of every figure (the global
  ``rcParams`` are never changed). Colours come from :data:`PALETTE` (Okabe-Ito: readable by
  colour-blind readers and in greyscale print).
* **Creation and saving.** :func:`new_figure` builds a :class:`~matplotlib.figure.Figure` on
  the Agg canvas directly, without pyplot, so importing or calling this module never selects
  or changes the matplotlib backend (it works headless and next to an interactive session
  alike). :func:`save_figure` writes PNG at :data:`DPI`, or SVG / PDF without a date and
  with a fixed SVG hash salt, so the same figure gives the same bytes.
* **Helpers** shared by the figures: unit conversions (:func:`mm`, :func:`kpa`), axis
  labels (:data:`LABELS`), the dashed black reference (:func:`plot_reference`), the marks of
  a run that hit the safety stop (:func:`mark_stop`, :func:`mark_divergence`), the shading
  of the time before the metrics window (:func:`shade_before_window`), the zoom of an axis
  to that window (:func:`window_ylim`) and figure legends (:func:`figure_legend`).
* **Figures** of single runs (:func:`plot_trajectory`, :func:`plot_comparison`), of a
  robustness sweep (:func:`plot_sweep_distributions`, :func:`plot_sweep_worst_trajectories`)
  and of a suite comparison (:func:`plot_compare_episodes`). The job figures of
  ``pm-mujoco reproduce`` (:mod:`pm_mujoco.jobs.reproduce.figures`) are built from the helpers.

Units on the figures: time [s], position and error [mm], pressure [kPa], force [N].
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.sim.rollout import Trajectory

if TYPE_CHECKING:
    from pm_mujoco.jobs.compare import Episode
    from pm_mujoco.jobs.sweep import SweepResult

__all__ = [
    "COMPARISON_PANELS",
    "DIVERGED_COLOR",
    "DPI",
    "FIGURE_WIDTH_IN",
    "LABELS",
    "PALETTE",
    "REFERENCE_STYLE",
    "STYLE",
    "VERIFICATION_FLOOR_MM",
    "figure_legend",
    "kpa",
    "mark_divergence",
    "mark_stop",
    "mm",
    "new_figure",
    "plot_compare_episodes",
    "plot_comparison",
    "plot_delay_scan",
    "plot_identification",
    "plot_reference",
    "plot_sweep_distributions",
    "plot_sweep_worst_trajectories",
    "plot_trajectory",
    "save_figure",
    "shade_before_window",
    "stop_handle",
    "style",
    "tuning_verification_figure",
    "window_handle",
    "window_ylim",
]

#: Resolution of saved raster images (and of the figures) [dots per inch].
DPI = 150
#: Width of the single-column figures [in].
FIGURE_WIDTH_IN = 7.0
#: Okabe-Ito colours (blue, orange, bluish green, vermillion, reddish purple, sky blue,
#: yellow); black is kept for the reference.
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442")
#: The one ``rcParams`` style of every figure (applied by :func:`style`).
STYLE = {
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "figure.titlesize": 11,
    "legend.fontsize": 9,
    "legend.framealpha": 0.85,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "lines.linewidth": 1.4,
    "axes.grid": True,
    "axes.prop_cycle": matplotlib.cycler(color=PALETTE),
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "svg.fonttype": "none",
    "svg.hashsalt": "pm-mujoco",
    "pdf.fonttype": 42,
}
#: Axis labels, with units.
LABELS = {
    "time": "time $t$ [s]",
    "position": "position $x$ [mm]",
    "error": "error $e = x - x_r$ [mm]",
    "pressure": "pressure $P$ [kPa]",
    "disturbance": r"disturbance estimate $\hat w$ [N]",
}
#: Line style of the reference ``x_r``.
REFERENCE_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.2}
#: Colour of the divergence line of :func:`plot_trajectory`.
DIVERGED_COLOR = "red"
#: Panels :func:`plot_comparison` can draw, in the order they may be requested.
COMPARISON_PANELS = ("position", "error", "pressure", "disturbance")

_FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
#: Metadata that leaves the date out of vector files (the key differs by backend).
_NO_DATE = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}
_STOP_MARKER = {"marker": "x", "markersize": 8, "markeredgewidth": 2, "linestyle": "none"}
_WINDOW_SHADE = {"color": "0.85", "alpha": 0.5}


# -- style, creation, saving ------------------------------------------------------------------
def style() -> AbstractContextManager:
    """A context manager that applies :data:`STYLE` (``with style(): ...``)."""
    return matplotlib.rc_context(STYLE)


def new_figure(
    width_in: float = FIGURE_WIDTH_IN,
    height_in: float = 4.5,
    nrows: int = 1,
    ncols: int = 1,
    *,
    sharex: bool | str = "col",
    height_ratios: Sequence[float] | None = None,
    title: str | None = None,
) -> tuple[Figure, np.ndarray]:
    """A figure of ``nrows`` x ``ncols`` axes on the Agg canvas, laid out by constrained layout.

    Call it inside :func:`style`: the axes take their grid, fonts and colours from there
    (the tick label size is fixed on the axes, so it survives a later draw outside).

    Parameters
    ----------
    width_in, height_in : float
        Figure size [in].
    nrows, ncols : int
        Grid of axes.
    sharex : bool or str
        As for :meth:`matplotlib.figure.Figure.subplots` (default: share within a column).
    height_ratios : sequence of float, optional
        Relative row heights.
    title : str, optional
        Figure title (``suptitle``).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : numpy.ndarray
        ``(nrows, ncols)`` array of axes.
    """
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    gridspec_kw = {"height_ratios": list(height_ratios)} if height_ratios is not None else None
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False, gridspec_kw=gridspec_kw)
    for ax in axes.flat:
        ax.tick_params(labelsize=STYLE["xtick.labelsize"])
    if title:
        fig.suptitle(title)
    return fig, axes


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Save ``fig`` to ``path``: PNG at :data:`DPI`, or SVG / PDF (no date: same figure, same bytes).

    Raises
    ------
    ValueError
        If the suffix is not ``.png``, ``.svg`` or ``.pdf``.
    OSError
        If the file cannot be written.
    """
    path = Path(path)
    fmt = _FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise ParameterError("path", f"must end with .png, .svg or .pdf, got {str(path)!r}")
    with style():
        fig.savefig(path, format=fmt, dpi=DPI, metadata=_NO_DATE.get(fmt))
    return path


# -- helpers ----------------------------------------------------------------------------------
def mm(values_m) -> np.ndarray:
    """Metres to millimetres."""
    return 1e3 * np.asarray(values_m)


def kpa(values_pa) -> np.ndarray:
    """Pascals to kilopascals."""
    return np.asarray(values_pa) / 1e3


def plot_reference(ax, t_s, xr_m, label: str | None = "reference $x_r$") -> None:
    """The reference ``x_r`` [mm] against ``t`` [s], dashed black, above the runs."""
    ax.plot(t_s, mm(xr_m), label=label, zorder=3, **REFERENCE_STYLE)


def mark_stop(ax, t_s, y, color: str, stopped: bool = True) -> None:
    """An ``x`` at the last sample of a run that hit the safety stop (nothing if not ``stopped``)."""
    if stopped and len(t_s):
        ax.plot(t_s[-1], y[-1], color=color, **_STOP_MARKER)


def stop_handle(label: str = "safety stop (run diverged)") -> Line2D:
    """Legend entry of :func:`mark_stop`."""
    return Line2D([], [], color="0.3", label=label, **_STOP_MARKER)


def divergence_time(traj: Trajectory) -> float:
    """When ``traj`` diverged [s]; its last sample if the time is unknown."""
    t = float(traj.divergence_time_s)
    if not math.isfinite(t):
        t = float(traj.t_s[-1]) if traj.t_s.size else 0.0
    return t


def mark_divergence(axes, t_s: float, color: str = DIVERGED_COLOR, label: str | None = None, row: int = 0) -> None:
    """A vertical line at ``t_s`` on every axis and a "diverged at t=..." annotation on the top one.

    Call it after the data are plotted: the annotation goes on the side of the line with
    more room. ``label`` names the run (the line is then dotted); ``row`` stacks several
    annotations.
    """
    for ax in axes:
        ax.axvline(t_s, color=color, linestyle=":" if label else "-", linewidth=1.2, gid="divergence")
    x0, x1 = axes[0].dataLim.intervalx
    left_room = t_s - x0 > 0.5 * (x1 - x0)
    text = f"diverged at t={t_s:.3f} s" if label is None else f"{label}: diverged at t={t_s:.3f} s"
    axes[0].annotate(
        text,
        xy=(t_s, 1.0),
        xycoords=("data", "axes fraction"),
        xytext=(-4 if left_room else 4, -4 - 12 * row),
        textcoords="offset points",
        ha="right" if left_room else "left",
        va="top",
        color=color,
        fontsize=9,
        gid="divergence-label",
    )


def shade_before_window(ax, t0_s: float, t_start_s: float, label: str | None = None) -> None:
    """Shade ``t0_s <= t < t_start_s``, the time before the metrics window."""
    ax.axvspan(t0_s, t_start_s, linewidth=0, zorder=0, label=label, **_WINDOW_SHADE)


def window_handle(t_start_s: float) -> Patch:
    """Legend entry of :func:`shade_before_window`."""
    return Patch(**_WINDOW_SHADE, label=f"t < {t_start_s:g} s (not in metrics)")


def window_ylim(
    ax, series: Iterable[tuple[np.ndarray, np.ndarray]], t_start_s: float, pad: float = 0.15, symmetric: bool = False
) -> None:
    """Scale y to the finite data with ``t >= t_start_s`` (the transient before may be clipped).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    series : iterable of (t, y)
        The plotted data, time [s] and value (the axis unit).
    t_start_s : float
        Start of the window [s].
    pad : float
        Margin: a fraction of the data span, or with ``symmetric`` of the largest ``|y|``.
    symmetric : bool
        Limits ``+-(1 + pad) * max|y|`` around 0 (for errors).
    """
    vals = [np.asarray(y)[(np.asarray(t) >= t_start_s) & np.isfinite(y)] for t, y in series]
    vals = [v for v in vals if v.size]
    if not vals:
        return
    if symmetric:
        lim = (1.0 + pad) * max(float(np.max(np.abs(v))) for v in vals)
        if lim > 0.0:
            ax.set_ylim(-lim, lim)
        return
    lo = min(float(v.min()) for v in vals)
    hi = max(float(v.max()) for v in vals)
    span = max(hi - lo, 1e-3)
    ax.set_ylim(lo - pad * span, hi + pad * span)


def figure_legend(fig: Figure, handles: Sequence, ncol: int | None = None, loc: str = "outside lower center") -> None:
    """One legend for the whole figure (below the axes by default), ``ncol`` columns (default <= 4)."""
    fig.legend(handles=list(handles), loc=loc, ncol=ncol or max(1, min(len(handles), 4)))


def _color_of(labels: Iterable[str]) -> dict[str, str]:
    return {label: PALETTE[i % len(PALETTE)] for i, label in enumerate(dict.fromkeys(labels))}


# -- single runs ------------------------------------------------------------------------------
def _stacked(nrows: int, title: str | None) -> tuple[Figure, list]:
    """``nrows`` panels sharing the time axis (6 in high for three)."""
    height = 6.0 if nrows == 3 else max(2.6, 1.0 + 1.75 * nrows)
    fig, axes = new_figure(FIGURE_WIDTH_IN, height, nrows, title=title)
    axes = list(axes[:, 0])
    axes[-1].set_xlabel(LABELS["time"])
    return fig, axes


def _legends(axes) -> None:
    for ax in axes:
        ax.legend(loc="best")


def plot_trajectory(
    traj: Trajectory, path: str | Path | None = None, title: str | None = None, t_start_s: float = 1.0
) -> Figure:
    """Three stacked panels of one run, sharing the time axis.

    1. position ``x`` and reference ``x_r`` [mm];
    2. tracking error ``e = x - x_r`` [mm], zoomed to the metrics window ``t >= t_start_s``
       (shaded before it) when the start transient would otherwise hide the tracking error;
    3. applied pressure (solid) and commanded pressure (dashed) [kPa].

    A diverged run gets a red vertical line and a "diverged at t=..." annotation.

    Parameters
    ----------
    traj : Trajectory
        The run, e.g. from :func:`pm_mujoco.sim.rollout.run_closed_loop`.
    path : str or Path, optional
        Save the figure there (``.png`` at 150 dpi, or ``.svg`` / ``.pdf``).
    title : str, optional
        Figure title (default: the controller name and the reference, from ``traj.meta``).
    t_start_s : float
        Start of the metrics window [s] (as in :mod:`pm_mujoco.core.metrics`), default 1 s.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(traj, Trajectory):
        raise ParameterError("traj", f"must be a Trajectory, got {type(traj).__name__}")
    if title is None:
        parts = [traj.meta.get("controller"), traj.meta.get("reference")]
        title = ", ".join(str(p) for p in parts if p) or None
    t = traj.t_s
    with style():
        fig, (ax_x, ax_e, ax_p) = _stacked(3, title)
        ax_x.plot(t, mm(traj.x_m), color=PALETTE[0], label="position $x$")
        plot_reference(ax_x, t, traj.xr_m)
        ax_x.set_ylabel(LABELS["position"])
        ax_e.plot(t, mm(traj.error_m), color=PALETTE[3], label="error $e$")
        ax_e.axhline(0.0, color="0.4", linewidth=0.7)
        ax_e.set_ylabel(LABELS["error"])
        _zoom_to_window(ax_e, t, mm(traj.error_m), t_start_s)
        ax_p.plot(t, kpa(traj.pressure_pa), color=PALETTE[2], drawstyle="steps-post", label="applied")
        ax_p.plot(
            t,
            kpa(traj.pressure_cmd_pa),
            color=PALETTE[1],
            linestyle="--",
            linewidth=1.1,
            drawstyle="steps-post",
            label="commanded",
        )
        ax_p.set_ylabel(LABELS["pressure"])
        _legends((ax_x, ax_e, ax_p))
        if traj.diverged:
            mark_divergence([ax_x, ax_e, ax_p], divergence_time(traj))
    if path is not None:
        save_figure(fig, path)
    return fig


def _zoom_to_window(ax, t: np.ndarray, e_mm: np.ndarray, t_start_s: float) -> None:
    """Zoom the error axis to ``t >= t_start_s`` (shaded before) if the transient before is > 3x larger."""
    window = t >= t_start_s
    if window.sum() < 2 or not np.all(np.isfinite(e_mm)):
        return
    inside = float(np.max(np.abs(e_mm[window])))
    overall = float(np.max(np.abs(e_mm)))
    if inside <= 0.0 or overall <= 3.0 * inside:
        return
    shade_before_window(ax, float(t[0]), t_start_s, label=f"t < {t_start_s:g} s (clipped)")
    window_ylim(ax, [(t, e_mm)], t_start_s, pad=0.3, symmetric=True)


def _check_comparison(trajectories: Mapping[str, Trajectory], what: Sequence[str] | str) -> tuple[str, ...]:
    if not isinstance(trajectories, Mapping) or not trajectories:
        raise ParameterError("trajectories", "must be a non-empty mapping of label -> Trajectory")
    bad = [(label, traj) for label, traj in trajectories.items() if not isinstance(traj, Trajectory)]
    if bad:
        label, traj = bad[0]
        raise ParameterError("trajectories", f"entry {label!r} must be a Trajectory, got {type(traj).__name__}")
    panels = (what,) if isinstance(what, str) else tuple(what)
    if not panels:
        raise ParameterError("what", "must name at least one panel")
    unknown = [name for name in panels if name not in COMPARISON_PANELS]
    if unknown:
        raise ParameterError("what", f"unknown panel {unknown[0]!r}; expected any of {', '.join(COMPARISON_PANELS)}")
    if len(set(panels)) != len(panels):
        raise ParameterError("what", f"panels must not repeat, got {list(panels)}")
    return panels


def plot_comparison(
    trajectories: Mapping[str, Trajectory],
    path: str | Path | None = None,
    title: str | None = None,
    what: Sequence[str] = ("position", "error", "pressure"),
) -> Figure:
    """Overlay several runs, one panel per entry of ``what``, sharing the time axis.

    Parameters
    ----------
    trajectories : mapping of str to Trajectory
        Legend label -> run (at least one). The reference is drawn once (dashed black), from
        the longest run.
    path : str or Path, optional
        Save the figure there (``.png`` at 150 dpi, or ``.svg`` / ``.pdf``).
    title : str, optional
        Figure title.
    what : sequence of str
        Panels, any of ``"position"`` (x and the reference [mm]), ``"error"`` [mm],
        ``"pressure"`` (applied [kPa]) and ``"disturbance"`` (observer estimate [N]).

    Returns
    -------
    matplotlib.figure.Figure
        A diverged run's line ends where it diverged; a dotted vertical line in its colour
        and an annotation mark the time.
    """
    panels = _check_comparison(trajectories, what)
    longest = max(trajectories.values(), key=lambda tr: tr.t_s.size)
    with style():
        fig, axes = _stacked(len(panels), title)
        by_name = dict(zip(panels, axes, strict=True))
        if "position" in by_name:
            plot_reference(by_name["position"], longest.t_s, longest.xr_m)
        if "error" in by_name:
            by_name["error"].axhline(0.0, color="0.4", linewidth=0.7)
        colors = _color_of(trajectories)
        for label, traj in trajectories.items():
            series = {
                "position": mm(traj.x_m),
                "error": mm(traj.error_m),
                "pressure": kpa(traj.pressure_pa),
                "disturbance": traj.disturbance_estimate_n,
            }
            for name, ax in by_name.items():
                drawstyle = "steps-post" if name == "pressure" else "default"  # held between samples
                ax.plot(traj.t_s, series[name], color=colors[label], drawstyle=drawstyle, label=label)
        runs = [(label, traj) for label, traj in trajectories.items() if traj.diverged]
        for row, (label, traj) in enumerate(runs):
            mark_divergence(axes, divergence_time(traj), color=colors[label], label=label, row=row)
        for name, ax in by_name.items():
            ax.set_ylabel(LABELS[name])
        _legends(axes)
    if path is not None:
        save_figure(fig, path)
    return fig


# -- robustness sweep (pm_mujoco.jobs.sweep) -------------------------------------------------------
def plot_sweep_distributions(result: SweepResult, path: str | Path) -> Path:
    """Per reference (columns) and metric (rows: RMS, max error [mm]): one strip per controller.

    Each dot is a run, coloured by plant family, on a log scale; failed runs are drawn as
    crosses at the top. Lines: median (solid) and 5th / 95th percentile (dashed, inverted
    CDF as in :mod:`pm_mujoco.jobs.sweep`). Saved with :func:`save_figure`.
    """
    from pm_mujoco.jobs.sweep import FAMILIES, _percentile

    nref = len(result.references)
    nctrl = len(result.controller_names)
    rng = np.random.default_rng(0)  # jitter only
    families = np.array([c.family for c in result.cases])
    family_colors = _color_of(FAMILIES)
    metrics = ((result.rms_mm, "RMS error [mm]"), (result.max_abs_mm, "max |error| [mm]"))
    with style():
        fig, axes = new_figure(
            4.0 + 1.6 * nctrl * nref,
            8.0,
            2,
            nref,
            sharex=False,
            title=f"Robustness sweep: {len(result.cases)} plants (64 corners +-{result.config.spread:.0%}, "
            f"{result.config.n_monte_carlo} Monte Carlo, friction grid); lines: median, 5/95th pct.",
        )
        for ri, ref in enumerate(result.references):
            for row, (metric, label) in enumerate(metrics):
                ax = axes[row, ri]
                finite_all = metric[:, ri][np.isfinite(metric[:, ri])]
                top = float(finite_all.max()) * 3.0 if finite_all.size else 1.0
                for ci in range(nctrl):
                    values = metric[ci, ri]
                    jitter = ci + rng.uniform(-0.25, 0.25, values.size)
                    for fam in FAMILIES:
                        sel = (families == fam) & np.isfinite(values)
                        ax.scatter(
                            jitter[sel],
                            values[sel],
                            s=6,
                            alpha=0.6,
                            color=family_colors[fam],
                            label=fam if ci == 0 else None,
                        )
                    failed = ~np.isfinite(values)
                    if failed.any():
                        ax.scatter(
                            jitter[failed],
                            np.full(failed.sum(), top),
                            marker="x",
                            s=14,
                            color="k",
                            label="failed" if ci == 0 else None,
                        )
                    p5, p50, p95 = (_percentile(values, q) for q in (5, 50, 95))
                    for v, linestyle in ((p50, "-"), (p95, "--"), (p5, "--")):
                        if math.isfinite(v):
                            ax.hlines(v, ci - 0.35, ci + 0.35, colors="k", linestyles=linestyle, linewidth=1.0)
                ax.set_yscale("log")
                ax.set_xticks(range(nctrl))
                ax.set_xticklabels(list(result.controller_names), rotation=20)
                ax.set_ylabel(label)
                ax.set_title(f"{ref}: {label.split(' [')[0]}")
                ax.grid(True, axis="y", which="both")
                if row == 0 and ri == 0:
                    ax.legend(loc="upper left")
    return save_figure(fig, path)


def plot_sweep_worst_trajectories(result: SweepResult, path: str | Path) -> Path:
    """The worst run of every controller (row pairs) and reference (columns).

    Upper panel: ``x`` and ``x_r`` [mm]; lower panel: the error ``x - x_r`` [mm], its axis
    scaled to the metrics window (``t >= t_start_s``; shaded before it). Saved with
    :func:`save_figure`.
    """
    nref = len(result.references)
    nctrl = len(result.controller_names)
    t0 = result.config.t_start_s
    with style():
        fig, axes = new_figure(
            6.0 * nref,
            3.2 * nctrl,
            2 * nctrl,
            nref,
            sharex=False,
            height_ratios=[2, 1] * nctrl,
            title="Worst-case runs of the sweep (shaded: before the metrics window)",
        )
        for ci, name in enumerate(result.controller_names):
            for ri, ref in enumerate(result.references):
                w = result.worst[(ci, ri)]
                i = w["index"]
                t, x, xr = w["t_s"], mm(w["x_m"]), mm(w["xr_m"])
                ax, ex = axes[2 * ci, ri], axes[2 * ci + 1, ri]
                ex.sharex(ax)
                ax.tick_params(labelbottom=False)
                plot_reference(ax, t, w["xr_m"], label="reference $x_r$")
                ax.plot(t, x, color=PALETTE[3], linewidth=1.2, label="position $x$")
                ax.set_ylabel(LABELS["position"])
                ex.plot(t, x - xr, color=PALETTE[0], linewidth=0.9)
                ex.set_ylabel("error $e$ [mm]")
                window_ylim(ex, [(t, x - xr)], t0, pad=0.2, symmetric=True)
                for a in (ax, ex):
                    shade_before_window(a, t[0], min(t0, t[-1]))
                if result.diverged[ci, ri, i]:
                    status = f"FAILED at {result.divergence_time_s[ci, ri, i]:.2f} s"
                else:
                    status = f"RMS {result.rms_mm[ci, ri, i]:.3g} mm, max {result.max_abs_mm[ci, ri, i]:.3g} mm"
                ax.set_title(f"{name}, {ref}: worst = {result.cases[i].label}\n({status})", fontsize=9)
                if ci == 0 and ri == 0:
                    ax.legend(loc="lower right")
                if ci == nctrl - 1:
                    ex.set_xlabel(LABELS["time"])
    return save_figure(fig, path)


# -- suite comparison (pm_mujoco.jobs.compare) -----------------------------------------------------
def plot_compare_episodes(episodes: Sequence[Episode], path: str | Path) -> Path:
    """Tracking error [mm] against time [s], one panel per (task, plant), one line per controller.

    The error axis is symmetric-log (linear within +-0.1 mm); an ``x`` marks an episode that
    ended early (end stop or physics error). Saved with :func:`save_figure`.
    """
    from controllers.names import display_name

    tasks = list(dict.fromkeys(ep.task for ep in episodes))
    plants = list(dict.fromkeys(ep.plant for ep in episodes))
    colors = _color_of(ep.controller for ep in episodes)
    with style():
        fig, axes = new_figure(4.0 * len(plants), 2.6 * len(tasks), len(tasks), len(plants), sharex=True)
        for ep in episodes:
            ax = axes[tasks.index(ep.task), plants.index(ep.plant)]
            error_mm = mm(ep.error_m)
            label = display_name(ep.controller)
            ax.plot(ep.t_s, error_mm, color=colors[ep.controller], linewidth=1.0, label=label)
            mark_stop(ax, ep.t_s, error_mm, colors[ep.controller], ep.terminated)
        for (i, j), ax in np.ndenumerate(axes):
            ax.set_yscale("symlog", linthresh=0.1)
            ax.axhline(0.0, color="0.6", linewidth=0.5)
            ax.grid(True, which="both")
            ax.set_title(f"{tasks[i]}, plant {plants[j]}", fontsize=9)
            if j == 0:
                ax.set_ylabel(LABELS["error"])
            if i == len(tasks) - 1:
                ax.set_xlabel(LABELS["time"])
        handles = axes[0, 0].get_legend_handles_labels()[0]
        if any(ep.terminated for ep in episodes):
            handles.append(stop_handle("episode ended early"))
        figure_legend(fig, handles, ncol=len(handles))
    return save_figure(fig, path)


# -- identification (pm_mujoco.design.identify) ------------------------------------------------------
def plot_identification(result, path: str | Path) -> Path:
    """The fit of ``pm-mujoco identify``: three panels sharing the time axis.

    1. logged position over the whole log, and the fitted model's simulation of the held-out
       part (shaded: the training part) [mm];
    2. simulated minus logged position on the held-out part [mm], with its RMS;
    3. logged pressure [kPa].

    ``result`` is a :class:`pm_mujoco.design.identify.IdentifyResult`. Saved with :func:`save_figure`.
    """
    t0 = float(result.log_t_s[0])
    with style():
        fig, (ax_x, ax_e, ax_p) = _stacked(3, "Identified model on the held-out part of the log")
        ax_x.axvspan(t0, result.split_time_s, label="training part", **_WINDOW_SHADE)
        ax_x.plot(result.log_t_s, mm(result.log_x_m), color=PALETTE[0], linewidth=0.8, label="logged")
        ax_x.plot(
            result.validation_t_s,
            mm(result.validation_x_sim_m),
            color=PALETTE[1],
            linewidth=0.9,
            linestyle="--",
            label="simulated (fitted model)",
        )
        ax_x.set_ylabel(LABELS["position"])
        err = mm(result.validation_x_sim_m - result.validation_x_log_m)
        ax_e.axvspan(t0, result.split_time_s, **_WINDOW_SHADE)
        ax_e.plot(
            result.validation_t_s,
            err,
            color=PALETTE[3],
            linewidth=0.7,
            label=f"simulated - logged (RMS {result.validation_rms_mm:.3g} mm)",
        )
        ax_e.axhline(0.0, color="0.4", linewidth=0.7)
        ax_e.set_ylabel("model error [mm]")
        ax_p.plot(result.log_t_s, kpa(result.log_p_pa), color=PALETTE[2], linewidth=0.7, label="logged pressure")
        ax_p.set_ylabel(LABELS["pressure"])
        _legends((ax_x, ax_e, ax_p))
    return save_figure(fig, path)


#: Smallest RMS drawn by :func:`tuning_verification_figure` [mm]; smaller values (a mass held
#: still to rounding) are drawn at it.
VERIFICATION_FLOOR_MM = 1e-12


def tuning_verification_figure(result, *, title: str, spread_limit: float, floor_mm: float) -> Figure:
    """The verification of ``pm-mujoco tune``: the 64 corner RMS of each reference, one panel each.

    Per panel (the sine, the 15 mm step): the RMS tracking error of every corner [mm, log
    scale] in the order of report.md's table, the median, and the spread rule's bound
    ``spread_limit * median + floor_mm``; a corner that hit the safety stop is a cross at the
    top. ``result`` is a :class:`pm_mujoco.design.tuning.TuningResult`; its ``runs`` are drawn.
    Save it with :func:`save_figure`.
    """
    references = list(dict.fromkeys(r[0] for r in result.runs))
    with style():
        fig, axes = new_figure(
            height_in=2.4 * max(1, len(references)) + 0.6, nrows=max(1, len(references)), title=title
        )
        for ax, name in zip(axes[:, 0], references, strict=False):
            runs = [r for r in result.runs if r[0] == name]
            index = np.arange(len(runs))
            rms = np.array([r[3] for r in runs], dtype=float)
            stopped = np.array([r[2] for r in runs], dtype=bool) | ~np.isfinite(rms)
            shown = np.maximum(np.where(stopped, np.nan, rms), VERIFICATION_FLOOR_MM)
            floored = " (below 1e-12 mm: drawn at 1e-12)" if np.any(rms[~stopped] < VERIFICATION_FLOOR_MM) else ""
            ax.plot(index, shown, "o", color=PALETTE[0], markersize=3.5, label=f"{name}: corner RMS{floored}")
            finite = rms[~stopped]
            if finite.size:
                median = float(np.median(finite))
                bound = spread_limit * median + floor_mm
                ax.axhline(
                    max(median, VERIFICATION_FLOOR_MM),
                    color=PALETTE[2],
                    linestyle="--",
                    label=f"median {median:.3g} mm",
                )
                ax.axhline(
                    bound,
                    color=PALETTE[3],
                    linestyle=":",
                    label=f"spread bound {spread_limit:g} x median + {floor_mm:g} mm",
                )
            if stopped.any():
                top = np.nanmax(shown) if np.isfinite(shown).any() else 1.0
                ax.plot(index[stopped], np.full(stopped.sum(), top), "x", color=DIVERGED_COLOR, label="safety stop")
            ax.set_yscale("log")
            ax.set_ylabel("RMS error [mm]")
            ax.legend(loc="best")
        axes[-1, 0].set_xlabel("corner (row of report.md's table)")
    return fig


def plot_delay_scan(scan, path: str | Path) -> Path:
    """The position-delay search of ``identify --position-delay auto``: residual RMS vs. delay.

    Training output-error RMS [mm] (the criterion) and held-out RMS [mm] (not used) at each
    fitted delay [ms], a marker at the choice; on a second axis the equation-error pre-scan's
    residual RMS [N]. ``scan`` is a :class:`pm_mujoco.design.identify_delay.DelayScan`. Saved with
    :func:`save_figure`.
    """
    d_ms = 1e3 * np.asarray(scan.delays_s)

    def finite(values):  # a failed fit (inf) is left out
        v = np.asarray(values, dtype=float)
        return np.where(np.isfinite(v), v, np.nan)

    with style():
        fig, axes = new_figure(height_in=4.0, title="Position delay: residual RMS vs. delay")
        ax = axes[0, 0]
        ax_ee = ax.twinx()
        ax_ee.plot(
            1e3 * np.asarray(scan.ee_delays_s),
            finite(scan.ee_rms_n),
            color="0.6",
            linewidth=0.9,
            marker=".",
            label="equation-error pre-scan (right axis)",
        )
        ax_ee.set_ylabel("equation-error residual RMS [N]")
        ax_ee.tick_params(labelsize=STYLE["xtick.labelsize"])
        ax_ee.grid(False)
        ax.plot(d_ms, finite(scan.train_rms_mm), color=PALETTE[0], marker="o", label="training RMS (criterion)")
        ax.plot(
            d_ms,
            finite(scan.validation_rms_mm),
            color=PALETTE[1],
            marker="s",
            linestyle="--",
            label="held-out RMS (not used)",
        )
        i = scan.delays_s.index(scan.chosen_s)
        ax.plot(
            [d_ms[i]],
            [scan.train_rms_mm[i]],
            linestyle="none",
            marker="*",
            markersize=14,
            color=PALETTE[3],
            label=f"chosen {d_ms[i]:.4g} ms",
        )
        ax.set_zorder(ax_ee.get_zorder() + 1)
        ax.patch.set_visible(False)
        ax.set_xlabel("position delay taken out [ms]")
        ax.set_ylabel("output-error residual RMS [mm]")
        handles = ax.get_legend_handles_labels()[0] + ax_ee.get_legend_handles_labels()[0]
        figure_legend(fig, handles, ncol=2)
    return save_figure(fig, path)
