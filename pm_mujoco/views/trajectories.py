"""Figures of single runs: :func:`plot_trajectory` (one run) and :func:`plot_comparison` (several, overlaid).

Drawn in the one style of :mod:`pm_mujoco.views.style`. Units: time [s], position and error
[mm], pressure [kPa], disturbance estimate [N].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.sim.rollout import Trajectory
from pm_mujoco.views.style import (
    LABELS,
    PALETTE,
    axis_legends,
    color_of,
    kpa,
    mark_divergence,
    mm,
    plot_reference,
    save_figure,
    shade_before_window,
    stacked_axes,
    style,
    window_ylim,
)

__all__ = ["COMPARISON_PANELS", "divergence_time", "plot_comparison", "plot_trajectory"]

#: Panels :func:`plot_comparison` can draw, in the order they may be requested.
COMPARISON_PANELS = ("position", "error", "pressure", "disturbance")


def divergence_time(traj: Trajectory) -> float:
    """When ``traj`` diverged [s]; its last sample if the time is unknown."""
    t = float(traj.divergence_time_s)
    if not math.isfinite(t):
        t = float(traj.t_s[-1]) if traj.t_s.size else 0.0
    return t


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
        fig, (ax_x, ax_e, ax_p) = stacked_axes(3, title)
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
        axis_legends((ax_x, ax_e, ax_p))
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
        fig, axes = stacked_axes(len(panels), title)
        by_name = dict(zip(panels, axes, strict=True))
        if "position" in by_name:
            plot_reference(by_name["position"], longest.t_s, longest.xr_m)
        if "error" in by_name:
            by_name["error"].axhline(0.0, color="0.4", linewidth=0.7)
        colors = color_of(trajectories)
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
        axis_legends(axes)
    if path is not None:
        save_figure(fig, path)
    return fig
