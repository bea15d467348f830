"""Exceptions raised by pm_mujoco."""

from __future__ import annotations

__all__ = ["DIVERGENCE_KINDS", "DivergenceError"]

#: The kinds of failure a run can end with (:attr:`DivergenceError.kind`).
DIVERGENCE_KINDS = ("end stop", "non-finite state", "MuJoCo instability")


class DivergenceError(RuntimeError):
    """The simulation diverged, or the mass left the working range (a rig's safety stop).

    Attributes
    ----------
    time_s : float
        Simulated time at which it was detected [s].
    x_m, xd_m_per_s : float
        Last valid position [m] and velocity [m/s] (NaN if none was valid).
    reason : str
        What was detected, in words.
    kind : str
        One of :data:`DIVERGENCE_KINDS`: ``"end stop"`` (the mass reached an end stop, the
        rig's safety stop), ``"non-finite state"`` (NaN or infinity) or ``"MuJoCo
        instability"`` (a state MuJoCo flags as bad, beyond 1e10, or an error MuJoCo raised).
    """

    def __init__(self, reason: str, time_s: float, x_m: float, xd_m_per_s: float, kind: str) -> None:
        if kind not in DIVERGENCE_KINDS:
            raise ValueError(f"Parameter `kind`: must be one of {', '.join(DIVERGENCE_KINDS)}, got {kind!r}")
        self.kind = kind
        self.reason = reason
        self.time_s = float(time_s)
        self.x_m = float(x_m)
        self.xd_m_per_s = float(xd_m_per_s)
        super().__init__(
            f"diverged at t={self.time_s:.3f} s: {kind}: {reason} "
            f"(x={self.x_m * 1e3:.3f} mm, xd={self.xd_m_per_s * 1e3:.3f} mm/s)"
        )
