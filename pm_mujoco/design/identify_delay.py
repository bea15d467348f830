"""Estimate the position delay of a rig log for ``identify --position-delay auto``.

A rig's position sensor is often read late relative to its pressure transducer; a fit that
ignores a 10 ms delay is 15-39 % off on ``F(P)`` and ``K(P)`` (docs/identify.md). This module
finds the delay ``D`` in ``[0, max_position_delay_s]`` on the log's sample grid
(``D = k * dt``, ``dt`` the median sample period, so also on a non-uniform log, where
:func:`pm_mujoco.design.identify.advance_position` interpolates) in two stages:

1. **Equation-error pre-scan** (cheap, about 15 ms a delay): for every ``k``, the RMS
   residual [N] of the equation-error least squares (step 1 of :mod:`pm_mujoco.design.identify`) on
   the *training* part of the shifted log. Its minimum ``k_ee`` is the start of stage 2.
2. **Output-error descent**: the full fit (:func:`pm_mujoco.design.identify.identify` with that
   known delay, 1.5-3 s each) at ``k_ee`` and its neighbours, moving to the better neighbour
   until a ``k`` is better than both of its neighbours (or at a bound). The criterion is the
   **training** part's output-error RMS; the held-out 30 % is never looked at, so its RMS
   stays an honest validation of the chosen model.

The chosen fit is the very result of ``identify(position_delay_s = k * dt)``: with
``auto`` the coefficients are bit-identical to those given the delay by hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import check_range
from pm_mujoco.design.logs import RigLog

__all__ = [
    "DEFAULT_MAX_POSITION_DELAY_S",
    "MAX_POSITION_DELAY_S",
    "DelayScan",
    "check_max_delay",
    "delay_grid",
    "search_delay",
]

#: Largest accepted position delay [s].
MAX_POSITION_DELAY_S = 1.0
#: Default upper bound of the delay search [s].
DEFAULT_MAX_POSITION_DELAY_S = 0.03


@dataclass(frozen=True)
class DelayScan:
    """How ``--position-delay auto`` chose the delay.

    Attributes
    ----------
    step_s : float
        The delay grid's step: the log's median sample period [s].
    max_delay_s : float
        The search bound [s].
    ee_delays_s, ee_rms_n : tuple of float
        The equation-error pre-scan: every delay of the grid [s] and its residual RMS on the
        training part [N].
    delays_s, train_rms_mm, validation_rms_mm : tuple of float
        The delays fitted by output error [s] (ascending), the training residual RMS there
        [mm] (the criterion) and the held-out RMS [mm] (reported only, not used); ``inf``
        where the fit failed (an invalid muscle at a wrong delay).
    chosen_s : float
        The chosen delay [s].
    ee_choice_s : float
        Where the pre-scan pointed [s].
    at_bound : bool
        The chosen delay is ``max_delay_s``'s grid point (> 0): the true delay may be larger.
    runtime_s : float
        Wall time of the whole search [s].
    """

    step_s: float
    max_delay_s: float
    ee_delays_s: tuple
    ee_rms_n: tuple
    delays_s: tuple
    train_rms_mm: tuple
    validation_rms_mm: tuple
    chosen_s: float
    ee_choice_s: float
    at_bound: bool
    runtime_s: float

    def to_dict(self) -> dict:
        """The scan as plain JSON values (a failed fit's RMS is None)."""

        def finite(values):
            return [v if math.isfinite(v) else None for v in values]

        return {
            "step_s": self.step_s,
            "max_delay_s": self.max_delay_s,
            "criterion": "training output-error RMS",
            "delays_s": list(self.delays_s),
            "train_rms_mm": finite(self.train_rms_mm),
            "validation_rms_mm": finite(self.validation_rms_mm),
            "ee_choice_s": self.ee_choice_s,
            "ee_delays_s": list(self.ee_delays_s),
            "ee_rms_n": finite(self.ee_rms_n),
            "at_bound": self.at_bound,
            "runtime_s": self.runtime_s,
        }


def check_max_delay(value: float) -> float:
    """Validate ``max_position_delay_s``: in (0, 1] s."""
    return check_range("max_position_delay_s", value, 0.0, MAX_POSITION_DELAY_S, low_open=True, unit="s")


def delay_grid(log: RigLog, max_delay_s: float) -> np.ndarray:
    """The candidate delays ``k * dt`` [s], ``k = 0 .. floor(max_delay_s / dt)``, ``dt`` the median period.

    Raises
    ------
    ValueError
        ``max_delay_s`` below one sample period (nothing to search).
    """
    dt = float(np.median(np.diff(log.t_s)))
    dt = float(f"{dt:.10g}")  # the period the log was written with, not its rounding in the CSV
    n = math.floor(max_delay_s / dt + 1e-9)
    if n < 1:
        raise ParameterError(
            "max_position_delay_s",
            f"must be at least the log's sample period ({dt:.4g} s) for a delay search, got {max_delay_s:g} s",
        )
    return np.round(dt * np.arange(n + 1), 12)  # 10 * 1 ms is 0.01 s, not 0.010000000000001


def search_delay(log: RigLog, max_delay_s: float, fit_at, equation_error_at):
    """Run both stages. Returns ``(result, DelayScan)``.

    ``fit_at(delay_s)`` is the known-delay fit (stage 2); ``equation_error_at(delay_s)`` the
    equation-error residual RMS [N] on the training part of the log shifted by ``delay_s``
    (stage 1; ``inf`` when too few samples move).
    """
    import time

    t_wall = time.perf_counter()
    grid = delay_grid(log, max_delay_s)
    ee = np.array([equation_error_at(float(d)) for d in grid])
    k_ee = int(np.argmin(ee))
    fits: dict[int, object] = {k_ee: fit_at(float(grid[k_ee]))}  # an unfit log raises here

    def rms(k: int) -> float:
        if k not in fits:
            try:
                fits[k] = fit_at(float(grid[k]))
            except ValueError:  # the fit at a wrong delay gave an invalid muscle
                fits[k] = None
        return math.inf if fits[k] is None else fits[k].train_rms_mm

    k = k_ee
    while True:
        candidates = [j for j in (k - 1, k, k + 1) if 0 <= j < grid.size]
        best = min(candidates, key=lambda j: (rms(j), j))
        if best == k:
            break
        k = best
    ks = sorted(fits)
    inf = math.inf
    scan = DelayScan(
        step_s=float(grid[1]),
        max_delay_s=float(max_delay_s),
        ee_delays_s=tuple(float(d) for d in grid),
        ee_rms_n=tuple(float(v) for v in ee),
        delays_s=tuple(float(grid[j]) for j in ks),
        train_rms_mm=tuple(inf if fits[j] is None else fits[j].train_rms_mm for j in ks),
        validation_rms_mm=tuple(inf if fits[j] is None else fits[j].validation_rms_mm for j in ks),
        chosen_s=float(grid[k]),
        ee_choice_s=float(grid[k_ee]),
        at_bound=k == grid.size - 1,
        runtime_s=time.perf_counter() - t_wall,
    )
    return fits[k], scan
