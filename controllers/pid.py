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
  thus pass the limit by at most one step, ``ki*dt_s*|e|``. The pressure the plant applied
  (``notify_applied``) counts too: if the previous sample's applied pressure was below the
  previous (clamped) command, a tighter supply held it, and a positive error does not
  advance the integral; likewise above the command and a negative error. (A tolerance of
  10 Pa, ``APPLIED_TOLERANCE_PA``, absorbs rounding and the linearisation's steps.) Frozen
  samples are counted in ``flags["integral_frozen"]``.
* The feedforward ``p_offset`` [Pa], one of two:

  - ``feedforward="model"``: the inverse model along the reference,
    ``P_ff = (M*xrdd + B0*xrd + K0*xr + M*g - F0)/(F1 - B1*xrd - K1*xr)``
    (:func:`pm_mujoco.core.force_law.inverse_model_pressure` on the controller's model), the same
    feedforward the NDOBC's eq. 24 contains. The PID is feedback around it.
  - ``feedforward="constant"`` (the plain PID): a constant bias, by default the pressure that
    holds the model's mass at ``x = 0`` without friction (``model.holding_pressure_pa(0.0)``,
    about 154.9 kPa for set C). It is not adapted to the reference; the integral removes
    the rest.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pm_mujoco.core.arrays import clip, where
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import inverse_model_pressure
from pm_mujoco.core.friction import FrictionModel, friction_force
from pm_mujoco.core.params import MuscleParams, check_finite, check_range, muscle_set

from .base import DEFAULT_PRESSURE_LIMITS_PA, Controller

__all__ = ["PID", "PIDParams", "PIDState", "pid_law"]

_DERIVATIVE_MODES = ("measured", "filtered")
#: Accepted values of the PID's ``feedforward``.
FEEDFORWARD_MODES = ("model", "constant")

#: How far the applied pressure must lie below (above) the command before the plant counts as
#: holding it [Pa]: far above rounding (normalised actions) and the finite-difference steps of
#: :mod:`pm_mujoco.design.stability` (about 0.3 Pa), far below a real supply limit (kPa).
APPLIED_TOLERANCE_PA = 10.0


class PIDParams(NamedTuple):
    """The fixed parameters of :func:`pid_law`."""

    kp: float  #: [Pa/m]
    ki: float  #: [Pa/(m*s)]
    kd: float  #: [Pa*s/m]
    p_offset_pa: float  #: constant bias [Pa]
    dt_s: float  #: control period [s]
    tf_s: float  #: derivative filter time constant [s]
    measured: bool  #: derivative from the measured velocity (else filtered difference)
    p_min_pa: float  #: anti-windup limits [Pa]
    p_max_pa: float
    applied_tolerance_pa: float  #: applied below/above the command by more than this: held by the plant
    feedforward_model: MuscleParams | None = None  #: inverse-model feedforward on this model (else p_offset_pa)
    friction: FrictionModel | None = None  #: the feedforward model's friction along the reference (None: none)


class PIDState(NamedTuple):
    """The memory of :func:`pid_law` between samples."""

    started: bool
    integral: float  #: error integral I [m*s]
    d: float  #: derivative term D [m/s]
    e_prev: float  #: previous error [m]
    command: float  #: previous command, clamped to the controller's limits [Pa] (NaN before the first)


def pid_law(g: PIDParams, s: PIDState, x, xd, xr, xrd, xrdd, p_applied):
    """The PID of the module docstring for one sample; one lane (floats) or N (arrays).

    Returns
    -------
    pressure : float or ndarray
        The unclamped command [Pa].
    state : PIDState
    events : (integral_frozen,)
        Whether conditional integration held the integral this sample.
    """
    dt = g.dt_s
    tf = g.tf_s
    e = xr - x
    if g.measured:
        d = xrd - xd
        if tf > 0.0:
            d = where(s.started, (tf * s.d + dt * d) / (tf + dt), d)
    else:
        d = where(s.started, (tf * s.d + (e - s.e_prev)) / (tf + dt), 0.0)
    if g.feedforward_model is None:
        feedforward = g.p_offset_pa
    elif g.friction is None:
        feedforward = inverse_model_pressure(g.feedforward_model, xr, xrd, xrdd)
    else:
        feedforward = inverse_model_pressure(g.feedforward_model, xr, xrd, xrdd, friction_force(g.friction, xrd))
    base = feedforward + g.kp * e + g.kd * d
    # Conditional integration: hold the integral if the output with the integral as it
    # stands is already at or past a limit and the error pushes further out.
    p_held = base + g.ki * s.integral
    held_low = p_applied < s.command - g.applied_tolerance_pa  # the plant applied less: a tighter supply
    held_high = p_applied > s.command + g.applied_tolerance_pa
    frozen = (((p_held >= g.p_max_pa) | held_low) & (e > 0.0)) | (((p_held <= g.p_min_pa) | held_high) & (e < 0.0))
    integral = where(frozen, s.integral, s.integral + dt * e)
    pressure = where(frozen, p_held, base + g.ki * integral)
    return pressure, PIDState(True, integral, d, e, clip(pressure, g.p_min_pa, g.p_max_pa)), (frozen,)


class PID(Controller):
    """Discrete PID on the position error with a constant pressure bias.

    The law is :func:`pid_law`; this class validates the parameters and keeps the state.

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
        Constant bias [Pa] of ``feedforward="constant"``; default
        ``model.holding_pressure_pa(0.0)`` (set C: 154.9 kPa).
    feedforward : {"constant", "model"}
        ``"model"``: the inverse-model feedforward along the reference on ``model`` (the
        fair comparison with NDOBC); ``"constant"`` (default here; ``make_controller("pid-plain")``):
        the constant bias ``p_offset_pa``.
    friction : FrictionModel, optional
        The model's friction (:mod:`pm_mujoco.core.friction`) in the inverse-model feedforward;
        only with ``feedforward="model"`` (the constant bias has no model along the reference).
        Default None (none).
    pressure_limits_pa : (float, float)
        (min, max) commanded pressure [Pa]; default (0, 6e5). Also the anti-windup limits.
    derivative : {"measured", "filtered"}
        Source of the derivative term; see the module docstring.
    derivative_filter_s : float
        Derivative filter time constant ``Tf`` [s], in [0, 10]; must be > 0 for
        ``"filtered"``. With ``"measured"``, 0 (default) means unfiltered.
    model : MuscleParams, optional
        The controller's model: the default ``p_offset_pa``, and the model a run's true
        lumped disturbance is measured against; default ``muscle_set("C")``.
    name : str
        Label; default ``"PID"``.

    Notes
    -----
    ``t_s`` is only checked for finiteness: the integral and the difference use ``dt_s``, so
    call ``compute()`` exactly once per control period.
    """

    law = staticmethod(pid_law)
    EVENTS = ("integral_frozen",)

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
        feedforward: str = "constant",
        friction: FrictionModel | None = None,
        name: str = "PID",
    ) -> None:
        super().__init__(dt_s=dt_s, pressure_limits_pa=pressure_limits_pa, name=name)
        kp = check_range("kp", kp, 0.0, unit="Pa/m")
        ki = check_range("ki", ki, 0.0, unit="Pa/(m*s)")
        kd = check_range("kd", kd, 0.0, unit="Pa*s/m")
        if derivative not in _DERIVATIVE_MODES:
            raise ParameterError("derivative", f"must be one of {', '.join(_DERIVATIVE_MODES)}, got {derivative!r}")
        tf = check_range("derivative_filter_s", derivative_filter_s, 0.0, 10.0, unit="s")
        if derivative == "filtered" and tf <= 0.0:
            raise ParameterError("derivative_filter_s", f"must be > 0 s with derivative='filtered', got {tf!r}")
        if model is None:
            model = muscle_set("C")
        if not isinstance(model, MuscleParams):
            raise ParameterError("model", f"must be a MuscleParams, got {type(model).__name__}")
        if feedforward not in FEEDFORWARD_MODES:
            raise ParameterError("feedforward", f"must be one of {', '.join(FEEDFORWARD_MODES)}, got {feedforward!r}")
        if feedforward == "model" and p_offset_pa is not None:
            raise ParameterError("p_offset_pa", "only for feedforward='constant' (the model gives the bias)")
        if friction is not None:
            if not isinstance(friction, FrictionModel):
                raise ParameterError("friction", f"must be a FrictionModel or None, got {friction!r}")
            if feedforward != "model":
                raise ParameterError(
                    "friction", "only for feedforward='model' (a constant bias has no model of the reference)"
                )
        self._model = model
        self._feedforward = feedforward
        if p_offset_pa is None:
            p_offset_pa = model.holding_pressure_pa(0.0)
        self._derivative = derivative
        p_min, p_max = self.pressure_limits_pa
        self._params = PIDParams(
            kp=kp,
            ki=ki,
            kd=kd,
            p_offset_pa=check_finite("p_offset_pa", p_offset_pa),
            dt_s=self.dt_s,
            tf_s=tf,
            measured=derivative == "measured",
            p_min_pa=p_min,
            p_max_pa=p_max,
            applied_tolerance_pa=APPLIED_TOLERANCE_PA,
            feedforward_model=model if feedforward == "model" else None,
            friction=friction,
        )
        self.reset()

    def initial_state(self) -> PIDState:
        """Not started, integral, derivative and previous error 0, no command yet."""
        return PIDState(False, 0.0, 0.0, 0.0, math.nan)

    @property
    def model(self) -> MuscleParams:
        """The controller's model of the muscle (sets the default bias; the model against which
        the true lumped disturbance of a run is measured)."""
        return self._model

    # -- configuration ------------------------------------------------------------------
    @property
    def kp(self) -> float:
        """Proportional gain [Pa/m]."""
        return self._params.kp

    @property
    def ki(self) -> float:
        """Integral gain [Pa/(m*s)]."""
        return self._params.ki

    @property
    def kd(self) -> float:
        """Derivative gain [Pa*s/m]."""
        return self._params.kd

    @property
    def p_offset_pa(self) -> float:
        """Constant pressure bias [Pa]."""
        return self._params.p_offset_pa

    @property
    def feedforward(self) -> str:
        """``"model"`` (inverse model along the reference) or ``"constant"`` (``p_offset_pa``)."""
        return self._feedforward

    @property
    def friction(self) -> FrictionModel | None:
        """The feedforward model's friction (None: none)."""
        return self._params.friction

    @property
    def derivative(self) -> str:
        """``"measured"`` or ``"filtered"``."""
        return self._derivative

    @property
    def derivative_filter_s(self) -> float:
        """Derivative filter time constant [s]."""
        return self._params.tf_s

    # -- state ----------------------------------------------------------------------------
    @property
    def integral_m_s(self) -> float:
        """The error integral ``I`` after the latest sample [m*s]."""
        return self._state.integral

    @property
    def derivative_m_per_s(self) -> float:
        """The derivative term ``D`` of the latest sample [m/s] (0 before the first)."""
        return self._state.d
