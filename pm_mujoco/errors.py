"""Exceptions raised by pm_mujoco."""

from __future__ import annotations

__all__ = ["DivergenceError"]


class DivergenceError(RuntimeError):
    """The simulation diverged, or the mass left the working range (a rig's safety stop).

    Attributes
    ----------
    time_s : float
        Simulated time at which it was detected [s].
    x_m, xd_m_per_s : float
        Last valid position [m] and velocity [m/s] (NaN if none was valid).
    reason : str
        What was detected (MuJoCo warning, non-finite state, end stop).
    """

    def __init__(self, reason: str, time_s: float, x_m: float, xd_m_per_s: float) -> None:
        self.reason = reason
        self.time_s = float(time_s)
        self.x_m = float(x_m)
        self.xd_m_per_s = float(xd_m_per_s)
        super().__init__(
            f"diverged at t={self.time_s:.3f} s: {reason} "
            f"(x={self.x_m * 1e3:.3f} mm, xd={self.xd_m_per_s * 1e3:.3f} mm/s)"
        )
