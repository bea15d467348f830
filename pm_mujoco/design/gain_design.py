"""Gains from the model: pole placement on the linearised sampled-data loop, not a search.

:func:`design_gains` derives a controller's gains from its model and one or two bandwidths;
:func:`design_sweep` picks the bandwidths on a small fixed grid by the tuning procedure's own
measures (:mod:`pm_mujoco.design.tuning`: the worst spectral radius over the 64 corners x 3
operating points, then the worst sine RMS over C, C1 and C2, then the rollouts of the
verification). Everything is deterministic; a design takes about 0.1 s and its radii
(:func:`~pm_mujoco.design.linear_loop.fast_spectral_radii`) about 15 ms, a sweep with its
verification 10-30 s.

The loop and the mapping
------------------------
At rest at the design point ``x0`` (:data:`DESIGN_POINT_M`, 15 mm, the middle of the sine) with
the holding pressure ``P0``, the plant held over one period ``T`` is the ZOH discretisation
``z_{k+1} = Ad z_k + bd dP_k`` of its linearisation in ``z = (x, xd)``, composed of the
simulator's RK4 physics steps (:func:`~pm_mujoco.design.linear_loop.plant_period_map`, ``"rk4"``;
within about 1e-5 of the exact exponential at 1 ms; stiffness ``K(P0)``, damping
``B(P0) + c``, input gain ``g = F1 - K1*x0`` [N/Pa]). Both controllers are, about that point,
state feedback on the sample plus one more state, so three closed-loop poles carry the loop
(the other eigenvalues of the period map are structural zeros). They are placed at::

    z_1,2 = exp(s_1,2 T),  s_1,2 = w*(-zeta +- j*sqrt(1 - zeta^2))   (tracking: bandwidth w, damping zeta)
    z_3   = exp(-w_3 T)                                              (w_3: observer / integral bandwidth)

**NDOBC.** With the model exact, eq. 24 linearised at ``x0`` is
``g*dP = -(Kp - P0*K1) dx - (K - P0*B1) dxd - dw_hat``: state feedback ``dP = -L z`` with
``Kp = g*L_0 + P0*K1`` and ``K = g*L_1 + P0*B1`` (continuous-time equivalent: the error dynamics
``M*e'' + (B0 + K)*e' + (K0 + Kp)*e = w - w_hat``). ``L`` places ``z_1,2`` on ``(Ad, bd)``
(Ackermann's formula). The observer's estimate error obeys ``w~_k = (1 - c2*T/M) w~_{k-1}``
(forward Euler), so ``c2 = M*(1 - z_3)/T`` puts it at ``z_3`` (time constant ``M/c2``); ``c1``
has no effect in continuous time (it cancels in ``d(w_hat)/dt``) and stays at the presets' 10 N/m.

**Fair PID** (measured derivative, inverse-model feedforward). With the integral held in the
state ``q_k = I_{k-1}``, ``P_k = -(kp + ki*T) x_k - kd xd_k + ki q_k`` and ``q_{k+1} = q_k - T x_k``:
state feedback on the augmented ``(x, xd, q)``, whose gain ``L`` from Ackermann's formula for
``z_1,2,3`` gives ``kp = L_0 - ki*T``, ``kd = L_1``, ``ki = -L_2`` (exact: the PID's law is
linear, and the loop's period map has these poles to about 1e-7).

**Plain PID** (``pid-plain``, a constant bias instead of the feedforward). About a constant
reference its law is the fair PID's, so the same gains place the same poles; the sweep ranks its
designs by its own cost.

**ADRC** (pyadrc, :mod:`controllers.adrc`). pyadrc places its own discrete poles from its
bandwidths (both closed-loop poles at ``-w_cl``, damping 1; the observer's at
``-k_eso*w_cl``), so the design is the choice of ``(w_cl, k_eso, b0)``: ``w_cl = w``,
``k_eso = w_3/w`` and ``b0`` the model's input gain ``(F1 - K1*x)/M`` at :data:`ADRC_B0_POINT_M`
(22.5 mm). The gain grows about 3x over the range and the loop gain is ``b/b0``: with ``b0`` from
the design point (15 mm) the loop at 30 mm is 1.5x faster than designed and no design of the
grid is below 0.95 (best 0.958); from 22.5 mm the search's gains are matched (``b0``
2.42e-3 against the search's 2.36e-3).

**Exact placement.** The first guess ignores how the sampled observer and the model's
linearisation couple the two parts; :func:`design_gains` then corrects the gains by Newton's
method so that the three nonzero poles of the loop's own period map (its Jacobian from
:func:`~pm_mujoco.design.linear_loop.fast_spectral_radii`, nominal plant, design point) are the
targets: the characteristic polynomial's three leading coefficients matched to those of
``(z - z_1)(z - z_2)(z - z_3)``.

Measured (set C, ideal loop, 100 Hz; tests/test_gain_design.py asserts the comparisons)
---------------------------------------------------------------------------------------
The shipped ``100hz``, ``PID_GAINS`` and ``ADRC_GAINS`` are the designs (what ``pm-mujoco tune``
writes on set C, to the bit); "searched": the Nelder-Mead search's gains on set C
(:mod:`pm_mujoco.design.tuning`), shipped before the design.

==================================  ============  ============  =========================
design (sweep's choice)             w, w_3, zeta  worst radius  sine RMS C / C1 / C2 [mm]
==================================  ============  ============  =========================
NDOBC searched                      --            0.7999        0.0189 0.0200 0.0185
NDOBC designed, ``100hz``           225 250 0.42  0.7993        0.0188 0.0200 0.0183
NDOBC ``100hz``, friction           225 250 0.42  0.7993        0.0104 0.0097 0.0116
NDOBC designed, friction            235 80 0.38   0.7557        0.0094 0.0090 0.0104
fair PID searched                   --            0.9487        0.0399 0.0441 0.0367
fair PID designed, ``PID_GAINS``    140 70 0.25   0.9476        0.0394 0.0436 0.0363
fair PID designed, friction         140 70 0.25   0.9476        0.0055 0.0097 0.0055
ADRC searched                       --            0.926         1.710 1.705 1.715
ADRC designed, ``ADRC_GAINS``       70 350 1      0.9241        1.700 1.695 1.705
==================================  ============  ============  =========================

("friction": the controller's model has friction, ``make_controller(..., friction=True)``; the
worst of the three is the sweep's cost.) Every chosen design passed the verification (64 corners
with friction, sine and step). With the friction model the two lowest-cost NDOBC designs within
the limit (damping 0.33) diverge on the corner ``F0- F1+ K0- K1+ B0- B1+`` in the sine's start
and are rejected, as the search rejected candidates that reached an end stop. A sweep with its
verification takes about 20-30 s on 2 shared cores: a design about 0.1 s, its 192 radii about
15 ms, the costs of every design within the limit one batch of a few seconds, and the
verification (128 rollouts of 10 s per verified design) the rest.
The designs beat or tie the search's gains because they sit
on the same radius limit with the poles where the search's optimum has them (NDOBC: at 15 mm
about 225 rad/s, damping 0.43; the PID: 133 rad/s, damping 0.30, integral pole 85 rad/s).
A fixed design suffices: the fair PID's loop gain is in Pa/m and the muscle's pressure-to-force
gain ``F1 - K1*x`` changes about 3x between 2 and 30 mm, so its worst corner sits at an end of
the range, but the limit is met without scheduling the gains on the reference.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from controllers import Controller
from controllers.presets import make_controller
from controllers.vectorized import ControllerLanes, SerialLanes
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import MuscleParams, PlantConfig, check_range, corner_params, muscle_set
from pm_mujoco.core.references import Sine
from pm_mujoco.design.linear_loop import fast_spectral_radii, plant_period_map
from pm_mujoco.design.tuning import (
    DEFAULT_BOX,
    TuningResult,
    corner_radii,
    cost_plants,
    verified_result,
    verify_corners,
)
from pm_mujoco.sim.batch import run_closed_loop_batch

__all__ = [
    "ADRC_B0_POINT_M",
    "DEFAULT_DAMPING",
    "DESIGN_KINDS",
    "DESIGN_POINT_M",
    "OBSERVER_C1_N_PER_M",
    "SWEEP_FALLBACKS",
    "SWEEP_GRIDS",
    "SWEEP_RADIUS_LIMITS",
    "DesignResult",
    "design_gains",
    "design_sweep",
    "design_tuning_result",
    "loop_poles",
    "target_poles",
]

#: The controller kinds :func:`design_gains` designs (the ideal loop).
DESIGN_KINDS = ("ndobc", "pid", "pid-plain", "adrc")
#: The PID kinds: the fair PID (model feedforward) and ``pid-plain`` (constant bias) have the same
#: law about a constant reference, so the same placement (their costs differ).
_PID_KINDS = ("pid", "pid-plain")
#: Where ADRC's ``b0`` is the model's input gain ``(F1 - K1*x)/M`` [m]: half-way from the design
#: point to the stiff end of the range (30 mm), where the gain is largest (module docstring).
ADRC_B0_POINT_M = 0.0225
#: Contraction of the design point [m] (the middle of the sine ``0.015 sin(3t) + 0.015`` m).
DESIGN_POINT_M = 0.015
#: Damping ratio of the tracking pole pair.
DEFAULT_DAMPING = 0.7
#: NDOBC's ``c1`` [N/m] (no effect in continuous time; the presets' value).
OBSERVER_C1_N_PER_M = 10.0


def target_poles(bandwidth_rad_s: float, damping: float, third_rad_s: float, period_s: float) -> np.ndarray:
    """The three discrete poles of the module docstring: ``exp(s T)`` of the tracking pair and ``exp(-w_3 T)``."""
    w = check_range("bandwidth_rad_s", bandwidth_rad_s, 0.0, low_open=True, unit="rad/s")
    zeta = check_range("damping", damping, 0.0, 1.0, low_open=True)
    w3 = check_range("observer_bandwidth_rad_s", third_rad_s, 0.0, low_open=True, unit="rad/s")
    s = w * complex(-zeta, math.sqrt(max(0.0, 1.0 - zeta * zeta)))
    return np.array([np.exp(s * period_s), np.exp(np.conj(s) * period_s), math.exp(-w3 * period_s)])


def _ackermann(a: np.ndarray, b: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Single-input state feedback ``L`` with ``eig(a - b L) = poles`` (Ackermann's formula)."""
    n = a.shape[0]
    ctrb = np.column_stack([np.linalg.matrix_power(a, i) @ b for i in range(n)])
    coeffs = np.real(np.poly(poles))  # monic, highest power first
    phi = sum(c * np.linalg.matrix_power(a, n - i) for i, c in enumerate(coeffs))
    last = np.zeros(n)
    last[-1] = 1.0
    return last @ np.linalg.solve(ctrb, phi)


def _first_guess(kind: str, model: MuscleParams, config: PlantConfig, point_m: float, period_s: float, poles):
    """The analytic gains of the module docstring (before the exact placement)."""
    if kind == "adrc":  # pyadrc places its own poles from (w_cl, k_eso, b0): nothing to solve
        w_cl = -math.log(float(np.real(poles[0]))) / period_s
        return {"w_cl": w_cl, "k_eso": -math.log(float(np.real(poles[2]))) / period_s / w_cl, "b0": adrc_b0(model)}
    ad, bd, p0 = plant_period_map([config.replace(muscle=model)], [point_m], period_s, integrator="rk4")
    ad, bd, p0 = ad[0], bd[0], float(p0[0])
    g = model.F1 - model.K1 * point_m
    if kind == "ndobc":
        gain = _ackermann(ad, bd, poles[:2])
        c2 = model.mass_kg * (1.0 - float(np.real(poles[2]))) / period_s
        return {
            "Kp": g * gain[0] + p0 * model.K1,
            "K": g * gain[1] + p0 * model.B1,
            "c1": OBSERVER_C1_N_PER_M,
            "c2": c2,
        }
    a = np.zeros((3, 3))
    a[:2, :2] = ad
    a[2, 0] = -period_s
    a[2, 2] = 1.0
    gain = _ackermann(a, np.array([bd[0], bd[1], 0.0]), poles)
    ki = -gain[2]
    return {"kp": gain[0] - ki * period_s, "ki": ki, "kd": gain[1]}


def adrc_b0(model: MuscleParams, point_m: float = ADRC_B0_POINT_M) -> float:
    """ADRC's ``b0`` [(m/s^2)/Pa]: the model's input gain ``(F1 - K1*x)/M`` at ``point_m`` (at rest).

    Raises
    ------
    ValueError
        If the gain is not positive there (no pressure moves the muscle).
    """
    gain = (model.F1 - model.K1 * point_m) / model.mass_kg
    if not gain > 0.0:
        raise ParameterError("model", f"its input gain (F1 - K1*x)/M must be > 0 at x = {point_m} m, got {gain!r}")
    return float(gain)


#: The gains the exact placement adjusts, per kind (NDOBC's ``c1`` stays).
_PLACED = {"ndobc": ("Kp", "K", "c2"), "pid": ("kp", "ki", "kd")}


def loop_poles(controller: Controller, config: PlantConfig, point_m: float = DESIGN_POINT_M) -> np.ndarray:
    """Eigenvalues of the loop's period map at rest at ``point_m`` on ``config``, largest modulus first."""
    radius, jac = fast_spectral_radii(controller, [config], [point_m], return_jacobians=True)
    if not math.isfinite(float(radius[0])):
        return np.full(jac.shape[-1], np.nan, dtype=complex)
    ev = np.linalg.eigvals(jac[0])
    return ev[np.argsort(-np.abs(ev), kind="stable")]


def _leading(controller: Controller, config: PlantConfig, point_m: float) -> np.ndarray:
    """The characteristic polynomial's three leading non-monic coefficients of the loop's period map."""
    _radius, jac = fast_spectral_radii(controller, [config], [point_m], return_jacobians=True)
    return np.real(np.poly(jac[0]))[1:4]


def design_gains(
    kind: str,
    model: MuscleParams | None = None,
    *,
    bandwidth_rad_s: float,
    observer_bandwidth_rad_s: float | None = None,
    damping: float | None = None,
    control_rate_hz: float = 100.0,
    design_point_m: float = DESIGN_POINT_M,
    config: PlantConfig | None = None,
    exact: bool = True,
) -> dict[str, float]:
    """Gains that put the sampled loop's poles where the module docstring says.

    Parameters
    ----------
    kind : {"ndobc", "pid", "pid-plain", "adrc"}
        NDOBC (gains ``Kp, K, c1, c2``), the fair PID or the plain PID (``kp, ki, kd``; the same
        gains for both) or ADRC (``w_cl, k_eso, b0``), ideal loop.
    model : MuscleParams, optional
        The controller's model, also the design plant (default set C).
    bandwidth_rad_s : float
        Tracking bandwidth ``w`` [rad/s], > 0.
    observer_bandwidth_rad_s : float, optional
        ``w_3`` [rad/s], > 0: NDOBC's observer, the PID's integral action, ADRC's observer
        (``k_eso = w_3/w``). Default ``w``.
    damping : float, optional
        Damping ratio of the tracking pair, in (0, 1]; default :data:`DEFAULT_DAMPING` (ADRC: 1,
        pyadrc's double pole, the only value it takes).
    control_rate_hz : float
        Control rate [Hz] (the period ``T`` of the ZOH).
    design_point_m : float
        Contraction of the design point [m], in [0, 0.045].
    config : PlantConfig, optional
        The plant's physics (viscous friction, physics step, supply; default ``PlantConfig()``);
        its muscle is replaced by ``model``.
    exact : bool
        Correct the analytic gains so that the period map's poles are the targets (default);
        False returns the analytic first guess.

    Returns
    -------
    dict
        The gains, by the names :func:`controllers.presets.make_controller` takes.

    Raises
    ------
    ValueError
        A :class:`~pm_mujoco.core.errors.ParameterError` for a bad argument, or when the
        poles cannot be placed with positive gains.
    """
    if kind not in DESIGN_KINDS:
        raise ParameterError("kind", f"must be one of {', '.join(DESIGN_KINDS)}, got {kind!r}")
    model = model or muscle_set("C")
    rate = check_range("control_rate_hz", control_rate_hz, 0.0, 1.0e4, low_open=True, unit="Hz")
    point = check_range("design_point_m", design_point_m, 0.0, 0.045, unit="m")
    period = 1.0 / rate
    third = bandwidth_rad_s if observer_bandwidth_rad_s is None else observer_bandwidth_rad_s
    if damping is None:
        damping = 1.0 if kind == "adrc" else DEFAULT_DAMPING
    if kind == "adrc" and damping != 1.0:
        raise ParameterError("damping", f"ADRC's closed-loop poles are a double real pole: must be 1, got {damping!r}")
    poles = target_poles(bandwidth_rad_s, damping, third, period)
    plant = (config or PlantConfig()).replace(muscle=model)
    gains = _first_guess("pid" if kind in _PID_KINDS else kind, model, plant, point, period, poles)
    if exact and kind == "ndobc":  # the PID's first guess is exact already (it is linear state feedback)
        gains = _place_exactly(kind, model, plant, point, rate, gains, np.real(np.poly(poles)[1:]))
    bad = [name for name, value in gains.items() if not (math.isfinite(value) and value > 0.0)]
    if bad:
        raise ParameterError(
            "bandwidth_rad_s",
            f"the poles for w={bandwidth_rad_s!r} rad/s, w_3={third!r} rad/s, zeta={damping!r} need "
            f"non-positive gains {bad} ({gains})",
        )
    return {name: float(value) for name, value in gains.items()}


def _controller(kind, model, rate, gains) -> Controller:
    return make_controller(kind, model=model, control_rate_hz=rate, gains=gains)


def _place_exactly(kind, model, plant, point, rate, gains, target, iterations: int = 20) -> dict[str, float]:
    """Newton's method on the placed gains: the period map's leading coefficients equal ``target``.

    The derivatives are forward differences (relative step 1e-4: the period map's own Jacobian
    comes from central differences, good to about 1e-8); the iteration stops when every
    coefficient is within 1e-7 of its target (they are of order 1), and fails above 1e-6.
    """
    names = _PLACED[kind]
    x = np.array([gains[n] for n in names], dtype=float)

    def residual(values) -> np.ndarray:
        try:
            controller = _controller(kind, model, rate, {**gains, **dict(zip(names, values, strict=True))})
        except ValueError:
            return np.full(3, np.nan)
        return _leading(controller, plant, point) - target

    r = residual(x)
    for _ in range(iterations):
        if not np.all(np.isfinite(r)) or np.max(np.abs(r)) < 1e-7:
            break
        jac = np.empty((3, 3))
        for j in range(3):
            h = np.zeros(3)
            h[j] = 1e-4 * max(abs(x[j]), 1.0)
            jac[:, j] = (residual(x + h) - r) / h[j]
        try:
            step = np.linalg.solve(jac, r)
        except np.linalg.LinAlgError:
            break
        x = x - step
        r = residual(x)
    if not (np.all(np.isfinite(r)) and np.max(np.abs(r)) < 1e-6):
        raise ParameterError("bandwidth_rad_s", f"the poles could not be placed exactly (residual {r})")
    return {**gains, **dict(zip(names, x.tolist(), strict=True))}


def _varied(first, others):
    """``first``'s fields, those that differ in ``others`` as per-lane arrays (nested named tuples too)."""
    if isinstance(first, tuple) and hasattr(first, "_fields"):
        return type(first)(*(_varied(v, [o[i] for o in others]) for i, v in enumerate(first)))
    if isinstance(first, float) and any(v != first for v in others):
        return np.array(others, dtype=float)
    return first


class _CandidateLanes(ControllerLanes):
    """Lanes of several controllers that differ in their gains only, ``repeats`` lanes each.

    The parameters that differ between the controllers (also inside nested parameter tuples,
    e.g. a rig controller's estimator and inner law) become per-lane arrays (the laws run on
    arrays, :mod:`controllers.vectorized`), so lane ``i*repeats + j`` computes what
    ``controllers[i]`` does, to the bit.
    """

    def __init__(self, controllers: Sequence[Controller], repeats: int) -> None:
        super().__init__(controllers[0], len(controllers) * repeats)
        params = [c.params for c in controllers]
        self._params = _varied(params[0], [p for p in params for _ in range(repeats)])


def _candidate_lanes(kind: str, controllers: Sequence[Controller], repeats: int):
    """The lanes of :func:`_costs`: :class:`_CandidateLanes`, or for ADRC (whose law keeps one
    pyadrc object per parameter set, so its gains cannot be per-lane arrays) copies of each
    controller stepped one by one (:class:`~controllers.vectorized.SerialLanes`; the same numbers)."""
    if kind != "adrc":
        return _CandidateLanes(controllers, repeats)
    lanes = SerialLanes(controllers[0], len(controllers) * repeats)
    lanes.copies = [copy.deepcopy(c) for c in controllers for _ in range(repeats)]
    lanes.reset()
    return lanes


def _sine_rms(
    kind: str, controllers: Sequence[Controller], plants: Sequence[Sequence[MuscleParams]], rate: float, rig=None
) -> list[list[float]]:
    """The sine RMS [mm] of each controller (of one ``kind``, differing in their gains) on each of its
    own ``plants`` (the same number for every controller), all in one batch, on ``rig`` (default the
    ideal loop); ``inf`` for a safety stop. Each lane is the run of one controller on one plant, to the bit."""
    repeats = len(plants[0])
    result = run_closed_loop_batch(
        _candidate_lanes(kind, controllers, repeats),
        Sine(),
        [PlantConfig(muscle=params) for mine in plants for params in mine],
        control_rate_hz=rate,
        duration_s=10.0,
        rig=rig,
    )
    lanes = [math.inf if result.diverged[j] else result.metrics(j).rms_mm for j in range(len(controllers) * repeats)]
    return [lanes[i * repeats : (i + 1) * repeats] for i in range(len(controllers))]


def _batch_costs(
    kind: str, controllers: Sequence[Controller], model: MuscleParams, rate: float, rig=None
) -> list[float]:
    """The worst sine RMS over :func:`~pm_mujoco.design.tuning.cost_plants` of each controller (of
    one ``kind``, differing in their gains), all in one batch (:func:`_sine_rms`), on ``rig`` (default
    the ideal loop); ``inf`` for a safety stop. The same numbers as one
    :func:`~pm_mujoco.design.tuning.scenario_cost` per controller."""
    if not controllers:
        return []
    plants = cost_plants(model)
    return [max(rms) for rms in _sine_rms(kind, controllers, [plants] * len(controllers), rate, rig)]


def _costs(kind, model, rate, friction, designs: Sequence[dict]) -> list[float]:
    """:func:`_batch_costs` of each design (the same numbers as :func:`~pm_mujoco.design.tuning.scenario_cost`)."""
    controllers = [
        make_controller(kind, model=model, control_rate_hz=rate, gains=g, friction=friction) for g in designs
    ]
    return _batch_costs(kind, controllers, model, rate)


def _verify(kind, model, rate, friction, gains: dict, box=None, stop_at_divergence=True) -> tuple[bool, str, list]:
    """The tuning procedure's verification of one design (:func:`~pm_mujoco.design.tuning.verify_corners`:
    rollouts with friction on the 64 corners of ``box``, sine and 15 mm step). Returns ``(passed, verdict, runs)``."""
    return verify_corners(
        lambda: make_controller(kind, model=model, control_rate_hz=rate, gains=gains, friction=friction),
        stop_at_divergence=stop_at_divergence,
        model=model,
        control_rate_hz=rate,
        box=box,
    )


#: The sweep's grid per kind: (dampings, bandwidths [rad/s], observer/integral bandwidths [rad/s]).
#: NDOBC cancels the model's stiffness K0, so its sampled pair cannot be slower or more damped than
#: with ``Kp = 0`` (about 225 rad/s at damping 0.4 for set C): its grid lies above that.
SWEEP_GRIDS: dict[str, tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = {
    "ndobc": ((0.33, 0.38, 0.42), (225.0, 235.0), (80.0, 150.0, 250.0)),
    "pid": ((0.2, 0.25, 0.3), (130.0, 140.0, 150.0), (50.0, 60.0, 70.0)),
    "pid-plain": ((0.2, 0.25, 0.3), (130.0, 140.0, 150.0), (50.0, 60.0, 70.0)),
    # ADRC: pyadrc's double pole (damping 1), w_cl [rad/s], and k_eso [1] (not rad/s: _RELATIVE_THIRD).
    # No k_eso = 6 (an observer at 360-480 rad/s, nearly deadbeat at 100 Hz): on set C and seeded muscle 1
    # its design had the lowest cost and failed the verification (the step's period-2 limit cycle on
    # some corners, the spread rule), a verification of 128 rollouts spent for nothing; on seeded
    # muscles 2 and 3 it was above the radius limit.
    "adrc": ((1.0,), (60.0, 70.0, 80.0), (3.0, 4.0, 5.0)),
}
#: The kinds whose grid gives the observer bandwidth as a multiple of the tracking bandwidth
#: (ADRC's ``k_eso``); the sweep designs with ``w_3 = k_eso * w``.
_RELATIVE_THIRD = ("adrc",)
#: Factors (on the bandwidths, on the observer/integral bandwidths) of the grid tried in turn
#: when no design of the grid is within the radius limit (the grid is for set C; a muscle whose
#: pressure-to-force gain spreads more over the range needs, for the PID, a faster pair and a
#: slower integral: its worst corner is at 2 mm, where the gain is smallest).
SWEEP_FALLBACKS: tuple[tuple[float, float], ...] = (
    (1.15, 1.0),
    (1.0, 0.5),
    (1.15, 0.5),
    (1.15, 0.2),
    (1.3, 0.2),
    (0.85, 1.0),
    (0.85, 0.5),
)
#: The sweep's radius limit per kind: the limit under which the search of
#: :mod:`pm_mujoco.design.tuning` found its gains on set C (NDOBC: 0.80, the PID: 0.95), so that
#: a design has at least the margin the searched gains have.
SWEEP_RADIUS_LIMITS: dict[str, float] = {"ndobc": 0.80, "pid": 0.95, "pid-plain": 0.95, "adrc": 0.95}


@dataclass(frozen=True)
class DesignResult:
    """Outcome of :func:`design_sweep`.

    Attributes
    ----------
    kind : str
    gains : dict
        The chosen design's gains.
    damping, bandwidth_rad_s, observer_bandwidth_rad_s : float
        The chosen design's knobs.
    worst_radius : float
        Its worst spectral radius over the 64 corners x 3 operating points.
    cost_mm : float
        Its worst sine RMS over C, C1, C2 (:func:`~pm_mujoco.design.tuning.cost_plants` of the model) [mm]
        (``inf`` if not evaluated).
    radius_limit : float
    meets_limit : bool
        Whether ``worst_radius <= radius_limit``; if no design of the grid does, the result is
        the one with the smallest radius (best effort), its cost evaluated all the same.
    candidates : tuple of (damping, w, w_3, worst radius, cost_mm)
        Every design of the grid (radius ``inf``: not placeable with positive gains; cost
        ``inf``: not evaluated, the radius being above the limit, or the run diverged).
    seconds : float
        Wall time of the sweep [s].
    verified : bool
        Whether the design passed the verification (``verify``); designs within the limit are
        verified in order of cost and the first that passes is the result.
    verdict : str
        The verification's one line (for a best effort: that of the lowest-cost design).
    runs : tuple of (str, str, bool, float)
        Its verification: (reference, corner, diverged, RMS [mm]) per run (empty if not verified).
    rejected : int
        Designs within the limit, of lower cost, that failed the verification.
    """

    kind: str
    gains: dict[str, float]
    damping: float
    bandwidth_rad_s: float
    observer_bandwidth_rad_s: float
    worst_radius: float
    cost_mm: float
    radius_limit: float
    meets_limit: bool
    candidates: tuple[tuple[float, float, float, float, float], ...]
    seconds: float
    verified: bool = False
    verdict: str = "not verified"
    runs: tuple[tuple[str, str, bool, float], ...] = ()
    rejected: int = 0

    def summary(self) -> str:
        """One line: the knobs, the gains, the radius and the cost."""
        gains = ", ".join(f"{k}={v:.6g}" for k, v in self.gains.items())
        return (
            f"designed {self.kind}: w={self.bandwidth_rad_s:g} rad/s, w_3={self.observer_bandwidth_rad_s:g} rad/s, "
            f"zeta={self.damping:g} -> {gains}; worst corner radius {self.worst_radius:.4f} "
            f"(limit {self.radius_limit:.2f}{'' if self.meets_limit else ', NOT met'}), worst sine RMS "
            f"{self.cost_mm:.5f} mm; {len(self.candidates)} designs in {self.seconds:.1f} s; verification: "
            f"{self.verdict if self.verified else 'NOT passed (' + self.verdict + ')'}"
        )


def design_sweep(
    kind: str,
    model: MuscleParams | None = None,
    *,
    dampings: Sequence[float] | None = None,
    bandwidths_rad_s: Sequence[float] | None = None,
    observer_bandwidths_rad_s: Sequence[float] | None = None,
    radius_limit: float | None = None,
    control_rate_hz: float = 100.0,
    friction=None,
    verify: bool = True,
    box=None,
    log: Callable[[str], None] | None = None,
) -> DesignResult:
    """Design on the grid (default :data:`SWEEP_GRIDS`) and keep the best design.

    Every design's worst radius over the 64 corners x 3 operating points
    (:func:`~pm_mujoco.design.tuning.corner_radii`) is computed; those within ``radius_limit``
    (default :data:`SWEEP_RADIUS_LIMITS`) are rolled out on the sine over the model and its
    x0.9/x1.1 sets (:func:`~pm_mujoco.design.tuning.scenario_cost`), and the lowest worst RMS wins
    (ties: the smaller radius, then the grid order). If no design of the grid is within the
    limit, the grid is designed again with its bandwidths multiplied by the factors of
    :data:`SWEEP_FALLBACKS`, one pair after the other, until one is (every design is in
    ``candidates``); if none is, the result is the design with the smallest radius. ``friction`` (a
    :class:`~pm_mujoco.core.friction.FrictionModel`) is the friction in the controller's model; it
    does not move the poles (it acts along the reference only) but it changes the cost. ``box``
    is the corners' relative half-width per coefficient (a float or a mapping, as
    :func:`~pm_mujoco.design.tuning.corner_radii` takes it; default +-10 %).
    With ``verify`` (default) the designs within the limit are then verified as the tuning
    procedure verifies a candidate (rollouts with friction on all 64 corners, sine and step, no
    divergence, spread rule), one after the other in order of cost, and the first that passes
    is the result (``verified``); the linear margin does not see large-signal events
    such as a safety stop in the sine's start transient. Deterministic: the same arguments
    give the same result.
    """
    if kind not in DESIGN_KINDS:
        raise ParameterError("kind", f"must be one of {', '.join(DESIGN_KINDS)}, got {kind!r}")
    t0 = time.perf_counter()
    model = model or muscle_set("C")
    grid = SWEEP_GRIDS[kind]
    dampings = tuple(grid[0] if dampings is None else dampings)
    bandwidths = tuple(grid[1] if bandwidths_rad_s is None else bandwidths_rad_s)
    thirds = tuple(grid[2] if observer_bandwidths_rad_s is None else observer_bandwidths_rad_s)
    limit = SWEEP_RADIUS_LIMITS[kind] if radius_limit is None else radius_limit
    limit = check_range("radius_limit", limit, 0.0, 1.0, low_open=True)

    def make(gains):
        return lambda: make_controller(
            kind, model=model, control_rate_hz=control_rate_hz, gains=gains, friction=friction
        )

    make(None)()  # a controller that cannot be built at all (ADRC without pyadrc) is refused here, by name

    rows = []
    for scale, scale3 in ((1.0, 1.0), *SWEEP_FALLBACKS):  # other bandwidths until a design is within the limit
        for zeta in dampings:
            for w in bandwidths:
                for third in thirds:
                    w3 = third * scale3 * (w * scale if kind in _RELATIVE_THIRD else 1.0)
                    try:
                        gains = design_gains(
                            kind,
                            model,
                            bandwidth_rad_s=w * scale,
                            observer_bandwidth_rad_s=w3,
                            damping=zeta,
                            control_rate_hz=control_rate_hz,
                        )
                        radius = max(corner_radii(make(gains), model=model, box=box))
                    except ValueError:
                        gains, radius = None, math.inf
                    rows.append([zeta, w * scale, w3, radius, math.inf, gains])
        if any(r[3] <= limit for r in rows):
            break
    within = [i for i, r in enumerate(rows) if r[3] <= limit]
    for i, cost in zip(
        within, _costs(kind, model, control_rate_hz, friction, [rows[i][5] for i in within]), strict=True
    ):
        rows[i][4] = cost
    if log:
        for zeta, w, w3, radius, cost, _gains in rows:
            log(f"zeta={zeta:g} w={w:g} w_3={w3:g}: worst radius {radius:.4f}, cost {cost:.5g} mm")
    feasible = sorted(
        (i for i, r in enumerate(rows) if r[3] <= limit and math.isfinite(r[4])),
        key=lambda i: (rows[i][4], rows[i][3], i),
    )
    verdict, runs, verified, rejected = "not verified", (), False, 0
    if feasible:
        best = feasible[0]
        if verify:
            for i in feasible:
                passed, text, verified_runs = _verify(kind, model, control_rate_hz, friction, rows[i][5], box)
                if log:
                    log(f"verify zeta={rows[i][0]:g} w={rows[i][1]:g} w_3={rows[i][2]:g}: {text}")
                if passed:
                    best, verdict, runs, verified = i, text, tuple(verified_runs), True
                    break
                rejected += 1
                if i == feasible[0]:
                    verdict = text  # a best effort's: the lowest cost's
    else:
        placed = [i for i, r in enumerate(rows) if r[5] is not None]
        if not placed:
            raise ParameterError(
                "bandwidths_rad_s", f"no design of the grid could be placed with positive gains for {kind}"
            )
        best = min(placed, key=lambda i: (rows[i][3], i))
        rows[best][4] = _costs(kind, model, control_rate_hz, friction, [rows[best][5]])[0]
    zeta, w, w3, radius, cost, gains = rows[best]
    return DesignResult(
        kind=kind,
        gains=gains,
        damping=zeta,
        bandwidth_rad_s=w,
        observer_bandwidth_rad_s=w3,
        worst_radius=radius,
        cost_mm=cost,
        radius_limit=limit,
        meets_limit=radius <= limit,
        candidates=tuple(tuple(r[:5]) for r in rows),
        seconds=time.perf_counter() - t0,
        verified=verified,
        verdict=verdict,
        runs=runs,
        rejected=rejected,
    )


def design_tuning_result(
    kind: str,
    model: MuscleParams | None = None,
    *,
    control_rate_hz: float = 100.0,
    friction=None,
    box=None,
    log: Callable[[str], None] | None = None,
) -> TuningResult:
    """:func:`design_sweep` (verified) as a :class:`TuningResult`, for ``pm-mujoco tune --method design``.

    The chosen design's verification (the corners of ``box`` with friction, sine and 15 mm step)
    fills the result's, so that the command writes the same files as the search. ``evaluations``
    is the number of designs; ``rejected`` the lower-cost designs that failed the verification.
    When no design meets the radius limit and passes the verification, the result is the best
    effort (``meets_margin`` False, as :func:`~pm_mujoco.design.tuning.tune`'s step 6): the sweep's
    design, its verification run on every corner and reference, and ``failures`` listing what fails.
    """
    model = model or muscle_set("C")
    design = design_sweep(kind, model, control_rate_hz=control_rate_hz, friction=friction, box=box, log=log)
    if log:
        log(design.summary())
    meets = design.meets_limit and design.verified
    if meets:
        runs = list(design.runs)
    else:
        runs = _verify(kind, model, control_rate_hz, friction, design.gains, box, stop_at_divergence=False)[2]
    radii = corner_radii(
        lambda: make_controller(
            kind, model=model, control_rate_hz=control_rate_hz, gains=design.gains, friction=friction
        ),
        model=model,
        box=box,
    )
    labels = [label for label, _params in corner_params(model, DEFAULT_BOX if box is None else box)]
    return verified_result(
        design.gains,
        cost_mm=design.cost_mm,
        worst_radius=design.worst_radius,
        radius_limit=design.radius_limit,
        evaluations=len(design.candidates),
        rejected=design.rejected,
        runs=runs,
        meets_margin=meets,
        corner_radii=tuple(zip(labels, radii, strict=True)),
        failure_limit=design.radius_limit,
    )
