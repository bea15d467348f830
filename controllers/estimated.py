"""Any controller on a rig: the estimator of :mod:`controllers.estimator` in front of its law.

:class:`Estimated` wraps a controller (NDOBC without its own observer, the PID, ...). Per
sample ``k`` its law (:func:`estimated_law`)

1. runs the estimator on the (delayed, quantised) position and the mean chamber pressure of
   the last hold, giving ``x_hat, xd_hat, w_hat`` at ``k``;
2. with ``start_blend_s = Tb > 0``, starts softly: the offset ``o = x_hat_0 - xr_0`` between
   the first estimate and the reference is faded out over ``Tb``,
   ``xr <- xr + o*phi(t/Tb)`` with the quintic ``phi(u) = 1 - (10u^3 - 15u^4 + 6u^5)`` for
   ``u < 1`` (0 after), and its first two derivatives added to ``xrd``, ``xrdd``. A rig
   takes over at rest wherever the mass is and approaches the reference without a jump: no
   bang-bang between the supply limits, and the overshoot stays small. After ``Tb`` the
   reference is the true one;
3. advances the reference by ``advance_s`` (default half a period: the zero-order hold acts,
   on average, half a period after the sample), ``xr + a*xrd + a^2/2*xrdd``, ``xrd + a*xrdd``;
4. with ``use_disturbance`` (the rig NDOBC), enters ``w_hat`` as an acceleration offset of the
   reference, ``xrdd - w_hat/M``. Eq. 24's ``H0`` contains ``M*xrdd``, so this is exactly
   ``P = (H0 - K*ed - w_hat)/H1``: the estimator replaces the seed's observer;
5. runs the wrapped law on ``x_hat, xd_hat`` and that reference; its output is the chamber
   pressure wanted over the next hold, ``P_des``;
6. with a valve lag (time constant ``tau``) compensates it: a first-order chamber starting at
   ``P_ch`` and driven by ``u`` has the hold mean ``u + (P_ch - u)*f``,
   ``f = (tau/T)*(1 - exp(-T/tau))``. The mean equals ``P_des`` for
   ``u = P_des + f/(1 - f)*(P_des - P_ch)``; ``valve_compensation`` in [0, 1] scales that lead
   (1: full, 0: none). ``P_ch``, the chamber pressure at ``k``, follows from the last hold's
   mean and the valve model.

Friction in the model: when the wrapped controller has one (its ``friction``,
:mod:`pm_mujoco.core.friction`), its law adds the model's friction along the reference it is given
(``xrd`` advanced, step 3) and the estimator's model (1) has the same force during that hold
(:mod:`controllers.estimator`, a known input like the hold's pressure): the friction is in the
model on both sides, so the estimator's ``w`` carries only what the model leaves out and nothing is
cancelled twice. The force of the latest hold is memory (``est_friction_n``).

With the estimator's stiffness term (``stiffness_rate`` > 0, off by default;
:mod:`controllers.estimator`) the disturbance of step 4 is the one at ``x_hat``,
``w_hat + w1*(x_hat - xc)``, and ``w1`` adapts only once the soft start is over.

The wrapped law sees, as the pressure applied during the last sample, its own clamped output
moved by what the supply took off the total command: anti-windup from the applied pressure
works through the wrapper.
"""

from __future__ import annotations

import copy
import math
from functools import cache
from typing import NamedTuple

from pm_mujoco.core.arrays import clip, where
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import inverse_model_pressure
from pm_mujoco.core.friction import FrictionModel, friction_force
from pm_mujoco.core.params import MuscleParams, check_range

from .base import Controller
from .estimator import (
    EstimatorParams,
    estimator_params,
    estimator_state_type,
    estimator_step,
    initial_estimator_state,
    stiffness_slope_n_per_m,
)
from .ndobc import NDOBC

__all__ = ["Estimated", "EstimatedParams", "estimated_law"]

_OWN_FIELDS = ("est_offset_m", "est_time_s", "est_chamber_pa", "est_total_command_pa", "est_law_command_pa")
#: The own field added with a friction model: the model's friction force of the latest hold [N].
_FRICTION_FIELD = "est_friction_n"


class EstimatedParams(NamedTuple):
    """The fixed parameters of :func:`estimated_law`."""

    est: EstimatorParams
    inner_law: object  #: the wrapped controller's law function
    inner: tuple  #: its parameters
    inner_state_type: type
    state_type: type
    n_est: int  #: number of estimator state fields
    model: MuscleParams  #: the controller's model (the start pressure)
    M: float  #: model mass [kg]
    use_disturbance: bool
    advance_s: float  #: reference advance [s]
    blend_s: float  #: soft-start time Tb [s] (0: none)
    dt_s: float  #: control period [s]
    lag: bool  #: a valve lag is modelled
    a: float  #: exp(-T/tau)
    f: float  #: hold-mean factor (tau/T)*(1 - exp(-T/tau))
    lead: float  #: valve_compensation * f/(1 - f)
    p_min_pa: float
    p_max_pa: float
    friction: FrictionModel | None = None  #: the wrapped law's friction model (also in the estimator's)


@cache
def _state_type(delay: int, inner_state_type: type, friction: bool = False, stiffness: bool = False) -> type:
    """The flat state: the estimator's fields, the inner law's (``inner_...``), then :data:`_OWN_FIELDS`.

    With ``friction`` the estimator's friction fields and, last, ``est_friction_n``; with
    ``stiffness`` the estimator's stiffness fields. It pickles by value, as
    ``(_state, (delay, inner_state_type, values))`` (with friction, ``True`` after them; with the
    stiffness term ``friction, True``; the inner state type is a module-level class, pickled by
    reference).
    """
    est_fields = estimator_state_type(delay, friction, stiffness)._fields
    inner_fields = tuple(f"inner_{f}" for f in inner_state_type._fields)
    own = (*_OWN_FIELDS, _FRICTION_FIELD) if friction else _OWN_FIELDS
    name = (
        f"EstimatedState{delay}_{inner_state_type.__name__}"
        + ("_friction" if friction else "")
        + ("_stiffness" if stiffness else "")
    )
    state = NamedTuple(name, [(f, object) for f in (*est_fields, *inner_fields, *own)])
    state.__module__ = __name__
    if stiffness:
        state.__reduce__ = lambda self: (_state, (delay, inner_state_type, tuple(self), friction, True))
    elif friction:
        state.__reduce__ = lambda self: (_state, (delay, inner_state_type, tuple(self), True))
    else:
        state.__reduce__ = lambda self: (_state, (delay, inner_state_type, tuple(self)))
    return state


def _state(delay: int, inner_state_type: type, values, friction: bool = False, stiffness: bool = False) -> tuple:
    """A state of :func:`_state_type` with field values ``values`` (what unpickling calls)."""
    return _state_type(delay, inner_state_type, friction, stiffness)(*values)


def estimated_law(g: EstimatedParams, s, y, xd_measured, xr, xrd, xrdd, p_applied):
    """One sample of the module docstring; one lane (floats) or N (arrays).

    ``xd_measured`` is ignored (the estimator gives the velocity); ``p_applied`` is the mean
    chamber pressure of the last hold [Pa].
    """
    ne = g.n_est
    friction = g.friction is not None
    end = -6 if friction else -5
    est_state = estimator_state_type(g.est.delay, friction, g.est.stiffness)(*s[:ne])
    inner_state = g.inner_state_type(*s[ne:end])
    offset_prev, time_prev, chamber_prev, command_prev, inner_prev = s[-6:-1] if friction else s[-5:]
    started = est_state.started
    p_start = inverse_model_pressure(g.model, y, 0.0, 0.0)
    # the latest hold's model friction (used with a friction model); the stiffness term (if any)
    # adapts once the soft start is over
    x, xd, w, est_state = estimator_step(
        g.est, est_state, y, p_applied, p_start, s[-1] if friction else 0.0, time_prev >= g.blend_s
    )
    # the soft start's clock stops at Tb and its offset is dropped there: after the start the
    # law has no memory of it (and the period map of pm_mujoco.design.stability a fixed point)
    later = time_prev + g.dt_s
    t = where(started, where(later < g.blend_s, later, g.blend_s), 0.0)
    offset = where(started, where(time_prev >= g.blend_s, 0.0, offset_prev), x - xr)
    if g.blend_s > 0.0:  # phase s = t/Tb in [0, 1] (t stops at Tb)
        tb = g.blend_s
        s1 = t / tb
        s2 = s1 * s1
        xr = xr + offset * (1.0 - s1 * s2 * (10.0 - 15.0 * s1 + 6.0 * s2))
        xrd = xrd - offset * (30.0 * s2 * (1.0 - 2.0 * s1 + s2)) / tb
        xrdd = xrdd - offset * (60.0 * s1 * (1.0 - 3.0 * s1 + 2.0 * s2)) / (tb * tb)
    if g.lag:
        # the command the supply took during the last hold, and the chamber pressure now
        supplied = (p_applied - g.f * chamber_prev) / (1.0 - g.f)
        chamber = where(started, supplied + (chamber_prev - supplied) * g.a, p_start)
    else:
        supplied = p_applied
        chamber = where(started, p_applied, p_start)
    a = g.advance_s
    xr_a = xr + a * xrd + (0.5 * a * a) * xrdd
    xrd_a = xrd + a * xrdd
    xrdd_a = xrdd - w / g.M if g.use_disturbance else xrdd
    inner_applied = where(started, inner_prev + (supplied - command_prev), p_applied)
    p_des, inner_state, events = g.inner_law(g.inner, inner_state, x, xd, xr_a, xrd_a, xrdd_a, inner_applied)
    u = p_des + g.lead * (p_des - chamber) if g.lag else p_des
    own = (offset, t, chamber, clip(u, g.p_min_pa, g.p_max_pa), clip(p_des, g.p_min_pa, g.p_max_pa))
    if friction:  # the force the wrapped law's model puts on the next hold (the estimator's next input)
        own = (*own, friction_force(g.friction, xrd_a))
    return u, g.state_type(*est_state, *inner_state, *own), events


class Estimated(Controller):
    """A controller behind the rig estimator (see the module docstring).

    Parameters
    ----------
    inner : Controller
        The wrapped controller, with a law function and a ``model`` (NDOBC with
        ``use_observer=False``, or a PID). Its period and pressure limits are used.
    bandwidth_rad_s : float
        Estimator bandwidth [rad/s] (:func:`controllers.estimator.estimator_params`).
    delay_samples : int
        The rig's position delay [samples], in [0, 10].
    valve_time_constant_s : float
        The rig's chamber-pressure time constant [s], in [0, 0.2]; 0: no lag.
    valve_compensation : float
        Share of the valve-lag lead, in [0, 1].
    advance_s : float, optional
        Reference advance [s], in [0, 0.1]; default half a period.
    start_blend_s : float
        Soft-start time [s], in [0, 10]; 0 (default) starts on the reference at once.
    use_disturbance : bool, optional
        Feed the disturbance estimate to the law; default True for NDOBC, False otherwise.
    substeps : int
        RK4 steps per period of the estimator's prediction.
    disturbance_bandwidth_rad_s : float, optional
        The disturbance estimate's own bandwidth [rad/s]; default ``bandwidth_rad_s``.
    stiffness_rate, stiffness_mean_s, stiffness_max_n_per_m, stiffness_centre_m
        The estimator's stiffness term (:func:`controllers.estimator.estimator_params`); rate 0
        (default): none. Its slope adapts only after the soft start.
    name : str, optional
        Default the inner controller's name with ``" + estimator"``.
    """

    def __init__(
        self,
        inner: Controller,
        *,
        bandwidth_rad_s: float,
        delay_samples: int = 0,
        valve_time_constant_s: float = 0.0,
        valve_compensation: float = 1.0,
        advance_s: float | None = None,
        start_blend_s: float = 0.0,
        use_disturbance: bool | None = None,
        substeps: int = 5,
        disturbance_bandwidth_rad_s: float | None = None,
        stiffness_rate: float = 0.0,
        stiffness_mean_s: float = 1.0,
        stiffness_max_n_per_m: float = 5000.0,
        stiffness_centre_m: float | None = None,
        name: str | None = None,
    ) -> None:
        if not isinstance(inner, Controller) or type(inner).law is Controller.law:
            raise ParameterError("inner", f"must be a controller with a law function, got {inner!r}")
        model = getattr(inner, "model", None)
        if not isinstance(model, MuscleParams):
            raise ParameterError("inner", f"must have a model (NDOBC, PID), got {type(inner).__name__}")
        if use_disturbance is None:
            use_disturbance = isinstance(inner, NDOBC) and not inner.use_observer
        if use_disturbance and isinstance(inner, NDOBC) and inner.use_observer:
            raise ParameterError(
                "use_disturbance", "an NDOBC with its own observer takes no second disturbance estimate"
            )
        if not isinstance(use_disturbance, bool):
            raise ParameterError("use_disturbance", f"must be a bool, got {use_disturbance!r}")
        friction = getattr(inner, "friction", None)
        if friction is not None and not isinstance(friction, FrictionModel):
            raise ParameterError("inner", f"its friction must be a FrictionModel or None, got {friction!r}")
        dt = inner.dt_s
        super().__init__(
            dt_s=dt,
            pressure_limits_pa=inner.pressure_limits_pa,
            name=name if name is not None else f"{inner.name} + estimator",
        )
        self.EVENTS = inner.EVENTS
        self.flags = {"saturated": 0, **{key: 0 for key in inner.EVENTS}}
        self._inner = inner
        est = estimator_params(
            model,
            dt_s=dt,
            bandwidth_rad_s=bandwidth_rad_s,
            delay_samples=delay_samples,
            substeps=substeps,
            disturbance_bandwidth_rad_s=disturbance_bandwidth_rad_s,
            friction=friction is not None,
            stiffness_rate=stiffness_rate,
            stiffness_mean_s=stiffness_mean_s,
            stiffness_max_n_per_m=stiffness_max_n_per_m,
            stiffness_centre_m=stiffness_centre_m,
        )
        tau = check_range("valve_time_constant_s", valve_time_constant_s, 0.0, 0.2, unit="s")
        comp = check_range("valve_compensation", valve_compensation, 0.0, 1.0)
        advance = dt / 2.0 if advance_s is None else check_range("advance_s", advance_s, 0.0, 0.1, unit="s")
        a = math.exp(-dt / tau) if tau > 0.0 else 0.0
        f = tau / dt * (1.0 - a) if tau > 0.0 else 0.0
        inner_state_type = type(inner.initial_state())
        p_min, p_max = inner.pressure_limits_pa
        self._params = EstimatedParams(
            est=est,
            inner_law=type(inner).law,
            inner=inner.params,
            inner_state_type=inner_state_type,
            state_type=_state_type(delay_samples, inner_state_type, friction is not None, est.stiffness),
            n_est=len(estimator_state_type(delay_samples, friction is not None, est.stiffness)._fields),
            model=model,
            M=model.mass_kg,
            use_disturbance=use_disturbance,
            advance_s=advance,
            blend_s=check_range("start_blend_s", start_blend_s, 0.0, 10.0, unit="s"),
            dt_s=dt,
            lag=tau > 0.0,
            a=a,
            f=f,
            lead=comp * f / (1.0 - f) if tau > 0.0 else 0.0,
            p_min_pa=p_min,
            p_max_pa=p_max,
            friction=friction,
        )
        self._valve_time_constant_s = tau
        self._valve_compensation = comp
        self.reset()

    law = staticmethod(estimated_law)

    def initial_state(self):
        """Estimator not started, the inner controller's initial state, no chamber estimate."""
        g = self._params
        inner = self._inner.initial_state()
        friction = g.friction is not None
        own = (0.0, 0.0, math.nan, math.nan, math.nan, *((0.0,) if friction else ()))
        return g.state_type(*initial_estimator_state(g.est.delay, friction, g.est.stiffness), *inner, *own)

    def settle_memory(self, memory: dict) -> dict:
        """The soft start over: its clock at ``start_blend_s`` and its offset dropped."""
        out = dict(memory)
        out["est_time_s"] = memory["est_time_s"] * 0.0 + self._params.blend_s
        out["est_offset_m"] = memory["est_offset_m"] * 0.0
        return out

    def linearisation(self, plants) -> tuple[Controller, dict[str, tuple[float, ...]]]:
        """With the stiffness term: a copy that does not adapt, and ``w1`` held per plant.

        At a fixed point of the loop the adaptation is decoupled to first order (its step is a
        product of two deviations from their running means, both 0 there), so the Jacobian is
        block-triangular: the loop with ``w1`` frozen, and the adaptation's own eigenvalues (1 for
        ``w1``, ``1 - T/stiffness_mean_s`` for the means). The period map therefore linearises the
        copy with the rate 0 and holds ``w1`` at the slope it settles to on each plant
        (:func:`controllers.estimator.stiffness_slope_n_per_m`), the means at 0 (unused at rate 0).
        Without the term: this controller and nothing held (:meth:`Controller.linearisation`).
        """
        g = self._params
        if not g.est.stiffness:
            return self, {}
        frozen = self
        if g.est.stiffness_rate != 0.0:  # a frozen copy is its own linearisation
            frozen = copy.deepcopy(self)
            frozen._params = g._replace(est=g.est._replace(stiffness_rate=0.0))
            frozen.reset()
        limit = g.est.stiffness_max_n_per_m
        slopes = tuple(stiffness_slope_n_per_m(g.model, plant, limit) for plant in plants)
        zeros = (0.0,) * len(slopes)
        return frozen, {"w1": slopes, "x_mean": zeros, "w_mean": zeros}

    @staticmethod
    def estimate_of(params: EstimatedParams, state):
        """The estimator's disturbance estimate [N] if the law uses it, else NaN."""
        return state.w if params.use_disturbance else math.nan

    # -- configuration ------------------------------------------------------------------
    @property
    def inner(self) -> Controller:
        """The wrapped controller."""
        return self._inner

    @property
    def model(self) -> MuscleParams:
        """The controller's model (the wrapped controller's)."""
        return self._params.model

    @property
    def friction(self) -> FrictionModel | None:
        """The friction model of the wrapped law and the estimator (None: none)."""
        return self._params.friction

    @property
    def bandwidth_rad_s(self) -> float:
        """Estimator bandwidth [rad/s]."""
        return self._params.est.bandwidth_rad_s

    @property
    def delay_samples(self) -> int:
        """The position delay the estimator predicts over [samples]."""
        return self._params.est.delay

    @property
    def valve_time_constant_s(self) -> float:
        """The valve time constant the compensation assumes [s]."""
        return self._valve_time_constant_s

    @property
    def valve_compensation(self) -> float:
        """Share of the valve-lag lead, in [0, 1]."""
        return self._valve_compensation

    @property
    def estimate(self) -> tuple[float, float, float]:
        """The latest posterior ``(x [m], xd [m/s], w [N])`` (at the latest measured time)."""
        s = self._state
        return s.x, s.xd, s.w

    def __repr__(self) -> str:
        g = self._params
        return (
            f"Estimated({self._inner!r}, bandwidth_rad_s={g.est.bandwidth_rad_s!r}, delay_samples={g.est.delay!r}, "
            f"valve_time_constant_s={self._valve_time_constant_s!r}, valve_compensation={self._valve_compensation!r}, "
            f"advance_s={g.advance_s!r}, start_blend_s={g.blend_s!r}, use_disturbance={g.use_disturbance!r})"
        )
