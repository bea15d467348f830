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

**Stiffness term** (option, off by default: ``stiffness_rate`` 0). A plant stiffer or softer than
the model leaves a disturbance that grows with the position; ``w`` follows it only with the
estimator's lag, and inside the closed loop that lag is a slow real mode (the worst +-10 % corner,
``F0+ F1- K0+ K1-``, :mod:`pm_mujoco.design.rig_design`). With the term the disturbance of (1) is
``w + w1*(x - xc)``: ``w1`` [N/m] is a slow parameter (the model's stiffness error, sign: ``w1 < 0``
for a stiffer plant) that the prediction integrates with the state, and the disturbance the law
gets is the one at the estimate at ``k``. ``w1`` is not in the gain design (linearised at rest it
is not observable beside ``w``); it adapts once per sample, after the correction, by a centred
least-mean-squares step on the posterior ``x`` and ``w``::

    w1 <- clip(w1 + gamma*T*(x - x_mean)*(w - w_mean), -w1_max, w1_max)
    w  <- w - dw1*(x - xc)            (the disturbance at x does not jump)

with running means ``x_mean``, ``w_mean`` (time constant ``stiffness_mean_s``; ``w_mean`` is
shifted like ``w``). While ``w1`` is wrong by ``b``, ``w`` carries ``b*(x - xc)`` and the step moves
``w1`` by ``gamma*T*var(x)*b`` per sample towards the slope. The innovation itself is no regressor:
the integrating ``w`` leaves an innovation in phase with the *derivative* of the unmodelled
force, orthogonal to ``x`` on a sine. ``w1`` learns only while the position moves; held still it
stays. :class:`controllers.estimated.Estimated` holds it (``adapt`` of :func:`estimator_step`)
during its soft start, whose transient is no stiffness information (adapting through it
overshot ``w1`` on the soft corners, ``F0- F1+ K0- K1+``, into a safety stop).

Measured (the ``rig`` NDOBC preset, friction in the model and the plant, rig sine; the rate
``gamma`` = 1e4 1/(m^2*s)): on ``F0+ F1- K0+ K1-`` ``w1`` is -3074 N/m 0.5 s after the soft start
and -3344 N/m at 10 s, the slope of the true disturbance along the run (-3345 N/m; what is left
of it beside the line, 2.7 N RMS, is the estimator's ``w``), and the loop linearised there
with that ``w1`` has no slow mode left (slowest real eigenvalue 0.37 against 0.85-0.94, radius
0.76-0.77 at 2, 15 and 30 mm); the worst of the 64 +-10 % corners falls from 2.01 mm (one safety
stop) to 0.24 mm (none; that corner 0.17 mm), C, C1, C2 stay at 0.045-0.049 mm. Rates 5e3-3e4
stop on no corner, 5e4 and more on the four ``F0- F1+ K0- K1+``.

**In the period map.** At any fixed point the adaptation is neutral in ``w1`` (an eigenvalue 1,
and ``(J - I)`` singular for a Newton step) and decoupled to first order (its step is a product of
two deviations that vanish there). The period maps of :mod:`pm_mujoco.design` therefore linearise
the estimator with ``w1`` frozen at the slope it settles to on each plant,
:func:`stiffness_slope_n_per_m` (:meth:`controllers.estimated.Estimated.linearisation`).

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

from pm_mujoco.core.arrays import clip, where
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import curve_force, holding_pressure, muscle_curves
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
    "stiffness_slope_n_per_m",
]

#: Where the gain is designed: the slider's mid-range hold [m].
DEFAULT_OPERATING_POINT_M = 0.015
#: Default RK4 steps per control period of the prediction.
DEFAULT_SUBSTEPS = 5
#: The memory of the stiffness term: its slope ``w1`` [N/m] and the running means of the
#: posterior position [m] and of ``w`` [N].
_STIFFNESS_FIELDS = ("w1", "x_mean", "w_mean")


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
    stiffness: bool = False  #: the disturbance has a stiffness term ``w1*(x - xc)`` (module docstring)
    stiffness_rate: float = 0.0  #: adaptation rate gamma of ``w1`` [1/(m^2*s)]
    stiffness_centre_m: float = DEFAULT_OPERATING_POINT_M  #: xc [m]
    stiffness_mean_s: float = 1.0  #: time constant of the running means [s]
    stiffness_max_n_per_m: float = 5000.0  #: bound on ``|w1|`` [N/m]


@cache
def estimator_state_type(delay: int, friction: bool = False, stiffness: bool = False) -> type:
    """The named tuple of the estimator's memory for a delay of ``delay`` samples.

    Fields: ``started`` (bool), the posterior ``x`` [m], ``xd`` [m/s], ``w`` [N] at the
    latest measured time, and ``p1 .. p<delay>`` [Pa], the mean pressures of the holds since;
    with ``friction`` then ``f1 .. f<delay>`` [N], those holds' model friction forces; with
    ``stiffness`` then ``w1`` [N/m], ``x_mean`` [m], ``w_mean`` [N] (module docstring).
    A state pickles (and copies) by value, as ``(estimator_state, (delay, values))`` (with
    friction ``(delay, values, True)``, with the stiffness term ``(delay, values, friction, True)``),
    so it unpickles in any process, whether or not the type was made there.
    """
    fields = ["started", "x", "xd", "w", *(f"p{i}" for i in range(1, delay + 1))]
    if friction:
        fields += [f"f{i}" for i in range(1, delay + 1)]
    if stiffness:
        fields += list(_STIFFNESS_FIELDS)
    name = f"EstimatorState{delay}" + ("Friction" if friction else "") + ("Stiffness" if stiffness else "")
    state = NamedTuple(name, [(f, object) for f in fields])
    state.__module__ = __name__
    if stiffness:
        state.__reduce__ = lambda self: (estimator_state, (delay, tuple(self), friction, True))
    elif friction:
        state.__reduce__ = lambda self: (estimator_state, (delay, tuple(self), True))
    else:
        state.__reduce__ = lambda self: (estimator_state, (delay, tuple(self)))
    return state


def estimator_state(delay: int, values, friction: bool = False, stiffness: bool = False) -> tuple:
    """The estimator state of ``delay`` (:func:`estimator_state_type`) with field values ``values``."""
    return estimator_state_type(delay, friction, stiffness)(*values)


def _derivatives(g: EstimatorParams, curves, x, xd, w, w1=None):
    """``(xd, xdd)`` of model (1) [m/s, m/s^2] with the hold's ``curves = muscle_curves(g, P)``.

    With ``w1`` [N/m] the disturbance is ``w + w1*(x - xc)`` (the stiffness term)."""
    if w1 is not None:
        w = w + w1 * (x - g.stiffness_centre_m)
    return xd, (curve_force(curves, x, xd) - g.weight + w) / g.M


def predict_hold(g: EstimatorParams, x, xd, w, p, w1=None):
    """Model (1) over one control period at the mean pressure ``p`` [Pa]: ``(x, xd)`` after it.

    RK4 with ``g.substeps`` steps; ``w`` is constant (with ``w1`` [N/m] the disturbance is
    ``w + w1*(x - xc)``). Floats or arrays.
    """
    h = g.step_s
    half = 0.5 * h
    curves = muscle_curves(g, p)  # F(P), K(P), B(P) of the hold (inflation damping)
    for _ in range(g.substeps):
        v1, a1 = _derivatives(g, curves, x, xd, w, w1)
        v2, a2 = _derivatives(g, curves, x + half * v1, xd + half * a1, w, w1)
        v3, a3 = _derivatives(g, curves, x + half * v2, xd + half * a2, w, w1)
        v4, a4 = _derivatives(g, curves, x + h * v3, xd + h * a3, w, w1)
        x = x + (h / 6.0) * (v1 + 2.0 * v2 + 2.0 * v3 + v4)
        xd = xd + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return x, xd


def estimator_step(g: EstimatorParams, s, y, p_applied, p_start, f_applied=0.0, adapt=True):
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
    adapt : bool or ndarray
        With the stiffness term: whether ``w1`` adapts at this sample (the running means always
        do); :class:`controllers.estimated.Estimated` holds it during the soft start.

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
        forces = (*s[4 + d : 4 + 2 * d], f_applied)
        w_first = s.w - where(started, forces[0], 0.0)
    else:
        w_first = s.w
    w1 = s.w1 if g.stiffness else None
    x, xd = predict_hold(g, s.x, s.xd, w_first, first, w1)
    innovation = y - x
    x = where(started, x + g.l1 * innovation, y)
    xd = where(started, xd + g.l2 * innovation, 0.0)
    w = where(started, s.w + g.l3 * innovation, 0.0)
    later = tuple(where(started, p, p_start) for p in holds[1:])
    later_f = tuple(where(started, f, 0.0) for f in forces[1:]) if g.friction else ()
    stiff = ()
    if g.stiffness:
        w, w1, stiff = _adapt_stiffness(g, s, started, x, w, adapt)
    state = estimator_state_type(d, g.friction, g.stiffness)(True, x, xd, w, *later, *later_f, *stiff)
    for j, p in enumerate(later):
        x, xd = predict_hold(g, x, xd, w - later_f[j] if g.friction else w, p, w1)
    if g.stiffness:  # the disturbance at the estimate now
        w = w + w1 * (x - g.stiffness_centre_m)
    return x, xd, w, state


def _adapt_stiffness(g: EstimatorParams, s, started, x, w, adapt):
    """One sample of the stiffness term's adaptation (module docstring): ``(w, w1, memory)``.

    ``x``, ``w`` are the posterior position [m] and disturbance [N]; ``w`` is returned shifted so
    that the disturbance at ``x``, ``w + w1*(x - xc)``, does not jump when ``w1`` moves.
    """
    period = g.step_s * g.substeps
    a = period / g.stiffness_mean_s
    dx = x - s.x_mean
    dw = w - s.w_mean
    limit = g.stiffness_max_n_per_m
    stepped = clip(s.w1 + (g.stiffness_rate * period) * dx * dw, -limit, limit)
    w1 = where(started, where(adapt, stepped, s.w1), 0.0)
    change = w1 - s.w1
    w = where(started, w - change * (x - g.stiffness_centre_m), w)
    x_mean = where(started, s.x_mean + a * dx, x)
    w_mean = where(started, s.w_mean + a * dw - change * (x_mean - g.stiffness_centre_m), w)
    return w, w1, (w1, x_mean, w_mean)


#: The sine a stiffness slope is predicted on: centre and amplitude [m] (the seed's sine).
SLOPE_SINE_M = (0.015, 0.015)


@cache
def stiffness_slope_n_per_m(
    model: MuscleParams, plant: MuscleParams, limit_n_per_m: float = 5000.0, samples: int = 720
) -> float:
    """The slope ``w1`` [N/m] the stiffness term settles to on ``plant``, predicted from the models.

    On a slow sine the disturbance the estimator sees is, to first order, the plant's static
    muscle force less the model's at the plant's holding pressure,
    ``dS(x) = [F_p(P) - K_p(P)*x] - [F_m(P) - K_m(P)*x]`` with ``P`` the plant's holding pressure at
    ``x``: the damping and mass terms are in quadrature with ``x`` on a sine, and the friction is in
    the model or a known input. The centred least-mean-squares step of the module docstring then
    settles at the regression slope of ``dS`` on ``x`` over the sine's positions
    (:data:`SLOPE_SINE_M`, ``samples`` equally spaced phases), clipped to ``+-limit_n_per_m``.

    Measured on the +-10 % corners of set C with the ``rig`` NDOBC (rig sine, 10 s, friction in the
    model and the plant): ``F0+ F1- K0+ K1- B0- B1-`` learns -3341 N/m against -3336 predicted,
    ``F0- F1+ K0- K1+ B0- B1-`` 2740 against 2729, ``F0- F1- K0- K1+ B0- B1+`` 2539 against 2558,
    set C's ``F0- F1- K0- K1- B0- B1-`` -4.9 against 0.0.

    Parameters
    ----------
    model : MuscleParams
        The controller's model.
    plant : MuscleParams
        The simulated muscle.
    limit_n_per_m : float
        The term's bound on ``|w1|`` [N/m].
    samples : int
        Phases of the sine.

    Returns
    -------
    float
        The predicted slope [N/m]; 0 where the plant cannot hold the mass somewhere on the sine.
    """
    centre, amplitude = SLOPE_SINE_M
    xs = [centre + amplitude * math.sin(2.0 * math.pi * i / samples) for i in range(samples)]
    d_static = []
    for x in xs:
        p = holding_pressure(plant, x)
        d_static.append(curve_force(muscle_curves(plant, p), x, 0.0) - curve_force(muscle_curves(model, p), x, 0.0))
    if not all(math.isfinite(d) for d in d_static):
        return 0.0
    x_mean = math.fsum(xs) / samples
    d_mean = math.fsum(d_static) / samples
    slope = math.fsum((x - x_mean) * (d - d_mean) for x, d in zip(xs, d_static, strict=True)) / math.fsum(
        (x - x_mean) ** 2 for x in xs
    )
    return min(max(slope, -limit_n_per_m), limit_n_per_m)


def initial_estimator_state(delay: int, friction: bool = False, stiffness: bool = False):
    """The memory after a reset: not started (the first sample sets it)."""
    return estimator_state_type(delay, friction, stiffness)(
        False, 0.0, 0.0, 0.0, *([math.nan] * (delay * (2 if friction else 1))), *((0.0, 0.0, 0.0) if stiffness else ())
    )


@cache
def _designed_gain(g: EstimatorParams, model: MuscleParams, operating_point_m: float, disturbance_bandwidth_rad_s):
    """The gain ``(l1, l2, l3)`` of :func:`estimator_params` (its design depends on these only; a
    design sweep builds many controllers with the same estimator, so it is designed once)."""
    p_op = model.holding_pressure_pa(operating_point_m)

    def step(x, xd, w):
        return predict_hold(g, x, xd, w, p_op)

    return estimator_gain(
        step, g.step_s * g.substeps, g.bandwidth_rad_s, operating_point_m, disturbance_bandwidth_rad_s
    )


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
    stiffness_rate: float = 0.0,
    stiffness_mean_s: float = 1.0,
    stiffness_max_n_per_m: float = 5000.0,
    stiffness_centre_m: float | None = None,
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
    stiffness_rate : float
        Adaptation rate gamma of the stiffness term [1/(m^2*s)], in [0, 1e7]; 0 (default): no
        stiffness term, the estimator of (1) unchanged (module docstring, "Stiffness term").
    stiffness_mean_s : float
        Time constant of the running means the adaptation centres on [s], in (0, 100].
    stiffness_max_n_per_m : float
        Bound on ``|w1|`` [N/m], in (0, 1e5].
    stiffness_centre_m : float, optional
        The centre ``xc`` of the stiffness term [m]; default ``operating_point_m``.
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
    if disturbance_bandwidth_rad_s is not None:
        disturbance_bandwidth_rad_s = check_range(
            "disturbance_bandwidth_rad_s", disturbance_bandwidth_rad_s, 0.0, 3.0 / dt, low_open=True, unit="rad/s"
        )
    l1, l2, l3 = _designed_gain(g, model, operating_point_m, disturbance_bandwidth_rad_s)
    rate = check_range("stiffness_rate", stiffness_rate, 0.0, 1e7, unit="1/(m^2*s)")
    stiffness = {}
    if rate > 0.0:
        stiffness = {
            "stiffness": True,
            "stiffness_rate": rate,
            "stiffness_mean_s": check_range("stiffness_mean_s", stiffness_mean_s, 0.0, 100.0, low_open=True, unit="s"),
            "stiffness_max_n_per_m": check_range(
                "stiffness_max_n_per_m", stiffness_max_n_per_m, 0.0, 1e5, low_open=True, unit="N/m"
            ),
            "stiffness_centre_m": operating_point_m
            if stiffness_centre_m is None
            else check_range("stiffness_centre_m", stiffness_centre_m, -0.1, 0.1, unit="m"),
        }
    return g._replace(l1=l1, l2=l2, l3=l3, friction=friction, **stiffness)
