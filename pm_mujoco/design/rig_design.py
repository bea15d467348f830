"""Gains from the model for the rig loop: pole placement with the estimator separated, not a search.

:func:`rig_design_gains` derives the gains of a rig controller (:class:`controllers.estimated.Estimated`
in front of NDOBC with ``H1`` on the reference, or the fair PID; :data:`controllers.presets.RIG_PRESETS`'s
keys) from the controller's model, the rig's delay and valve lag and a few bandwidths;
:func:`rig_design_sweep` picks the bandwidths on a small fixed grid (:data:`RIG_SWEEP_GRIDS`) by the
tuning procedure's measures: the worst spectral radius over the box's 64 corners x 3 operating points
(:func:`~pm_mujoco.design.tuning.corner_radii` with the rig: the period map with the delay, the
differenced position, the valve lag and every controller state, estimator included), then the
worst sine RMS over the model x1/x0.9/x1.1 on the rig, then the verification rollouts (64 corners
with friction, sine and step, on the rig: no safety stop, the spread rule). Deterministic; each
verification is 128 rollouts of 10 s, about 19 s on 2 idle cores and most of a tune's time.

The rig NDOBC's estimator has the stiffness term (``stiffness_rate`` :data:`RIG_STIFFNESS_RATE`,
:mod:`controllers.estimator`). The radii linearise it with its slope frozen at what it settles to on
each corner (:meth:`controllers.estimated.Estimated.linearisation`); the rollouts run it as it is.

The design
----------
**Separation.** The estimator (:mod:`controllers.estimator`) predicts the state over the delay with
the controller's model and the measured hold pressures, so with the model exact the loop's
eigenvalues are those of state feedback on the plant's own period map plus the estimator's
(``exp(-w_e T r)`` and the disturbance's ``exp(-w_d T)``, its two bandwidths). The tracking part is
designed on the ZOH period map of the controller's model with the rig's valve lag,
``z = (x, xd, P_ch)`` at rest at the design point ``x0`` (15 mm; :func:`plant_period_map`, RK4), with
no viscous plant friction: NDOBC's disturbance estimate cancels whatever the model leaves out
(the plant's 5 N*s/m included), so the loop it closes is the model's.

**NDOBC.** Linearised at ``x0``, the rig NDOBC's pressure is ``dP = -(Kp dx + K dxd)/g``
(``g = F1 - K1 x0`` [N/Pa], ``H1`` on the reference) and the valve lead makes the command
``du = (1 + l) dP - l dP_ch`` with ``l = c f/(1 - f)`` (``c``: ``valve_compensation``,
``f = (tau/T)(1 - exp(-T/tau))``). That is state feedback ``du = -L z`` with
``L = ((1 + l) Kp/g, (1 + l) K/g, l)``: three gains for three poles. Ackermann's formula places
``exp(s T)`` of the pair ``s = w(-zeta +- j sqrt(1 - zeta^2))`` and the valve pole ``exp(-w_v T)``,
and ``l = L_2``, ``Kp = g L_0/(1 + l)``, ``K = g L_1/(1 + l)``.

**Fair PID.** With the integral in the state (``q_{k+1} = q_k - T x_k``, as
:mod:`pm_mujoco.design.gain_design`), ``du = -L (x, xd, P_ch, q)`` with
``L = ((1 + l)(kp + ki T), (1 + l) kd, l, -(1 + l) ki)``: four poles, the fourth the integral's
``exp(-w_i T)`` with ``w_i`` = :data:`PID_INTEGRAL_RATIO` x ``w``.

A design whose gains are negative or whose ``c`` is outside [0, 1] is not placeable (radius ``inf``).
The soft start (``start_blend_s``) is a large-signal choice and keeps the preset's value.

**Where separation is approximate.** The estimator integrates each hold at its mean pressure
while the chamber follows the valve exponentially within the hold, and it knows no viscous
plant friction; the loop's dominant poles therefore sit 0.1-0.2 further out than placed
(:func:`~pm_mujoco.design.linear_loop.fast_spectral_radii` on the nominal plant), and its
chamber reconstruction has a fixed mode at ``a - (1 - a) f/(1 - f)`` (``a = exp(-T/tau)``;
-0.718 for the rig's 10 ms at 100 Hz) that no gain moves. The sweep ranks by the radius of the
true loop, so the grid's knobs only have to span the designs, not hit the poles exactly.

Measured (:data:`~pm_mujoco.core.rig_profile.RIG`, 100 Hz; ``run_tuning(..., method="design")``)
---------------------------------------------------------------------------------------------
"seeded": set C with every coefficient x ``default_rng(7).uniform(0.8, 1.2, 6)``
(tests/test_rig_design.py); "fr": friction in the controller's model. The first eight rows are
NDOBC designs without the estimator's stiffness term (``stiffness_rate=0``) on the former 54-design
grid (w 130/160/200 rad/s); the last row is the default, with the term (:data:`RIG_STIFFNESS_RATE`)
on :data:`RIG_SWEEP_GRIDS`. RMS: the rig sine on the
model x1 / x0.9 / x1.1 (C, C1, C2 for set C); corners: the verification's 64 corners with plant
friction (sine median / worst); time on 2 cores shared with other jobs (load average 7-11).

=============  ======  ============  ==================  ======================  =======  ======
case           box     worst radius  RMS [mm]            corner sine [mm]        verdict  time
=============  ======  ============  ==================  ======================  =======  ======
NDOBC C        +-2 %   0.8198        0.143 0.160 0.128   0.191 / 0.314           meets    43 s
NDOBC C fr     +-2 %   0.8128        0.015 0.029 0.019   0.122 / 0.281           meets    42 s
PID C          +-2 %   0.9377        0.208 0.229 0.191   0.209 / 0.391           meets    51 s
NDOBC seeded   +-2 %   0.9926        0.113 0.127 0.100   0.153 / 0.253           meets    41 s
NDOBC seed fr  +-2 %   0.9300        0.010 0.021 0.018   0.101 / 0.229           meets    45 s
PID seeded     +-2 %   0.9332        0.192 0.208 0.180   0.193 / 0.338           meets    51 s
NDOBC C fr     +-10 %  1.0193        0.022 0.032 0.027   0.443 / 3.97, no stop   best ef  45 s
PID C fr       +-10 %  1.0263        0.151 0.179 0.132   0.737 / 4 stops         best ef  45 s
NDOBC C fr w1  +-10 %  0.9908        0.036 0.041 0.039   0.134 / 0.4155, no stop meets    29 s
=============  ======  ============  ==================  ======================  =======  ======

The last row's time is for one verification on an idle machine (2 cores): about 9 s for the 54
designs' radii and the costs, 19-22 s per verification. With the term four designs are below 1 on
every corner (0.990-0.999). Ranked by cost alone, the first two fail the spread rule (w 200 rad/s:
sine worst 0.81 mm against a median of 0.137; w 130: step worst 0.109 against 0.016), and the two
at w 160 pass. The screen (the sine on each design's largest-radius corner) finds the first's
0.81 mm on that corner (0.808 mm, against 0.158-0.163 mm for the other three), so it is verified
last, and the tune verifies two. The estimator pair (120,
200) rad/s has smaller radii (0.958), but all of its designs below 1 fail the step's spread. Without
a friction model in the controller, the chosen design tracks C1 at 0.1547 mm, and the best of 34
designs below 1 measured around it at 0.1496 mm. The ``rig`` preset without a friction model (the
search's gains with the term, radius 1.06 on this box) gives 0.1463 mm, within the rig's 0.15 mm
floor, so it stays the preset there; with friction in the model the preset is the last row's design
(:data:`controllers.presets.RIG_FRICTION_PRESETS`).

**The rig PID with the stiffness term** (:data:`RIG_STIFFNESS_RATES`, 1e5 1/(m^2*s); no friction model,
+-10 %): 19 of its 24 designs are below 1, and costing all of them (:data:`RIG_COSTED`), the
cheapest (w 120, zeta 0.5, w_v 120 rad/s, estimator 160/160 rad/s, 0.2207 mm) fails the step's
spread rule (0.1815 against a median of 0.0182 mm) and the next, w 100, zeta 0.5, w_v 250 rad/s,
estimator 250/160 rad/s, passes: radius 0.9925, 0.2243 mm over C, C1 and C2, corners sine
worst 1.277 mm, step worst 0.0760 mm; it is :data:`controllers.presets.RIG_PRESETS`' ``pid``.
Costing only the six smallest radii (0.950-0.958: 0.237-0.252 mm), the three verified all fail
the step's spread. With the integral pole at 0.5 ``w`` instead of :data:`PID_INTEGRAL_RATIO`
the costs fall to 0.208 mm but the 14 cheapest designs fail the step's spread by 3.9-10.7 times.

For comparison the ``rig`` preset NDOBC's gains without the stiffness term: +-2 % radius 0.9035,
+-10 % radius 1.1156; C/C1/C2 worst 0.147 mm (0.049 mm with the friction model); +-10 % corners
worst 2.02 mm (with the friction model 2.01 mm and one safety stop); with the term (the preset):
+-10 % radius 1.0597, corners worst 0.239 mm with the friction model, 0.311 mm without, no stop.
Without the term, on +-10 % no design of the grid (nor of 500 random
knob sets, w 60-350 rad/s, zeta 0.4-1, w_v 40-400, w_e 60-500, w_d 60-600 rad/s) is below 1 on
every corner (best 1.010); the grid's ten smallest radii (1.019-1.024) all run without a safety
stop on the 64 corners but with a worst corner of 3.7-5.7 mm (median 0.40-0.45 mm). Designs with
a radius above 1.1 (w 250-350 rad/s, zeta 0.5) stop on 40-54 of the 64 corners.

**What limits the +-10 % box** (measured with the friction model, 64-corner rig sine with plant
friction, tests/test_rig_design.py). The worst corner is, for every design measured,
``F0+ F1- K0+ K1-`` (B0, B1 change it by < 0.02 mm): at the sine's pressures its stiffness
``K(P) = K0 + K1*P`` is about five times the model's (3 700 against 750 N/m at 250 kPa), so the
disturbance estimate must follow ``dK*x``, some 90 N over the sine. Its error is a tracking
error at twice the sine's frequency, not a limit cycle: without the plant's Coulomb friction it
is within 3 % (grid best effort 3.98 -> 3.89 mm). Linearised there, the loop has a slow real
mode that the nominal loop does not have, and the worst corner's RMS follows its time constant
at 30 mm, about 12-16 mm per second of it over six designs (0.061 s: 0.98 mm, 0.089 s:
1.38 mm, 0.167 s: 2.01 mm (the preset), 0.236 s: 2.84 mm; for the grid's best effort the mode
is unstable there, 1.0067); it shortens with ``Kp/K`` and little else. A radius below 1 is
reachable outside the knob family: Nelder-Mead on the worst radius
over the five raw gains (``Kp``, ``K``, the two estimator bandwidths, ``valve_compensation``),
restarted once from the grid's best effort, reaches 0.9927 (``Kp`` 3571 N/m, ``K`` 184.7 N*s/m,
estimator 163.2/78.8 rad/s, ``c`` 0.601), but its damping (``Kp/K`` 19) leaves that mode at
0.236 s: worst corner 2.84 mm, median 0.79 mm, no stop. A short mode needs ``Kp/K`` of 70-130,
and the corners with more force gain and less damping (``F1+ K0+ K1- B0-``) then stop: the
smallest worst corner found without a stop is 1.38 mm (median 0.50 mm, radius 1.118; ``Kp``
4706 N/m, ``K`` 65.92 N*s/m, estimator 153.7/84.9 rad/s, ``c`` 0.822, by Nelder-Mead on the
32 ``K0+`` corners' rollouts; its third closed-loop pole on the nominal plant is real and
negative, -0.225, outside the knob family's ``exp(-w_v T)``), and 0.98 mm on the stiff corners
(``Kp/K`` 128, radius 1.157) stops on four others.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from controllers import Controller
from controllers.presets import RIG_PRESETS, make_controller
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import MuscleParams, PlantConfig, check_range, corner_params, muscle_set
from pm_mujoco.core.rig_profile import RIG, Rig
from pm_mujoco.design.gain_design import _ackermann, _batch_costs, _sine_rms
from pm_mujoco.design.linear_loop import plant_period_map
from pm_mujoco.design.tuning import (
    DEFAULT_BOX,
    TuningResult,
    corner_radii,
    cost_plants,
    verified_result,
    verify_corners,
)

__all__ = [
    "DESIGN_POINT_M",
    "PID_INTEGRAL_RATIO",
    "RIG_COSTED",
    "RIG_DESIGN_KINDS",
    "RIG_STIFFNESS_RATE",
    "RIG_STIFFNESS_RATES",
    "RIG_SWEEP_GRIDS",
    "RIG_VERIFICATIONS",
    "RigDesignResult",
    "rig_design_gains",
    "rig_design_sweep",
    "rig_design_tuning_result",
]

#: The controller kinds :func:`rig_design_gains` designs (their rig variants).
RIG_DESIGN_KINDS = ("ndobc", "pid")
#: Contraction of the design point [m] (the middle of the sine).
DESIGN_POINT_M = 0.015
#: The PID's integral pole bandwidth over its tracking bandwidth.
PID_INTEGRAL_RATIO = 0.25

#: The sweep's grid per kind: (bandwidths w, dampings zeta, valve bandwidths w_v, estimator
#: bandwidth pairs (w_e, w_d)) [rad/s]. From a coarse exploration on set C (243 designs per kind):
#: NDOBC's smallest +-10 % radii lie at w 130-200 rad/s, zeta 0.7-1, w_v 80-170 rad/s with the
#: estimator at (150, 250) rad/s; the PID's at w 80-120 rad/s, zeta 0.5-0.7. A muscle stiffer than
#: set C needs the larger w: at 130-160 rad/s its placement asks for a negative ``Kp``. The PID's
#: w 80 rad/s designs (12 of the former 36) cost 0.27-0.37 mm on set C and track their hardest
#: corner at 1.2-1.4 mm or stop there, against 0.22-0.25 mm and 0.14-0.21 mm for the best of
#: w 100-120 rad/s, so the grid no longer holds them.
RIG_SWEEP_GRIDS: dict[str, tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], tuple]] = {
    "ndobc": ((130.0, 160.0, 200.0), (0.7, 0.85, 1.0), (80.0, 120.0, 170.0), ((150.0, 250.0), (220.0, 160.0))),
    "pid": ((100.0, 120.0), (0.5, 0.7), (60.0, 120.0, 250.0), ((250.0, 160.0), (160.0, 160.0))),
}
#: The rig NDOBC's stiffness-term rate [1/(m^2*s)] (:mod:`controllers.estimator`): measured with the
#: ``rig`` preset's gains, 5e3-3e4 stop on no +-10 % corner and 5e4 on four soft ones; 1e4 learns the
#: stiff corner's slope within 0.5 s of the soft start.
RIG_STIFFNESS_RATE = 1.0e4
#: The stiffness-term rate [1/(m^2*s)] of each kind's designs. The rig PID's estimator predicts with
#: the learnt slope (the PID has no disturbance feedback): on set C's +-10 % box its designs' step
#: fails the spread rule on the soft corners ``F0+ F1- K0- K1+`` on 4 checks at 3e3-3e4 and on 1
#: at 5e4-3e5 (w 100 rad/s, zeta 0.7); with 1e5 a design of the grid passes.
RIG_STIFFNESS_RATES = {"ndobc": RIG_STIFFNESS_RATE, "pid": 1.0e5}
#: How many designs within the radius limit (smallest radius first) get their cost rolled out, per
#: kind (None: all of them). The PID costs every design within the limit: its radius does not rank
#: its designs' tracking (on set C the design that passes has the second largest radius of those
#: below 1, 0.9925).
RIG_COSTED: dict[str, int | None] = {"ndobc": 6, "pid": None}
#: How many of those (in order of the larger of the cost and the hardest corner's sine) may be
#: verified; the verification is most of a tune's time. On set C's +-10 % box the second passes
#: (the module docstring).
RIG_VERIFICATIONS = 3


def _hold_mean_factor(tau_s: float, period_s: float) -> float:
    """``f = (tau/T)*(1 - exp(-T/tau))`` (0 without a lag)."""
    return tau_s / period_s * -math.expm1(-period_s / tau_s) if tau_s > 0.0 else 0.0


def rig_design_gains(
    kind: str,
    model: MuscleParams | None = None,
    *,
    bandwidth_rad_s: float,
    damping: float,
    valve_bandwidth_rad_s: float,
    estimator_bandwidth_rad_s: float,
    disturbance_bandwidth_rad_s: float,
    rig: Rig = RIG,
    control_rate_hz: float = 100.0,
    design_point_m: float = DESIGN_POINT_M,
    stiffness_rate: float | None = None,
) -> dict[str, float]:
    """The rig gains of the module docstring for one set of knobs.

    Parameters
    ----------
    kind : {"ndobc", "pid"}
    model : MuscleParams, optional
        The controller's model, also the design plant (default set C).
    bandwidth_rad_s, damping : float
        The tracking pair: ``w`` [rad/s] > 0, ``zeta`` in (0, 1].
    valve_bandwidth_rad_s : float
        ``w_v`` [rad/s] > 0, the pole of the valve state (unused without a valve lag).
    estimator_bandwidth_rad_s, disturbance_bandwidth_rad_s : float
        The estimator's ``w_e`` and ``w_d`` [rad/s] (:func:`controllers.estimator.estimator_params`).
    rig : Rig
        The rig profile (its delay is the estimator's; its valve lag is in the design plant).
    control_rate_hz : float
    design_point_m : float
        In [0, 0.045] m.
    stiffness_rate : float, optional
        The estimator's stiffness-term rate [1/(m^2*s)], in [0, 1e7] (0: no term); default
        :data:`RIG_STIFFNESS_RATES` of ``kind``. It is not placed: the term is frozen in the period
        map (:meth:`controllers.estimated.Estimated.linearisation`).

    Returns
    -------
    dict
        Every key of ``RIG_PRESETS[kind]``.

    Raises
    ------
    ValueError
        A bad argument, or knobs that need a negative gain or a ``valve_compensation`` outside [0, 1].
    """
    if kind not in RIG_DESIGN_KINDS:
        raise ParameterError("kind", f"must be one of {', '.join(RIG_DESIGN_KINDS)}, got {kind!r}")
    if not isinstance(rig, Rig):
        raise ParameterError("rig", f"must be a pm_mujoco.core.rig_profile.Rig, got {rig!r}")
    model = model or muscle_set("C")
    rate = check_range("control_rate_hz", control_rate_hz, 0.0, 1.0e4, low_open=True, unit="Hz")
    point = check_range("design_point_m", design_point_m, 0.0, 0.045, unit="m")
    w = check_range("bandwidth_rad_s", bandwidth_rad_s, 0.0, low_open=True, unit="rad/s")
    zeta = check_range("damping", damping, 0.0, 1.0, low_open=True)
    w_v = check_range("valve_bandwidth_rad_s", valve_bandwidth_rad_s, 0.0, low_open=True, unit="rad/s")
    period = 1.0 / rate
    config = rig.plant_config(PlantConfig(muscle=model)).replace(viscous_friction_ns_per_m=0.0)
    ad, bd, _p0 = plant_period_map([config], [point], period, integrator="rk4")
    ad, bd = ad[0], bd[0]
    n = ad.shape[0]
    lag = n == 3
    g = model.F1 - model.K1 * point
    s = w * complex(-zeta, math.sqrt(max(0.0, 1.0 - zeta * zeta)))
    poles = [np.exp(s * period), np.exp(np.conj(s) * period)] + ([math.exp(-w_v * period)] if lag else [])
    if kind == "ndobc":
        gain = _ackermann(ad, bd, np.array(poles))
        lead = float(gain[2]) if lag else 0.0
        gains = {"Kp": g * gain[0] / (1.0 + lead), "K": g * gain[1] / (1.0 + lead)}
    else:
        a = np.zeros((n + 1, n + 1))
        a[:n, :n] = ad
        a[n, 0] = -period
        a[n, n] = 1.0
        poles.append(math.exp(-PID_INTEGRAL_RATIO * w * period))
        gain = _ackermann(a, np.r_[bd, 0.0], np.array(poles))
        lead = float(gain[2]) if lag else 0.0
        ki = -gain[n] / (1.0 + lead)
        gains = {"kp": gain[0] / (1.0 + lead) - ki * period, "ki": ki, "kd": gain[1] / (1.0 + lead)}
    gains = {k: float(v) for k, v in gains.items()}
    f = _hold_mean_factor(rig.valve_time_constant_s, period)
    compensation = lead * (1.0 - f) / f if lag else 0.0
    bad = [k for k, v in gains.items() if not (math.isfinite(v) and v >= 0.0)]
    if bad or not (lead > -1.0 and 0.0 <= compensation <= 1.0):
        raise ParameterError(
            "bandwidth_rad_s",
            f"w={w!r}, zeta={zeta!r}, w_v={w_v!r} rad/s need gains {gains} and valve_compensation "
            f"{compensation:.6g} (negative gains {bad}; the compensation must be in [0, 1])",
        )
    gains.update(
        bandwidth_rad_s=check_range(
            "estimator_bandwidth_rad_s", estimator_bandwidth_rad_s, 0.0, low_open=True, unit="rad/s"
        ),
        disturbance_bandwidth_rad_s=check_range(
            "disturbance_bandwidth_rad_s", disturbance_bandwidth_rad_s, 0.0, low_open=True, unit="rad/s"
        ),
        valve_compensation=compensation,
        start_blend_s=RIG_PRESETS[kind]["start_blend_s"],
    )
    rate_s = RIG_STIFFNESS_RATES[kind] if stiffness_rate is None else stiffness_rate
    gains["stiffness_rate"] = check_range("stiffness_rate", rate_s, 0.0, 1e7, unit="1/(m^2*s)")
    return {k: float(v) for k, v in gains.items()}


def _factory(kind, model, rate, rig, friction, gains) -> Callable[[], Controller]:
    return lambda: make_controller(
        kind, preset="rig", rig=rig, model=model, control_rate_hz=rate, gains=gains, friction=friction
    )


def _costs(kind, model, rate, rig, friction, designs: Sequence[dict]) -> list[float]:
    """The worst sine RMS on the rig over :func:`cost_plants` of each design, in one batch (inf: a safety
    stop; :func:`~pm_mujoco.design.gain_design._batch_costs`)."""
    return _costs_and_screens(kind, model, rate, rig, friction, designs)[0]


def _costs_and_screens(
    kind, model, rate, rig, friction, designs: Sequence[dict], hardest: Sequence[MuscleParams] = ()
) -> tuple[list[float], list[float]]:
    """Each design's cost (:func:`_costs`) and, with ``hardest`` (one corner per design: its largest
    radius), its screen: the rig sine RMS [mm] on that corner. One batch for both (inf: a safety stop)."""
    controllers = [_factory(kind, model, rate, rig, friction, g)() for g in designs]
    if not hardest:
        return _batch_costs(kind, controllers, model, rate, rig=rig), [math.nan] * len(designs)
    plants = [[*cost_plants(model), corner] for corner in hardest]
    rms = _sine_rms(kind, controllers, plants, rate, rig)
    return [max(r[:-1]) for r in rms], [r[-1] for r in rms]


def _verify(kind, model, rate, rig, friction, gains, box, stop_at_divergence=True):
    """The verification on the rig (:func:`~pm_mujoco.design.tuning.verify_corners`: 64 corners of ``box``
    with friction, sine and step): ``(passed, verdict, runs)``. The step runs first: the screen has
    already rolled out the sine on the design's hardest corner, so a design that reaches the
    verification fails it mostly on the step (set C's rig tune with friction: its first design),
    and a failing step then ends it without the sine's batch."""
    return verify_corners(
        _factory(kind, model, rate, rig, friction, gains),
        stop_at_divergence=stop_at_divergence,
        step_first=True,
        model=model,
        control_rate_hz=rate,
        rig=rig,
        box=box,
    )


@dataclass(frozen=True)
class RigDesignResult:
    """Outcome of :func:`rig_design_sweep`.

    Attributes
    ----------
    kind : str
    gains : dict
    knobs : tuple of float
        ``(w, zeta, w_v, w_e, w_d)`` of the chosen design.
    worst_radius : float
        Its worst radius over the box's corners x 3 operating points, on the rig.
    corner_radii : tuple of float
        Per corner (the order of :func:`~pm_mujoco.core.params.corner_params`).
    cost_mm : float
        Its worst sine RMS on the rig over the model x1/x0.9/x1.1 [mm].
    hardest_corner_rms_mm : float
        Its rig sine RMS on its largest-radius corner [mm] (nan: not screened, a best effort).
    radius_limit : float
    meets_limit : bool
    candidates : tuple of (w, zeta, w_v, w_e, w_d, worst radius, cost_mm, hardest corner's RMS [mm])
        Every design of the grid (``cost_mm`` inf and the corner's RMS nan where not rolled out).
    verified : bool
    verdict : str
    runs : tuple
        Its verification (empty if not verified).
    rejected : int
        Designs of lower cost within the limit that failed the verification.
    seconds : float
    """

    kind: str
    gains: dict[str, float]
    knobs: tuple[float, ...]
    worst_radius: float
    corner_radii: tuple[float, ...]
    cost_mm: float
    hardest_corner_rms_mm: float
    radius_limit: float
    meets_limit: bool
    candidates: tuple[tuple[float, ...], ...]
    verified: bool
    verdict: str
    runs: tuple[tuple[str, str, bool, float], ...]
    rejected: int
    seconds: float

    def _hardest(self) -> str:
        if math.isnan(self.hardest_corner_rms_mm):
            return "hardest corner not screened"
        return f"its hardest corner {self.hardest_corner_rms_mm:.4f} mm"

    def summary(self) -> str:
        """One line: the knobs, the gains, the radius, the cost, the hardest corner and the verification."""
        w, zeta, w_v, w_e, w_d = self.knobs
        gains = ", ".join(f"{k}={v:.6g}" for k, v in self.gains.items())
        return (
            f"designed rig {self.kind}: w={w:g} rad/s, zeta={zeta:g}, w_v={w_v:g} rad/s, estimator {w_e:g}/{w_d:g} "
            f"rad/s -> {gains}; worst corner radius {self.worst_radius:.4f} (limit {self.radius_limit:.2f}"
            f"{'' if self.meets_limit else ', NOT met'}), worst sine RMS {self.cost_mm:.5f} mm "
            f"({self._hardest()}); "
            f"{len(self.candidates)} designs in {self.seconds:.1f} s; verification: "
            f"{self.verdict if self.verified else 'NOT passed (' + self.verdict + ')'}"
        )


def rig_design_sweep(
    kind: str,
    model: MuscleParams | None = None,
    *,
    rig: Rig = RIG,
    control_rate_hz: float = 100.0,
    friction=None,
    box: float | Mapping[str, float] | None = None,
    radius_limit: float = 1.0,
    grid: tuple | None = None,
    verify: bool = True,
    log: Callable[[str], None] | None = None,
) -> RigDesignResult:
    """Design on the grid (default :data:`RIG_SWEEP_GRIDS`) and keep the best design.

    Every design's radii on the rig over the corners of ``box`` (default +-10 %) x 3 operating
    points are computed; of those within ``radius_limit`` the :data:`RIG_COSTED` (of ``kind``) smallest radii
    get their cost (the rig sine over the model x1/x0.9/x1.1, with ``friction`` in the controllers'
    model) and their screen (the rig sine on the design's hardest corner, the one of its largest
    radius, where the verification's spread rule fails first), and in order of the larger of the
    two (ties: cost, radius, grid order) at most :data:`RIG_VERIFICATIONS` are verified; the first
    that passes is the result. With none within the limit the result is the
    design of the smallest radius (best effort), its cost evaluated and (with ``verify``) its
    verification run on every corner. Deterministic.
    """
    if kind not in RIG_DESIGN_KINDS:
        raise ParameterError("kind", f"must be one of {', '.join(RIG_DESIGN_KINDS)}, got {kind!r}")
    t0 = time.perf_counter()
    model = model or muscle_set("C")
    limit = check_range("radius_limit", radius_limit, 0.0, 1.0, low_open=True)
    bandwidths, dampings, valves, estimators = RIG_SWEEP_GRIDS[kind] if grid is None else grid
    rows = []  # [w, zeta, w_v, w_e, w_d, radius, cost, gains, corner radii, hardest corner's RMS]
    for w in bandwidths:
        for zeta in dampings:
            for w_v in valves:
                for w_e, w_d in estimators:
                    knobs = (float(w), float(zeta), float(w_v), float(w_e), float(w_d))
                    try:
                        gains = rig_design_gains(
                            kind,
                            model,
                            bandwidth_rad_s=w,
                            damping=zeta,
                            valve_bandwidth_rad_s=w_v,
                            estimator_bandwidth_rad_s=w_e,
                            disturbance_bandwidth_rad_s=w_d,
                            rig=rig,
                            control_rate_hz=control_rate_hz,
                        )
                        radii = corner_radii(
                            _factory(kind, model, control_rate_hz, rig, friction, gains), model=model, rig=rig, box=box
                        )
                    except ValueError:
                        gains, radii = None, [math.inf]
                    rows.append([*knobs, max(radii), math.inf, gains, tuple(radii), math.nan])
    within = sorted((i for i, r in enumerate(rows) if r[5] <= limit), key=lambda i: (rows[i][5], i))[: RIG_COSTED[kind]]
    placed = [i for i, r in enumerate(rows) if r[7] is not None]
    if not placed:
        raise ParameterError("grid", f"no design of the grid could be placed for the rig {kind}")
    best = min(placed, key=lambda i: (rows[i][5], i))
    costed = within or [best]
    hardest = []
    if within:  # the screen: each design's own largest-radius corner
        corners = [params for _label, params in corner_params(model, DEFAULT_BOX if box is None else box)]
        hardest = [corners[int(np.argmax(rows[i][8]))] for i in within]
    costs, screens = _costs_and_screens(
        kind, model, control_rate_hz, rig, friction, [rows[i][7] for i in costed], hardest
    )
    for i, cost, screen in zip(costed, costs, screens, strict=True):
        rows[i][6], rows[i][9] = cost, screen
    if log:
        for r in rows:
            log(
                f"w={r[0]:g} zeta={r[1]:g} w_v={r[2]:g} w_e={r[3]:g} w_d={r[4]:g}: radius {r[5]:.4f} cost {r[6]:.5g} mm"
                f" hardest corner {r[9]:.4g} mm"
            )
    verdict, runs, verified, rejected = "not verified", (), False, 0
    feasible = sorted(
        (i for i in within if math.isfinite(rows[i][6])),
        key=lambda i: (max(rows[i][6], rows[i][9]), rows[i][6], rows[i][5], i),
    )
    if feasible:
        best = feasible[0]
        if verify:
            for i in feasible[:RIG_VERIFICATIONS]:
                passed, text, checked = _verify(kind, model, control_rate_hz, rig, friction, rows[i][7], box)
                if log:
                    log(f"verify w={rows[i][0]:g} zeta={rows[i][1]:g} w_v={rows[i][2]:g}: {text}")
                if passed:
                    best, verdict, runs, verified = i, text, tuple(checked), True
                    break
                rejected += 1
                if i == feasible[0]:
                    verdict = text
    row = rows[best]
    return RigDesignResult(
        kind=kind,
        gains=row[7],
        knobs=tuple(row[:5]),
        worst_radius=row[5],
        corner_radii=row[8],
        cost_mm=row[6],
        hardest_corner_rms_mm=row[9],
        radius_limit=limit,
        meets_limit=row[5] <= limit,
        candidates=tuple((*r[:7], r[9]) for r in rows),
        verified=verified,
        verdict=verdict,
        runs=runs,
        rejected=rejected,
        seconds=time.perf_counter() - t0,
    )


def rig_design_tuning_result(
    kind: str,
    model: MuscleParams | None = None,
    *,
    rig: Rig = RIG,
    control_rate_hz: float = 100.0,
    friction=None,
    box: float | Mapping[str, float] | None = None,
    radius_limit: float = 1.0,
    log: Callable[[str], None] | None = None,
) -> TuningResult:
    """:func:`rig_design_sweep` as a :class:`~pm_mujoco.design.tuning.TuningResult`, for
    ``pm-mujoco tune --rig --method design``.

    A design that meets ``radius_limit`` (the first of ``jobs.tune.RIG_RADIUS_LIMITS``, 1.0) and
    passes the verification meets the margin; otherwise the result is the best effort, its
    verification run on every corner and reference and ``failures`` listing what fails.
    """
    model = model or muscle_set("C")
    design = rig_design_sweep(
        kind, model, rig=rig, control_rate_hz=control_rate_hz, friction=friction, box=box,
        radius_limit=radius_limit, log=log,
    )  # fmt: skip
    if log:
        log(design.summary())
    meets = design.meets_limit and design.verified
    if meets:
        runs = list(design.runs)
    else:
        runs = _verify(kind, model, control_rate_hz, rig, friction, design.gains, box, stop_at_divergence=False)[2]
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
        corner_radii=tuple(zip(labels, design.corner_radii, strict=True)),
        failure_limit=design.radius_limit,
    )
