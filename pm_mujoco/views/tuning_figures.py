"""The figure of ``pm-mujoco tune``: the verification of the tuned gains on the 64 corners.

:func:`tuning_verification_figure` reads ``result.runs`` only (duck-typed; in practice a
:class:`pm_mujoco.design.tuning.TuningResult`): rows ``(reference, corner label, stopped, RMS error [mm])``.
Drawn in the one style of :mod:`pm_mujoco.views.style`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from pm_mujoco.views.style import DIVERGED_COLOR, PALETTE, new_figure, style

__all__ = ["VERIFICATION_FLOOR_MM", "tuning_verification_figure"]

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
