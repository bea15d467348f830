"""The one style of every figure: rc context, creation, saving, colours, units and marks.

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
  to that window (:func:`window_ylim`), stacked panels on one time axis
  (:func:`stacked_axes`), one colour per label (:func:`color_of`) and legends
  (:func:`axis_legends`, :func:`figure_legend`).

The figures themselves live one module per feature: :mod:`pm_mujoco.views.trajectories`,
:mod:`pm_mujoco.views.sweep_figures`, :mod:`pm_mujoco.views.compare_figures`,
:mod:`pm_mujoco.views.identify_figures`, :mod:`pm_mujoco.views.tuning_figures`, and the figures
of ``pm-mujoco reproduce`` (:mod:`pm_mujoco.jobs.reproduce.figures`). This module imports
matplotlib and numpy only.

Units on the figures: time [s], position and error [mm], pressure [kPa], force [N].
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from contextlib import AbstractContextManager
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from pm_mujoco.core.errors import ParameterError

__all__ = [
    "DIVERGED_COLOR",
    "DPI",
    "FIGURE_WIDTH_IN",
    "LABELS",
    "PALETTE",
    "REFERENCE_STYLE",
    "STYLE",
    "WINDOW_SHADE",
    "axis_legends",
    "color_of",
    "figure_legend",
    "kpa",
    "mark_divergence",
    "mark_stop",
    "mm",
    "new_figure",
    "plot_reference",
    "save_figure",
    "shade_before_window",
    "stacked_axes",
    "stop_handle",
    "style",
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
#: Colour of the divergence line (:func:`mark_divergence`; the trajectory figures).
DIVERGED_COLOR = "red"
#: Fill of the time before the metrics window (:func:`shade_before_window`, :func:`window_handle`).
WINDOW_SHADE = {"color": "0.85", "alpha": 0.5}

_FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
#: Metadata that leaves the date out of vector files (the key differs by backend).
_NO_DATE = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}
_STOP_MARKER = {"marker": "x", "markersize": 8, "markeredgewidth": 2, "linestyle": "none"}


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
    ax.axvspan(t0_s, t_start_s, linewidth=0, zorder=0, label=label, **WINDOW_SHADE)


def window_handle(t_start_s: float) -> Patch:
    """Legend entry of :func:`shade_before_window`."""
    return Patch(**WINDOW_SHADE, label=f"t < {t_start_s:g} s (not in metrics)")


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


def color_of(labels: Iterable[str]) -> dict[str, str]:
    """One :data:`PALETTE` colour per distinct label, in the order of first appearance (cycling after 7)."""
    return {label: PALETTE[i % len(PALETTE)] for i, label in enumerate(dict.fromkeys(labels))}


def stacked_axes(nrows: int, title: str | None) -> tuple[Figure, list]:
    """``nrows`` panels sharing the time axis (6 in high for three), the bottom one labelled with time [s]."""
    height = 6.0 if nrows == 3 else max(2.6, 1.0 + 1.75 * nrows)
    fig, axes = new_figure(FIGURE_WIDTH_IN, height, nrows, title=title)
    axes = list(axes[:, 0])
    axes[-1].set_xlabel(LABELS["time"])
    return fig, axes


def axis_legends(axes) -> None:
    """A legend on each of ``axes``, placed where it hides the least data."""
    for ax in axes:
        ax.legend(loc="best")
