"""Figures of ``pm-mujoco identify``: the fit on the held-out log and the position-delay search.

The figures read their input by its attributes only (duck-typed; in practice a
:class:`pm_mujoco.design.identify.IdentifyResult` and a
:class:`pm_mujoco.design.identify_delay.DelayScan`). Drawn in the one style of
:mod:`pm_mujoco.views.style`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pm_mujoco.views.style import (
    LABELS,
    PALETTE,
    STYLE,
    WINDOW_SHADE,
    axis_legends,
    figure_legend,
    kpa,
    mm,
    new_figure,
    save_figure,
    stacked_axes,
    style,
)

__all__ = ["plot_delay_scan", "plot_identification"]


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
        fig, (ax_x, ax_e, ax_p) = stacked_axes(3, "Identified model on the held-out part of the log")
        ax_x.axvspan(t0, result.split_time_s, label="training part", **WINDOW_SHADE)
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
        ax_e.axvspan(t0, result.split_time_s, **WINDOW_SHADE)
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
        axis_legends((ax_x, ax_e, ax_p))
    return save_figure(fig, path)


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
