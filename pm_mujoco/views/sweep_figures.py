"""Figures of a robustness sweep (``pm-mujoco sweep``): the metric distributions and the worst runs.

The figures read a sweep result by its attributes only (duck-typed; in practice a
:class:`pm_mujoco.jobs.sweep.SweepResult`, which this module does not import):

``references``, ``controller_names``
    Names of the columns and of the controllers.
``cases``
    One entry per plant with ``family`` and ``label`` (str).
``config``
    With ``spread`` (fraction), ``n_monte_carlo`` (int) and ``t_start_s`` [s].
``rms_mm``, ``max_abs_mm``, ``diverged``, ``divergence_time_s``
    Arrays ``(controller, reference, case)``: RMS and max error [mm] (``+inf`` for a failed
    run), whether the run failed, and when [s].
``worst``
    ``(controller index, reference index) -> {"index", "t_s", "x_m", "xr_m"}``: the worst
    run's case index and its samples ([s], [m]).

Drawn in the one style of :mod:`pm_mujoco.views.style`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pm_mujoco.core.metrics import run_percentile
from pm_mujoco.views.style import (
    LABELS,
    PALETTE,
    color_of,
    mm,
    new_figure,
    plot_reference,
    save_figure,
    shade_before_window,
    style,
    window_ylim,
)

__all__ = ["plot_sweep_distributions", "plot_sweep_worst_trajectories"]


def plot_sweep_distributions(result, path: str | Path, families: Sequence[str] | None = None) -> Path:
    """Per reference (columns) and metric (rows: RMS, max error [mm]): one strip per controller.

    Each dot is a run, coloured by plant family, on a log scale; failed runs are drawn as
    crosses at the top. Lines: median (solid) and 5th / 95th percentile (dashed, inverted
    CDF, :func:`pm_mujoco.core.metrics.run_percentile`). Saved with :func:`save_figure`.

    Parameters
    ----------
    result : sweep result
        See the module docstring for the attributes read.
    path : str or Path
        Where to save (``.png``, ``.svg`` or ``.pdf``).
    families : sequence of str, optional
        The plant families in colour order (fixes each family's colour whichever families
        the sweep holds); default: in their order of first appearance in ``result.cases``.

    Returns
    -------
    Path
        ``path``.
    """
    if families is None:
        families = tuple(dict.fromkeys(c.family for c in result.cases))
    nref = len(result.references)
    nctrl = len(result.controller_names)
    rng = np.random.default_rng(0)  # jitter only
    case_families = np.array([c.family for c in result.cases])
    family_colors = color_of(families)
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
                    for fam in families:
                        sel = (case_families == fam) & np.isfinite(values)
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
                    p5, p50, p95 = (run_percentile(values, q) for q in (5, 50, 95))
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


def plot_sweep_worst_trajectories(result, path: str | Path) -> Path:
    """The worst run of every controller (row pairs) and reference (columns).

    Upper panel: ``x`` and ``x_r`` [mm]; lower panel: the error ``x - x_r`` [mm], its axis
    scaled to the metrics window (``t >= t_start_s``; shaded before it). ``result``: see the
    module docstring. Saved with :func:`save_figure`; returns ``path``.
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
