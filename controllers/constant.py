"""A controller that commands a fixed pressure (open loop), e.g. the gravity-holding one."""

from __future__ import annotations

from typing import NamedTuple

from pm_mujoco.core.params import MuscleParams, check_finite, muscle_set

from .base import DEFAULT_PRESSURE_LIMITS_PA, Controller

__all__ = ["ConstantPressure", "constant_law"]


class ConstantParams(NamedTuple):
    """The fixed parameter of :func:`constant_law`."""

    pressure_pa: float


def constant_law(g: ConstantParams, s, x, xd, xr, xrd, xrdd, p_applied):
    """The configured pressure [Pa], whatever the inputs; no state, no events."""
    return g.pressure_pa, s, ()


class ConstantPressure(Controller):
    """Command the same gauge pressure at every sample (law: :func:`constant_law`).

    Parameters
    ----------
    pressure_pa : float
        The pressure [Pa], finite. Clamped to ``pressure_limits_pa`` at every sample (and
        counted in ``flags["saturated"]`` if outside).
    dt_s : float
        Control period [s], in (0, 1].
    pressure_limits_pa : (float, float)
        (min, max) commanded pressure [Pa]; default (0, 6e5).
    name : str
        Label; default ``"constant"``.
    """

    law = staticmethod(constant_law)

    def __init__(
        self,
        pressure_pa: float,
        *,
        dt_s: float = 0.01,
        pressure_limits_pa: tuple[float, float] = DEFAULT_PRESSURE_LIMITS_PA,
        name: str = "constant",
    ) -> None:
        super().__init__(dt_s=dt_s, pressure_limits_pa=pressure_limits_pa, name=name)
        self._params = ConstantParams(check_finite("pressure_pa", pressure_pa))

    @classmethod
    def holding(cls, model: MuscleParams | None = None, x_m: float = 0.0, **kwargs) -> ConstantPressure:
        """The pressure that holds ``model``'s mass at ``x_m`` [m] without friction.

        ``model`` defaults to ``muscle_set("C")`` (154.9 kPa at ``x_m = 0``); ``kwargs`` go to
        the constructor.
        """
        model = muscle_set("C") if model is None else model
        kwargs.setdefault("name", "holding")
        return cls(model.holding_pressure_pa(x_m), **kwargs)

    @property
    def pressure_pa(self) -> float:
        """The configured (unclamped) pressure [Pa]."""
        return self._params.pressure_pa
