"""A model-based estimator of ``[x, xd, w]`` for a rig that measures position only, late.

The controller's model with the lumped disturbance ``w`` [N] as a third state::

    M*xdd = F(P) - K(P)*x - B(P)*xd - M*g + w,      dw/dt = 0                 (1)

The rig measures ``y_k = x_{k-d}`` (+ noise, quantised), ``d`` control samples late, and the
mean chamber pressure ``P_j`` of every past hold ``j`` (from a pressure reading and the valve's
time constant; without a valve lag it is the command).

One sample ``k`` of the estimator (period ``T``, ZOH):

1. **predict** the posterior at ``k-d-1`` over one hold to ``k-d``, integrating (1) with RK4
   (``substeps`` steps) at that hold's pressure ``P_{k-d-1}``;
2. **correct** with the measurement: ``s <- s + L*(y_k - x)``, ``L = (l1, l2, l3)``
   [1, 1/s, N/m];
3. **predict over the delay**: ``d`` more holds at ``P_{k-d}, ..., P_{k-1}`` give the
   estimate at ``k``, which the control law uses.

**Friction in the model.** With ``friction`` the model (1) has the friction the controller's model
expects during each hold, ``- f_j`` on the right-hand side, where ``f_j`` [N] is
:func:`pm_mujoco.core.friction.friction_force` of the *reference* velocity the law used for hold
``j`` (given with the hold, like its pressure). ``f_j`` is a known input, not a function of the
estimated state: the Jacobian ``Phi``, and so the gain ``L``, are the same as without it, and a
smooth sign of the estimated velocity (which made the estimate diverge, issue 20) never enters.
``w`` then estimates only what the model leaves out. The holds' forces ``f1 .. fd`` are memory
beside their pressures.

The estimator thus runs in the measurement's (delayed) time and a model-based prediction
bridges the delay, so no term of the law acts on a stale position. The pressures of the last
``d`` holds are its memory besides the posterior.

The gain ``L`` is designed once for the ZOH period: ``(I - L*H)*Phi``, with ``Phi`` the
Jacobian of one prediction step of (1) at the operating point (15 mm held, by default) and
``H = (1, 0, 0)``, gets the eigenvalues ``exp(-bandwidth*T*r)`` for ``r = 1, 1.001, 1.002``
(:func:`controllers.estimator_design.estimator_gain`); the third (the disturbance's) may have
its own bandwidth. The error of a constant disturbance then decays with the bandwidth [rad/s].

At the first sample (or after a reset) there is no prior: the estimate starts at rest at the
measured position with ``w = 0``, and the pressures before the start are taken to be the
model's holding pressure there (the rig's equilibrium start).
"""

from __future__ import annotations

import math
from functools import cache
from typing import NamedTuple

from pm_mujoco.core.arrays import where
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import curve_force, muscle_curves
from pm_mujoco.core.params import MuscleParams, check_range
from pm_mujoco.core.sensing import MAX_DELAY_SAMPLES

from .estimator_design import estimator_gain

__all__ = [
    "DEFAULT_OPERATING_POINT_M",
    "EstimatorParams",
    "estimator_params",
    "estimator_state",
    "estimator_state_type",
    "estimator_step",
    "predict_hold",
]

#: Where the gain is designed: the slider's mid-range hold [m].
DEFAULT_OPERATING_POINT_M = 0.015
#: Default RK4 steps per control period of the prediction.
DEFAULT_SUBSTEPS = 5


class EstimatorParams(NamedTuple):
    """The fixed parameters of :func:`estimator_step`."""

    M: float  #: model mass [kg]
    F0: float  #: [N]
    F1: float  #: [N/Pa]
    K0: float  #: [N/m]
    K1: float  #: [N/(m*Pa)]
    B0: float  #: [N*s/m]
    B1: float  #: [N*s/(m*Pa)]
    weight: float  #: M*g [N]
    step_s: float  #: RK4 step [s]
    substeps: int  #: RK4 steps per period
    delay: int  #: measurement delay d [samples]
    l1: float  #: correction gain on x [1]
    l2: float  #: on xd [1/s]
    l3: float  #: on w [N/m]
    bandwidth_rad_s: float  #: the design bandwidth (for reports)
    friction: bool = False  #: model (1) has each hold's friction force f_j (a known input)


@cache
def estimator_state_type(delay: int, friction: bool = False) -> type:
    """The named tuple of the estimator's memory for a delay of ``delay`` samples.

    Fields: ``started`` (bool), the posterior ``x`` [m], ``xd`` [m/s], ``w`` [N] at the
    latest measured time, and ``p1 .. p<delay>`` [Pa], the mean pressures of the holds since;
    with ``friction`` then ``f1 .. f<delay>`` [N], those holds' model friction forces.
    A state pickles (and copies) by value, as ``(estimator_state, (delay, values))`` (with
    friction ``(delay, values, True)``), so it unpickles in any process, whether or not the type
    was made there.
    """
    fields = ["started", "x", "xd", "w", *(f"p{i}" for i in range(1, delay + 1))]
    if friction:
        fields += [f"f{i}" for i in range(1, delay + 1)]
    name = f"EstimatorState{delay}" + ("Friction" if friction else "")
    state = NamedTuple(name, [(f, object) for f in fields])
    state.__module__ = __name__
    if friction:
        state.__reduce__ = lambda self: (estimator_state, (delay, tuple(self), True))
    else:
        state.__reduce__ = lambda self: (estimator_state, (delay, tuple(self)))
    return state


def estimator_state(delay: int, values, friction: bool = False) -> tuple:
    """The estimator state of ``delay`` (:func:`estimator_state_type`) with field values ``values``."""
    return estimator_state_type(delay, friction)(*values)


def _derivatives(g: EstimatorParams, curves, x, xd, w):
    """``(xd, xdd)`` of model (1) [m/s, m/s^2] with the hold's ``curves = muscle_curves(g, P)``."""
    return xd, (curve_force(curves, x, xd) - g.weight + w) / g.M


def predict_hold(g: EstimatorParams, x, xd, w, p):
    """Model (1) over one control period at the mean pressure ``p`` [Pa]: ``(x, xd)`` after it.

    RK4 with ``g.substeps`` steps; ``w`` is constant. Floats or arrays.
    """
    h = g.step_s
    half = 0.5 * h
    curves = muscle_curves(g, p)  # F(P), K(P), B(P) of the hold (inflation damping)
    for _ in range(g.substeps):
        v1, a1 = _derivatives(g, curves, x, xd, w)
        v2, a2 = _derivatives(g, curves, x + half * v1, xd + half * a1, w)
        v3, a3 = _derivatives(g, curves, x + half * v2, xd + half * a2, w)
        v4, a4 = _derivatives(g, curves, x + h * v3, xd + h * a3, w)
        x = x + (h / 6.0) * (v1 + 2.0 * v2 + 2.0 * v3 + v4)
        xd = xd + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return x, xd


def estimator_step(g: EstimatorParams, s, y, p_applied, p_start, f_applied=0.0):
    """One sample of the estimator (module docstring); one lane (floats) or N (arrays).

    Parameters
    ----------
    g : EstimatorParams
    s : estimator_state_type(g.delay)
        The memory after the previous sample.
    y : float or ndarray
        The position measurement [m] (of the state ``g.delay`` samples ago).
    p_applied : float or ndarray
        The mean chamber pressure of the latest hold [Pa] (NaN before the first).
    p_start : float or ndarray
        The pressure assumed for the holds before the first sample [Pa].
    f_applied : float or ndarray
        The model's friction force during the latest hold [N] (used with ``g.friction``; the
        holds before the first sample have none).

    Returns
    -------
    x, xd, w : float or ndarray
        The estimate at this sample: position [m], velocity [m/s], disturbance [N].
    state : estimator_state_type(g.delay)
    """
    started = s.started
    d = g.delay
    holds = (*s[4 : 4 + d], p_applied)  # P_{k-d-1} .. P_{k-1}: d + 1 holds since the posterior
    first = where(started, holds[0], p_start)
    if g.friction:  # each hold's model friction is a known force, -f_j in model (1)
        forces = (*s[4 + d :], f_applied)
        x, xd = predict_hold(g, s.x, s.xd, s.w - where(started, forces[0], 0.0), first)
    else:
        x, xd = predict_hold(g, s.x, s.xd, s.w, first)
    innovation = y - x
    x = where(started, x + g.l1 * innovation, y)
    xd = where(started, xd + g.l2 * innovation, 0.0)
    w = where(started, s.w + g.l3 * innovation, 0.0)
    later = tuple(where(started, p, p_start) for p in holds[1:])
    if g.friction:
        later_f = tuple(where(started, f, 0.0) for f in forces[1:])
        state = estimator_state_type(d, True)(True, x, xd, w, *later, *later_f)
        for p, f in zip(later, later_f, strict=True):
            x, xd = predict_hold(g, x, xd, w - f, p)
        return x, xd, w, state
    state = estimator_state_type(d)(True, x, xd, w, *later)
    for p in later:
        x, xd = predict_hold(g, x, xd, w, p)
    return x, xd, w, state


def initial_estimator_state(delay: int, friction: bool = False):
    """The memory after a reset: not started (the first sample sets it)."""
    return estimator_state_type(delay, friction)(False, 0.0, 0.0, 0.0, *([math.nan] * (delay * (2 if friction else 1))))


def estimator_params(
    model: MuscleParams,
    *,
    dt_s: float,
    bandwidth_rad_s: float,
    delay_samples: int = 0,
    substeps: int = DEFAULT_SUBSTEPS,
    operating_point_m: float = DEFAULT_OPERATING_POINT_M,
    disturbance_bandwidth_rad_s: float | None = None,
    friction: bool = False,
) -> EstimatorParams:
    """Validated :class:`EstimatorParams` with the gain designed for this period and bandwidth.

    Parameters
    ----------
    model : MuscleParams
        The controller's model (inflation damping is used).
    dt_s : float
        Control period [s].
    bandwidth_rad_s : float
        Estimator bandwidth [rad/s], in (0, 3/dt_s] (eigenvalues down to exp(-3.6)).
    delay_samples : int
        Measurement delay [samples], in [0, 10]: the rig's, known to the designer.
    substeps : int
        RK4 steps per period of the prediction, in [1, 100].
    operating_point_m : float
        Position of the design point [m] (held at the model's holding pressure).
    disturbance_bandwidth_rad_s : float, optional
        A separate bandwidth [rad/s] for the third eigenvalue (the disturbance estimate's);
        default ``bandwidth_rad_s``.
    friction : bool
        Model (1) has each hold's friction force, given to :func:`estimator_step` with the hold
        (see the module docstring). The gain is the same either way: the force is an input.
    """
    if not isinstance(model, MuscleParams):
        raise ParameterError("model", f"must be a MuscleParams, got {type(model).__name__}")
    dt = check_range("dt_s", dt_s, 0.0, 1.0, low_open=True, unit="s")
    bandwidth = check_range("bandwidth_rad_s", bandwidth_rad_s, 0.0, 3.0 / dt, low_open=True, unit="rad/s")
    for name, value, high in (("delay_samples", delay_samples, MAX_DELAY_SAMPLES), ("substeps", substeps, 100)):
        if (
            isinstance(value, bool)
            or not isinstance(value, int)
            or not (0 if name == "delay_samples" else 1) <= value <= high
        ):
            low = 0 if name == "delay_samples" else 1
            raise ParameterError(name, f"must be an integer in [{low}, {high}], got {value!r}")
    g = EstimatorParams(
        M=model.mass_kg,
        F0=model.F0,
        F1=model.F1,
        K0=model.K0,
        K1=model.K1,
        B0=model.B0,
        B1=model.B1,
        weight=model.weight_n,
        step_s=dt / substeps,
        substeps=substeps,
        delay=delay_samples,
        l1=0.0,
        l2=0.0,
        l3=0.0,
        bandwidth_rad_s=bandwidth,
    )
    if not isinstance(friction, bool):
        raise ParameterError("friction", f"must be a bool, got {friction!r}")
    p_op = model.holding_pressure_pa(operating_point_m)
    if disturbance_bandwidth_rad_s is not None:
        disturbance_bandwidth_rad_s = check_range(
            "disturbance_bandwidth_rad_s", disturbance_bandwidth_rad_s, 0.0, 3.0 / dt, low_open=True, unit="rad/s"
        )

    def step(x, xd, w):
        return predict_hold(g, x, xd, w, p_op)

    l1, l2, l3 = estimator_gain(step, g.step_s * g.substeps, bandwidth, operating_point_m, disturbance_bandwidth_rad_s)
    return g._replace(l1=l1, l2=l2, l3=l3, friction=friction)
