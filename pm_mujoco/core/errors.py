"""Exceptions raised by pm_mujoco."""

from __future__ import annotations

__all__ = ["DIVERGENCE_KINDS", "DivergenceError", "ParameterError"]

#: The kinds of failure a run can end with (:attr:`DivergenceError.kind`).
DIVERGENCE_KINDS = ("end stop", "non-finite state", "MuJoCo instability")


class ParameterError(ValueError):
    """A bad value of a named parameter: ``Parameter `name`: detail``.

    Raised by the input checks (:func:`pm_mujoco.core.params.check_range` and the others);
    a :class:`ValueError`, so ``except ValueError`` catches it. The command line renders it
    with the flag that sets ``name`` (:data:`pm_mujoco.cli.common.PARAMETER_FLAGS`).

    Parameters
    ----------
    name : str
        The parameter (a Python argument or field name, e.g. ``"control_rate_hz"``).
    detail : str
        What is wrong and what is expected, e.g. ``"must be in (0, 10000] Hz, got -1.0"``.

    Attributes
    ----------
    name, detail : str
    """

    def __init__(self, name: str, detail: str) -> None:
        self.name = str(name)
        self.detail = str(detail)
        super().__init__(f"Parameter `{self.name}`: {self.detail}")

    def __reduce__(self):  # pickles (a Dask worker's error) with both arguments
        return type(self), (self.name, self.detail)

    def renamed(self, label: str) -> str:
        """The message with ``label`` (e.g. a flag, ``"--rate"``) in place of ``Parameter `name```."""
        return f"{label}: {self.detail}"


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
            raise ParameterError("kind", f"must be one of {', '.join(DIVERGENCE_KINDS)}, got {kind!r}")
        self.kind = kind
        self.reason = reason
        self.time_s = float(time_s)
        self.x_m = float(x_m)
        self.xd_m_per_s = float(xd_m_per_s)
        super().__init__(
            f"diverged at t={self.time_s:.3f} s: {kind}: {reason} "
            f"(x={self.x_m * 1e3:.3f} mm, xd={self.xd_m_per_s * 1e3:.3f} mm/s)"
        )
