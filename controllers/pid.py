"""A discrete PID pressure controller with a gravity-holding bias and anti-windup.

Error convention (opposite to the NDOBC's): ``e = xr - x`` [m], so positive error asks for
more pressure. Per sample::

    P = p_offset + kp*e + ki*I + kd*D                       [Pa]

* ``I`` [m*s]: backward-rectangle integral, ``I_k = I_{k-1} + dt_s*e_k``.
* ``D`` [m/s]: ``derivative="measured"`` uses ``xrd - xd`` (the measured velocity, no
  differentiation of noise-free position); ``derivative="filtered"`` uses a first-order
  filtered backward difference of the error, the backward-Euler discretisation of
  ``s/(Tf*s + 1)``: ``D_k = (Tf*D_{k-1} + e_k - e_{k-1}) / (Tf + dt_s)`` with ``D_0 = 0``
  (no derivative kick at the first sample). With ``derivative="measured"`` and
  ``Tf > 0`` the measured derivative is low-passed the same way,
  ``D_k = (Tf*D_{k-1} + dt_s*(xrd - xd)_k) / (Tf + dt_s)``, starting at ``D_0 = (xrd - xd)_0``.
* Anti-windup by conditional integration: the integral is not advanced at a sample where the
  command computed with the integral as it stands (before this sample's update) is at or
  beyond a limit of ``pressure_limits_pa`` and the error has the sign that pushes it
  further out (``e > 0`` at/above the max, ``e < 0`` at/below the min). The integral can
  thus pass the limit by at most one step, ``ki*dt_s*|e|``. Frozen samples are counted in
  ``flags["integral_frozen"]``. The controller's ``pressure_limits_pa`` should equal the
  plant's supply limits.
* ``p_offset`` [Pa]: a constant feed-forward bias, by default the pressure that holds the
  model's mass at ``x = 0`` without friction (``model.holding_pressure_pa(0.0)``, about
  154.9 kPa for set C). It is not adapted to the reference; the integral removes the rest.
"""

from __future__ import annotations

import math

from pm_mujoco.params import MuscleParams, check_finite, check_range, muscle_set

from .base import DEFAULT_PRESSURE_LIMITS_PA, Controller, raise_non_finite

__all__ = ["PID"]

_isfinite = math.isfinite
_DERIVATIVE_MODES = ("measured", "filtered")


class PID(Controller):
    """Discrete PID on the position error with a constant pressure bias.

    Parameters
    ----------
    kp : float
        Proportional gain [Pa/m], >= 0.
    ki : float
        Integral gain [Pa/(m*s)], >= 0.
    kd : float
        Derivative gain [Pa*s/m], >= 0.
    dt_s : float
        Control period [s], in (0, 1]; the integration and differencing step.
    p_offset_pa : float, optional
        Constant bias [Pa]; default ``model.holding_pressure_pa(0.0)`` (set C: 154.9 kPa).
    pressure_limits_pa : (float, float)
        (min, max) commanded pressure [Pa]; default (0, 6e5). Also the anti-windup limits.
    derivative : {"measured", "filtered"}
        Source of the derivative term; see the module docstring.
    derivative_filter_s : float
        Derivative filter time constant ``Tf`` [s], in [0, 10]; must be > 0 for
        ``"filtered"``. With ``"measured"``, 0 (default) means unfiltered.
    model : MuscleParams, optional
        Only used for the default ``p_offset_pa``; default ``muscle_set("C")``.
    name : str
        Label; default ``"PID"``.

    Notes
    -----
    ``t_s`` is only checked for finiteness: the integral and the difference use ``dt_s``, so
    call ``compute()`` exactly once per control period.
    """

    _STATE_ATTRS = ("_started", "_integral", "_d", "_e_prev", "_applied_pa", "_last_command_pa")

    def __init__(
        self,
        *,
        kp: float,
        ki: float,
        kd: float,
        dt_s: float = 0.01,
        p_offset_pa: float | None = None,
        pressure_limits_pa: tuple[float, float] = DEFAULT_PRESSURE_LIMITS_PA,
        derivative: str = "measured",
        derivative_filter_s: float = 0.0,
        model: MuscleParams | None = None,
        name: str = "PID",
    ) -> None:
        super().__init__(dt_s=dt_s, pressure_limits_pa=pressure_limits_pa, name=name)
        self._kp = check_range("kp", kp, 0.0, unit="Pa/m")
        self._ki = check_range("ki", ki, 0.0, unit="Pa/(m*s)")
        self._kd = check_range("kd", kd, 0.0, unit="Pa*s/m")
        if derivative not in _DERIVATIVE_MODES:
            raise ValueError(
                f"Parameter `derivative`: must be one of {', '.join(_DERIVATIVE_MODES)}, got {derivative!r}"
            )
        self._derivative = derivative
        self._tf = check_range("derivative_filter_s", derivative_filter_s, 0.0, 10.0, unit="s")
        if derivative == "filtered" and self._tf <= 0.0:
            raise ValueError(
                f"Parameter `derivative_filter_s`: must be > 0 s with derivative='filtered', got {self._tf!r}"
            )
        if p_offset_pa is None:
            if model is None:
                model = muscle_set("C")
            if not isinstance(model, MuscleParams):
                raise ValueError(f"Parameter `model`: must be a MuscleParams, got {type(model).__name__}")
            p_offset_pa = model.holding_pressure_pa(0.0)
        self._p_offset = check_finite("p_offset_pa", p_offset_pa)
        self._measured = derivative == "measured"
        self.flags["integral_frozen"] = 0
        self.reset()

    # -- configuration ------------------------------------------------------------------
    @property
    def kp(self) -> float:
        """Proportional gain [Pa/m]."""
        return self._kp

    @property
    def ki(self) -> float:
        """Integral gain [Pa/(m*s)]."""
        return self._ki

    @property
    def kd(self) -> float:
        """Derivative gain [Pa*s/m]."""
        return self._kd

    @property
    def p_offset_pa(self) -> float:
        """Constant pressure bias [Pa]."""
        return self._p_offset

    @property
    def derivative(self) -> str:
        """``"measured"`` or ``"filtered"``."""
        return self._derivative

    @property
    def derivative_filter_s(self) -> float:
        """Derivative filter time constant [s]."""
        return self._tf

    # -- state ----------------------------------------------------------------------------
    @property
    def integral_m_s(self) -> float:
        """The error integral ``I`` after the latest sample [m*s]."""
        return self._integral

    @property
    def derivative_m_per_s(self) -> float:
        """The derivative term ``D`` of the latest sample [m/s] (0 before the first)."""
        return self._d

    def reset(self) -> None:
        """Zero the integral, the derivative state and the counters."""
        super().reset()
        self._integral = 0.0
        self._d = 0.0
        self._e_prev = 0.0
        self._started = False

    def compute(
        self,
        t_s: float,
        x_m: float,
        xd_m_per_s: float,
        xr_m: float,
        xrd_m_per_s: float,
        xrdd_m_per_s2: float,
    ) -> float:
        """PID pressure for one sample [Pa], clamped; see :meth:`Controller.compute`."""
        x = float(x_m)
        xd = float(xd_m_per_s)
        xr = float(xr_m)
        xrd = float(xrd_m_per_s)
        if not (
            _isfinite(x)
            and _isfinite(xd)
            and _isfinite(xr)
            and _isfinite(xrd)
            and _isfinite(float(xrdd_m_per_s2))
            and _isfinite(float(t_s))
        ):
            raise_non_finite(t_s, x, xd, xr, xrd, xrdd_m_per_s2)
        dt = self._dt_s
        tf = self._tf
        e = xr - x
        if self._measured:
            d = xrd - xd
            if tf > 0.0 and self._started:
                d = (tf * self._d + dt * d) / (tf + dt)
        elif self._started:
            d = (tf * self._d + (e - self._e_prev)) / (tf + dt)
        else:
            d = 0.0
        self._d = d
        self._e_prev = e
        self._started = True
        base = self._p_offset + self._kp * e + self._kd * d
        # Conditional integration: hold the integral if the output with the integral as it
        # stands is already at or past a limit and the error pushes further out.
        p_held = base + self._ki * self._integral
        if (p_held >= self._p_max and e > 0.0) or (p_held <= self._p_min and e < 0.0):
            self.flags["integral_frozen"] += 1
            return self._finish(p_held)
        self._integral += dt * e
        return self._finish(base + self._ki * self._integral)
