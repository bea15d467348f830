"""The figure of a suite comparison (``pm-mujoco compare``): every episode's tracking error.

:func:`plot_compare_episodes` reads each episode by its attributes only (duck-typed; in
practice a :class:`pm_mujoco.jobs.compare.Episode`, which this module does not import):
``controller``, ``task``, ``plant`` (str), ``t_s`` [s], ``error_m`` [m] and ``terminated``
(bool). Controllers are named by :func:`controllers.names.display_name`. Drawn in the one
style of :mod:`pm_mujoco.views.style`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from controllers.names import display_name
from pm_mujoco.views.style import (
    LABELS,
    color_of,
    figure_legend,
    mark_stop,
    mm,
    new_figure,
    save_figure,
    stop_handle,
    style,
)

__all__ = ["plot_compare_episodes"]


def plot_compare_episodes(episodes: Sequence, path: str | Path) -> Path:
    """Tracking error [mm] against time [s], one panel per (task, plant), one line per controller.

    The error axis is symmetric-log (linear within +-0.1 mm); an ``x`` marks an episode that
    ended early (end stop or physics error). ``episodes``: see the module docstring. Saved
    with :func:`save_figure`; returns ``path``.
    """
    tasks = list(dict.fromkeys(ep.task for ep in episodes))
    plants = list(dict.fromkeys(ep.plant for ep in episodes))
    colors = color_of(ep.controller for ep in episodes)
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
