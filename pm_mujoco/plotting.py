"""Paper-quality figures of closed-loop runs (matplotlib, no pyplot state).

Figures are built on :class:`matplotlib.figure.Figure` directly and saved with
``Figure.savefig``, so importing or calling this module never selects or changes the
matplotlib backend (it works headless and next to an interactive session alike).

Units on the figures: time [s], position and error [mm], pressure [kPa], force [N].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from .rollout import Trajectory

__all__ = ["COMPARISON_PANELS", "DPI", "plot_comparison", "plot_trajectory", "save_figure"]

#: Resolution of saved raster images [dots per inch].
DPI = 150
#: Panels :func:`plot_comparison` can draw, in the order they may be requested.
COMPARISON_PANELS = ("position", "error", "pressure", "disturbance")

_FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
_FIGSIZE_IN = (7.0, 6.0)
_STYLE = {
    "font.size": 10,
    "axes.labelsize": 10,
    "axes.titlesize": 11,
    "figure.titlesize": 11,
    "legend.fontsize": 9,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "lines.linewidth": 1.4,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "legend.framealpha": 0.85,
    "svg.fonttype": "none",
    "pdf.fonttype": 42,
}
_DIVERGED_COLOR = "red"
_YLABELS = {
    "position": "position [mm]",
    "error": "error $e = x - x_r$ [mm]",
    "pressure": "pressure [kPa]",
    "disturbance": r"disturbance estimate $\hat w$ [N]",
}


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Save ``fig`` to ``path``: PNG at :data:`DPI`, or SVG / PDF by the file suffix.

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
        raise ValueError(f"Parameter `path`: must end with .png, .svg or .pdf, got {str(path)!r}")
    with matplotlib.rc_context(_STYLE):
        fig.savefig(path, format=fmt, dpi=DPI)
    return path


def _new_figure(nrows: int, title: str | None) -> tuple[Figure, list]:
    height = _FIGSIZE_IN[1] if nrows == 3 else max(2.6, 1.0 + 1.75 * nrows)
    fig = Figure(figsize=(_FIGSIZE_IN[0], height), layout="constrained")
    axes = list(np.atleast_1d(fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]))
    for ax in axes:
        ax.tick_params(labelsize=_STYLE["xtick.labelsize"])
    axes[-1].set_xlabel("time $t$ [s]")
    if title:
        fig.suptitle(title)
    return fig, axes


def _divergence_time(traj: Trajectory) -> float:
    t = float(traj.divergence_time_s)
    if not math.isfinite(t):
        t = float(traj.t_s[-1]) if traj.t_s.size else 0.0
    return t


def _mark_divergence(
    axes, t: float, color: str = _DIVERGED_COLOR, label: str | None = None, row: int = 0
) -> None:
    """A vertical line at ``t`` on every axis and an annotation on the top one.

    Call it after the data are plotted: the annotation goes on the side of the line with
    more room. ``row`` stacks several annotations.
    """
    for ax in axes:
        ax.axvline(t, color=color, linestyle=":" if label else "-", linewidth=1.2, gid="divergence")
    x0, x1 = axes[0].dataLim.intervalx
    left_room = t - x0 > 0.5 * (x1 - x0)
    text = f"diverged at t={t:.3f} s" if label is None else f"{label}: diverged at t={t:.3f} s"
    axes[0].annotate(
        text,
        xy=(t, 1.0),
        xycoords=("data", "axes fraction"),
        xytext=(-4 if left_room else 4, -4 - 12 * row),
        textcoords="offset points",
        ha="right" if left_room else "left",
        va="top",
        color=color,
        fontsize=9,
        gid="divergence-label",
    )


def _legend(ax) -> None:
    ax.legend(loc="best", fontsize=_STYLE["legend.fontsize"])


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
        The run, e.g. from :func:`pm_mujoco.rollout.run_closed_loop`.
    path : str or Path, optional
        Save the figure there (``.png`` at 150 dpi, or ``.svg`` / ``.pdf``).
    title : str, optional
        Figure title (default: the controller name and the reference, from ``traj.meta``).
    t_start_s : float
        Start of the metrics window [s] (as in :mod:`pm_mujoco.metrics`), default 1 s.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(traj, Trajectory):
        raise ValueError(f"Parameter `traj`: must be a Trajectory, got {type(traj).__name__}")
    if title is None:
        parts = [traj.meta.get("controller"), traj.meta.get("reference")]
        title = ", ".join(str(p) for p in parts if p) or None
    t = traj.t_s
    with matplotlib.rc_context(_STYLE):
        fig, (ax_x, ax_e, ax_p) = _new_figure(3, title)
        ax_x.plot(t, 1e3 * traj.x_m, color="C0", label="position $x$")
        ax_x.plot(t, 1e3 * traj.xr_m, color="black", linestyle="--", linewidth=1.1, label="reference $x_r$")
        ax_x.set_ylabel(_YLABELS["position"])
        ax_e.plot(t, 1e3 * traj.error_m, color="C3", label="error $e$")
        ax_e.axhline(0.0, color="0.4", linewidth=0.7)
        ax_e.set_ylabel(_YLABELS["error"])
        _zoom_to_window(ax_e, t, 1e3 * traj.error_m, t_start_s)
        ax_p.plot(t, 1e-3 * traj.pressure_pa, color="C2", drawstyle="steps-post", label="applied")
        ax_p.plot(
            t,
            1e-3 * traj.pressure_cmd_pa,
            color="C1",
            linestyle="--",
            linewidth=1.1,
            drawstyle="steps-post",
            label="commanded",
        )
        ax_p.set_ylabel(_YLABELS["pressure"])
        for ax in (ax_x, ax_e, ax_p):
            _legend(ax)
        if traj.diverged:
            _mark_divergence([ax_x, ax_e, ax_p], _divergence_time(traj))
    if path is not None:
        save_figure(fig, path)
    return fig


def _zoom_to_window(ax, t: np.ndarray, e_mm: np.ndarray, t_start_s: float) -> None:
    """Zoom the error axis to ``t >= t_start_s`` if the transient before is > 3x larger."""
    window = t >= t_start_s
    if window.sum() < 2 or not np.all(np.isfinite(e_mm)):
        return
    inside = float(np.max(np.abs(e_mm[window])))
    overall = float(np.max(np.abs(e_mm)))
    if inside <= 0.0 or overall <= 3.0 * inside:
        return
    ax.axvspan(float(t[0]), t_start_s, color="0.9", zorder=0, label=f"t < {t_start_s:g} s (clipped)")
    ax.set_ylim(-1.3 * inside, 1.3 * inside)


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
    if not isinstance(trajectories, Mapping) or not trajectories:
        raise ValueError("Parameter `trajectories`: must be a non-empty mapping of label -> Trajectory")
    for label, traj in trajectories.items():
        if not isinstance(traj, Trajectory):
            raise ValueError(
                f"Parameter `trajectories`: entry {label!r} must be a Trajectory, got {type(traj).__name__}"
            )
    panels = (what,) if isinstance(what, str) else tuple(what)
    if not panels:
        raise ValueError("Parameter `what`: must name at least one panel")
    for name in panels:
        if name not in COMPARISON_PANELS:
            raise ValueError(
                f"Parameter `what`: unknown panel {name!r}; expected any of {', '.join(COMPARISON_PANELS)}"
            )
    if len(set(panels)) != len(panels):
        raise ValueError(f"Parameter `what`: panels must not repeat, got {list(panels)}")
    longest = max(trajectories.values(), key=lambda tr: tr.t_s.size)
    with matplotlib.rc_context(_STYLE):
        fig, axes = _new_figure(len(panels), title)
        by_name = dict(zip(panels, axes, strict=True))
        if "position" in by_name:
            by_name["position"].plot(
                longest.t_s,
                1e3 * longest.xr_m,
                color="black",
                linestyle="--",
                linewidth=1.1,
                label="reference $x_r$",
                zorder=3,
            )
        if "error" in by_name:
            by_name["error"].axhline(0.0, color="0.4", linewidth=0.7)
        colors = {label: f"C{i % 10}" for i, label in enumerate(trajectories)}
        for label, traj in trajectories.items():
            color = colors[label]
            series = {
                "position": 1e3 * traj.x_m,
                "error": 1e3 * traj.error_m,
                "pressure": 1e-3 * traj.pressure_pa,
                "disturbance": traj.disturbance_estimate_n,
            }
            for name, ax in by_name.items():
                style = "steps-post" if name == "pressure" else "default"  # held between samples
                ax.plot(traj.t_s, series[name], color=color, drawstyle=style, label=label)
        runs = [(label, traj) for label, traj in trajectories.items() if traj.diverged]
        for row, (label, traj) in enumerate(runs):
            _mark_divergence(axes, _divergence_time(traj), color=colors[label], label=label, row=row)
        for name, ax in by_name.items():
            ax.set_ylabel(_YLABELS[name])
            _legend(ax)
    if path is not None:
        save_figure(fig, path)
    return fig
