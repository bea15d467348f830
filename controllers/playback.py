"""An open-loop controller that plays a prepared pressure signal, one value per sample.

Used by :mod:`pm_mujoco.design.excite` to drive the simulated rig with an identification signal
through the project's one closed loop (:func:`pm_mujoco.sim.rollout.run_closed_loop`). Plain
floats, like every scalar controller: one lane only (the law indexes a tuple).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import check_finite

from .base import DEFAULT_PRESSURE_LIMITS_PA, Controller

__all__ = ["PlaybackPressure", "playback_law"]


class PlaybackParams(NamedTuple):
    """The fixed parameter of :func:`playback_law`: the signal, one pressure [Pa] per sample."""

    pressures_pa: tuple[float, ...]


class PlaybackState(NamedTuple):
    """The law's memory: the index of the next sample."""

    k: int


def playback_law(g: PlaybackParams, s: PlaybackState, x, xd, xr, xrd, xrdd, p_applied):
    """Sample ``k`` of the signal (the last one once it is played out); no feedback, no events."""
    return g.pressures_pa[min(s.k, len(g.pressures_pa) - 1)], PlaybackState(s.k + 1), ()


class PlaybackPressure(Controller):
    """Command ``pressures_pa[k]`` at sample ``k`` after :meth:`reset` (law: :func:`playback_law`).

    Parameters
    ----------
    pressures_pa : array_like of float
        The signal [Pa], one value per control sample, finite, at least one value. After the
        last value it is held.
    dt_s : float
        Control period [s], in (0, 1].
    pressure_limits_pa : (float, float)
        (min, max) commanded pressure [Pa]; the signal is clamped to it.
    name : str
        Label; default ``"playback"``.
    """

    law = staticmethod(playback_law)

    def __init__(
        self,
        pressures_pa,
        *,
        dt_s: float = 0.01,
        pressure_limits_pa: tuple[float, float] = DEFAULT_PRESSURE_LIMITS_PA,
        name: str = "playback",
    ) -> None:
        super().__init__(dt_s=dt_s, pressure_limits_pa=pressure_limits_pa, name=name)
        signal = tuple(float(p) for p in pressures_pa)
        if not signal:
            raise ParameterError("pressures_pa", "must hold at least one pressure, got none")
        for i, p in enumerate(signal):
            if not math.isfinite(p):
                check_finite(f"pressures_pa[{i}]", p)
        self._params = PlaybackParams(signal)
        self.reset()

    def initial_state(self) -> PlaybackState:
        """Start at sample 0."""
        return PlaybackState(0)
