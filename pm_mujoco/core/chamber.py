"""A pneumatic chamber filled and vented through a proportional valve, with no MuJoCo import.

The chamber is the muscle's bladder plus a dead volume (valve port, fittings, tube). Its gas
is filled from the supply and vented to the atmosphere through the two paths of a
proportional valve; its volume follows the muscle's contraction. Pressures are **absolute**
[Pa] inside this module; the interface to the controllers (the pressure command) is **gauge**
[Pa], as everywhere else in the package.

Valve flow (ISO 6358)
---------------------
The mass flow through one path from the upstream pressure ``p_up`` to ``p_down`` is::

    m_dot = C * rho0 * p_up * sqrt(T0 / T_up) * phi(r),     r = p_down / p_up
    phi(r) = 1                                   for r <= b      (choked)
    phi(r) = sqrt(1 - ((r - b) / (1 - b))**2)     for b < r       (subsonic)

with the sonic conductance ``C`` [m^3/(s*Pa)], the critical pressure ratio ``b`` and the
reference state ``rho0 = 1.185 kg/m^3``, ``T0 = 293.15 K``. ``phi`` has an infinite slope at
``r = 1``: the right-hand side is not Lipschitz there and a fixed-step integrator rattles
about the end pressure. Above ``r = laminar_ratio`` (default 0.999, within 0.1 % of the end
pressure) ``phi`` is therefore continued by the straight line from ``(laminar_ratio,
phi(laminar_ratio))`` to ``(1, 0)``, the laminar region common in pneumatic simulators; it
changes the flow only in that last 0.1 % and ``laminar_ratio = 1`` turns it off. The flow is
signed: if ``p_down > p_up`` the gas flows back, so the chamber pressure cannot pass the
supply or the atmosphere through the valve.

The valve opening ``u`` [-] is in [-1, 1]: ``u > 0`` connects the supply path with the
conductance ``u * C_supply``, ``u < 0`` the exhaust path with ``|u| * C_exhaust``, ``u = 0``
closes both.

Chamber volume (McKibben geometry)
----------------------------------
A braid of threads of length ``b_t`` wound ``n_t`` turns around a cylinder of length
``L`` encloses (Chou and Hannaford's geometry)::

    V_muscle(L) = L * (b_t**2 - L**2) / (4 * pi * n_t**2),    L = L0 - x
    V(x) = V_dead + V_muscle(L0 - x)

and the ideal muscle force is ``-P * dV_muscle/dL = P * (3*L**2 - b_t**2) / (4*pi*n_t**2)``.
The defaults describe a muscle of set C's size: rest length ``L0 = 200 mm`` (the slider's
50 mm end stop is 25 % of it); ``b_t`` and ``n_t`` solve ``V_muscle(L0) = 95 mL`` and
``-dV_muscle/dL(L0) = F1 = 7.1975e-4 m^2`` (set C's force per pressure, so the bladder's
pressure work matches the seed's force gain at ``x = 0``): ``b_t = 0.268 m``, ``n_t = 2.31``
(rounded; a 24.6 mm diameter at a 41.7 degree braid angle). With a 5 mL dead volume,
``V = 99.9 mL`` at ``x = 0``, 101.3 mL at 2 mm, 108.7 mL at 15 mm and 113.8 mL at 30 mm;
the ideal force vanishes at ``L = b_t/sqrt(3)`` (``x = 45 mm``), where ``V`` is largest.

Chamber pressure (polytropic)
-----------------------------
::

    dp/dt = (n * R * T * m_dot - n * p * dV/dt) / V(x),    dV/dt = -dV_muscle/dL * xd

with the polytropic index ``n`` (1 isothermal, 1.4 adiabatic; 1.2 default), ``R = 287 J/(kg*K)``
and the gas temperature ``T``, taken equal to the supply temperature (default 293.15 K = ``T0``,
so ``sqrt(T0/T_up) = 1`` on both paths). For ``n = 1`` this is mass conservation of an
isothermal ideal gas: ``d(p*V)/dt = R*T*m_dot``.

Pressure regulator
------------------
A proportional pressure valve closes a loop on the chamber pressure inside the valve: the
controller's gauge pressure command ``p_cmd`` (clipped to [0, supply gauge]) is turned into the
opening by a PI law evaluated once per physics step::

    e = p_cmd - (p - p_atm)
    u = clip(kp*e + i, -1, 1)
    i <- clip(i + ki*e*dt, -1, 1)   unless u is saturated in the direction of e

Its linearisation about a held pressure ``p`` is ``dp/dt = G * u`` with the valve's pressure
gain ``G`` [Pa/s] per unit opening, ``G_fill = dp/dt(u = 1)`` on the supply side and
``G_vent = -dp/dt(u = -1)`` on the exhaust side (:func:`small_signal_time_constants_s`). The
proportional term alone then closes a first-order loop with the time constants
``tau_fill = 1/(kp*G_fill)`` for a small rise and ``tau_vent = 1/(kp*G_vent)`` for a small fall;
the integral (a zero at ``ki/kp``) removes the offset a moving muscle's volume change leaves.
Large steps are limited by the valve's flow: ``u`` saturates at an error of ``1/kp``.

Choice of the default gains
    A proportional pressure regulator does not follow its set point at the speed its valve
    could fill the volume: its inner loop is tuned for a small-signal bandwidth. We take a
    small-signal time constant of 10 ms (a bandwidth of about 16 Hz) on a load volume of about
    100 mL as typical of proportional pressure regulators (an order of magnitude, not one
    datasheet's figure); intelligent-soft-robots/pam_mujoco models the chamber as fixed
    first-order filters of 16 and 44 ms, and the rig profile
    (:data:`pm_mujoco.core.rig_profile.RIG`) as one of 10 ms, for which the rig presets'
    estimator is designed. The default ``kp = 2e-5 1/Pa`` (fully open at a 50 kPa error)
    puts the geometric mean ``sqrt(tau_fill*tau_vent)`` at 10 ms on the band the muscle
    works in: at the equilibria of set C between 150 kPa (x = -0.5 mm) and 220 kPa (30 mm)
    it is 9.7-10.2 ms (``G_fill`` 7.2e6-8.4e6 Pa/s, ``G_vent`` 3.0e6-3.5e6 Pa/s on 100-114 mL),
    with ``tau_fill`` 6.0-7.0 ms and ``tau_vent`` 14-17 ms: the exhaust path of the same
    conductance vents more slowly. ``ki = 2e-4 1/(Pa*s)`` keeps the regulator's zero at
    10 rad/s, a decade below the loop. ``kp * G * dt`` is at most 0.18 at the 1 ms physics
    step, far inside the fixed-step stability limit 2. The earlier default ``kp = 1e-4``
    (1.2-1.3 ms filling) is as fast as the valve's flow allows, faster than a regulator is
    tuned; with it the rig presets, whose estimator expects 10 ms, oscillate at the sample
    rate.

All the right-hand-side functions are arithmetic on their inputs and work unchanged on
Python floats (one lane) and numpy arrays (N lanes); branches use
:func:`pm_mujoco.core.arrays.where` and :func:`~pm_mujoco.core.arrays.clip`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pm_mujoco.core.arrays import clip, where
from pm_mujoco.core.params import check_range

__all__ = [
    "ATMOSPHERE_PA",
    "GAS_CONSTANT_J_PER_KG_K",
    "REFERENCE_DENSITY_KG_PER_M3",
    "REFERENCE_TEMPERATURE_K",
    "ChamberParams",
    "flow_function",
    "hermite_path",
    "iso6358_mass_flow",
    "path_mass_flow",
    "pressure_rate_pa_per_s",
    "regulated_step",
    "regulator_opening",
    "small_signal_time_constants_s",
    "step_pressure",
    "step_pressure_on_path",
    "valve_mass_flow",
    "volume_m3",
    "volume_slope_m3_per_m",
]

#: ISO 6358 reference density [kg/m^3].
REFERENCE_DENSITY_KG_PER_M3 = 1.185
#: ISO 6358 reference temperature [K].
REFERENCE_TEMPERATURE_K = 293.15
#: Standard atmosphere [Pa absolute].
ATMOSPHERE_PA = 101325.0
#: Specific gas constant of dry air [J/(kg*K)].
GAS_CONSTANT_J_PER_KG_K = 287.0

_ndarray = np.ndarray
_np_sqrt = np.sqrt
_math_sqrt = math.sqrt


def _sqrt(value):
    """Square root of a float (``math.sqrt``) or an array (``numpy.sqrt``); both round correctly,
    so lane ``i`` of an array equals the float computation to the bit."""
    if type(value) is _ndarray:
        return _np_sqrt(value)
    return _math_sqrt(value)


@dataclass(frozen=True)
class ChamberParams:
    """Valve, chamber and regulator of one pneumatic muscle (see the module docstring).

    Attributes
    ----------
    supply_gauge_pa : float
        Supply pressure [Pa gauge], in (0, 2e6]. Default 600 kPa.
    atmosphere_pa : float
        Atmospheric pressure [Pa absolute], in [5e4, 1.2e5]. Default 101.325 kPa.
    supply_conductance_m3_per_s_pa, exhaust_conductance_m3_per_s_pa : float
        ISO 6358 sonic conductance of the fully open supply and exhaust paths
        [m^3/(s*Pa)], in (0, 1e-6]. Default 1e-8 each.
    critical_ratio : float
        ISO 6358 critical pressure ratio ``b`` of both paths, in [0, 0.99]. Default 0.3.
    laminar_ratio : float
        Pressure ratio above which ``phi`` is continued linearly to 0 at ``r = 1``, in
        (critical_ratio, 1]; 1 turns the laminar region off. Default 0.999.
    polytropic_index : float
        ``n`` of the energy equation, in [1, 1.4]. Default 1.2.
    temperature_k : float
        Supply and gas temperature [K], in [200, 400]. Default 293.15 K.
    gas_constant_j_per_kg_k : float
        Specific gas constant [J/(kg*K)], in (0, 1e4]. Default 287 (air).
    rest_length_m : float
        Muscle length at zero contraction ``L0`` [m], in (0, 2]. Default 0.200 m.
    thread_length_m : float
        Braid thread length ``b_t`` [m], in (rest_length_m + 0.010, 10]: the muscle must
        stay shorter than its threads down to the -10 mm end stop. Default 0.268 m.
    turns : float
        Braid turns ``n_t`` [-] over the thread length, in (0, 100]. Default 2.31.
    dead_volume_m3 : float
        Volume outside the muscle (port, fittings, tube) [m^3], in [0, 1e-2]. Default 5 mL.
    regulator_kp_per_pa : float
        Proportional gain of the pressure regulator [1/Pa], in [0, 1e-3]. Default 2e-5
        (a 10 ms small-signal time constant, see the module docstring).
    regulator_ki_per_pa_s : float
        Integral gain of the pressure regulator [1/(Pa*s)], in [0, 1]. Default 2e-4.
    """

    supply_gauge_pa: float = 6.0e5
    atmosphere_pa: float = ATMOSPHERE_PA
    supply_conductance_m3_per_s_pa: float = 1.0e-8
    exhaust_conductance_m3_per_s_pa: float = 1.0e-8
    critical_ratio: float = 0.3
    laminar_ratio: float = 0.999
    polytropic_index: float = 1.2
    temperature_k: float = REFERENCE_TEMPERATURE_K
    gas_constant_j_per_kg_k: float = GAS_CONSTANT_J_PER_KG_K
    rest_length_m: float = 0.200
    thread_length_m: float = 0.268
    turns: float = 2.31
    dead_volume_m3: float = 5.0e-6
    regulator_kp_per_pa: float = 2.0e-5
    regulator_ki_per_pa_s: float = 2.0e-4

    def __post_init__(self) -> None:
        def put(name, low, high, **kw):
            object.__setattr__(self, name, check_range(name, getattr(self, name), low, high, **kw))

        put("supply_gauge_pa", 0.0, 2.0e6, low_open=True, unit="Pa")
        put("atmosphere_pa", 5.0e4, 1.2e5, unit="Pa")
        put("supply_conductance_m3_per_s_pa", 0.0, 1.0e-6, low_open=True, unit="m^3/(s*Pa)")
        put("exhaust_conductance_m3_per_s_pa", 0.0, 1.0e-6, low_open=True, unit="m^3/(s*Pa)")
        put("critical_ratio", 0.0, 0.99)
        put("laminar_ratio", self.critical_ratio, 1.0, low_open=True)
        put("polytropic_index", 1.0, 1.4)
        put("temperature_k", 200.0, 400.0, unit="K")
        put("gas_constant_j_per_kg_k", 0.0, 1.0e4, low_open=True, unit="J/(kg*K)")
        put("rest_length_m", 0.0, 2.0, low_open=True, unit="m")
        put("thread_length_m", self.rest_length_m + 0.010, 10.0, low_open=True, unit="m")
        put("turns", 0.0, 100.0, low_open=True)
        put("dead_volume_m3", 0.0, 1.0e-2, unit="m^3")
        put("regulator_kp_per_pa", 0.0, 1.0e-3, unit="1/Pa")
        put("regulator_ki_per_pa_s", 0.0, 1.0, unit="1/(Pa*s)")

    @property
    def supply_pa(self) -> float:
        """Supply pressure [Pa absolute]."""
        return self.atmosphere_pa + self.supply_gauge_pa


# -- valve flow --------------------------------------------------------------------------


def flow_function(ratio, critical_ratio: float, laminar_ratio: float = 1.0):
    """ISO 6358's ``phi(r)`` with the linear laminar continuation above ``laminar_ratio``.

    Parameters
    ----------
    ratio : float or numpy.ndarray
        ``r = p_down / p_up`` [-], in [0, 1] (values outside are clipped).
    critical_ratio : float
        ``b`` [-], in [0, 1).
    laminar_ratio : float
        Start of the linear region, in (b, 1]; 1 gives ISO 6358's formula unchanged.

    Returns
    -------
    float or numpy.ndarray
        ``phi`` in [0, 1]: 1 up to ``b``, the elliptic subsonic branch up to
        ``laminar_ratio``, then linear to 0 at ``r = 1``.
    """
    r = clip(ratio, 0.0, 1.0)
    b = critical_ratio
    s = (clip(r, b, laminar_ratio) - b) / (1.0 - b)
    phi = _sqrt(1.0 - s * s)
    if laminar_ratio < 1.0:
        phi = where(r > laminar_ratio, phi * ((1.0 - r) / (1.0 - laminar_ratio)), phi)
    return phi


def iso6358_mass_flow(
    p_up_pa,
    p_down_pa,
    conductance_m3_per_s_pa,
    critical_ratio: float,
    *,
    temperature_k: float = REFERENCE_TEMPERATURE_K,
    laminar_ratio: float = 1.0,
):
    """ISO 6358 mass flow [kg/s] from ``p_up_pa`` to ``p_down_pa`` (absolute, ``p_down <= p_up``).

    ``conductance_m3_per_s_pa`` may be an array (a scaled opening per lane). A ``p_down``
    above ``p_up`` is treated as ``r = 1`` (no flow); use :func:`path_mass_flow` for the
    signed flow.
    """
    r = p_down_pa / p_up_pa
    phi = flow_function(r, critical_ratio, laminar_ratio)
    temp = 1.0 if temperature_k == REFERENCE_TEMPERATURE_K else _math_sqrt(REFERENCE_TEMPERATURE_K / temperature_k)
    return conductance_m3_per_s_pa * REFERENCE_DENSITY_KG_PER_M3 * p_up_pa * temp * phi


def path_mass_flow(
    p_a_pa,
    p_b_pa,
    conductance_m3_per_s_pa,
    critical_ratio: float,
    *,
    temperature_k: float = REFERENCE_TEMPERATURE_K,
    laminar_ratio: float = 1.0,
):
    """Signed ISO 6358 mass flow [kg/s] from ``a`` to ``b`` (negative when ``p_b > p_a``)."""
    forward = p_a_pa >= p_b_pa
    p_up = where(forward, p_a_pa, p_b_pa)
    p_down = where(forward, p_b_pa, p_a_pa)
    m = iso6358_mass_flow(
        p_up, p_down, conductance_m3_per_s_pa, critical_ratio, temperature_k=temperature_k, laminar_ratio=laminar_ratio
    )
    return where(forward, m, -m)


def valve_mass_flow(params: ChamberParams, opening, pressure_pa):
    """Mass flow into the chamber [kg/s] at the valve opening ``opening`` [-] and chamber pressure [Pa abs].

    ``opening`` is clipped to [-1, 1]; ``> 0`` scales the supply path's conductance, ``< 0``
    the exhaust path's.
    """
    u = clip(opening, -1.0, 1.0)
    filling = u >= 0.0  # one path is open at a time: evaluate only that one
    p_a = where(filling, params.supply_pa, pressure_pa)
    p_b = where(filling, pressure_pa, params.atmosphere_pa)
    conductance = where(
        filling, u * params.supply_conductance_m3_per_s_pa, (-u) * params.exhaust_conductance_m3_per_s_pa
    )
    m = path_mass_flow(
        p_a,
        p_b,
        conductance,
        params.critical_ratio,
        temperature_k=params.temperature_k,
        laminar_ratio=params.laminar_ratio,
    )
    return where(filling, m, -m)


# -- volume and pressure ------------------------------------------------------------------


def volume_m3(params: ChamberParams, x_m):
    """Chamber volume ``V(x)`` [m^3] at the contraction ``x_m`` [m] (dead volume included)."""
    length = params.rest_length_m - x_m
    b = params.thread_length_m
    return params.dead_volume_m3 + length * (b * b - length * length) / (4.0 * math.pi * params.turns**2)


def volume_slope_m3_per_m(params: ChamberParams, x_m):
    """``dV/dx`` [m^3/m] = ``-dV_muscle/dL``, the ideal McKibben force per pressure [m^2]."""
    length = params.rest_length_m - x_m
    b = params.thread_length_m
    return (3.0 * length * length - b * b) / (4.0 * math.pi * params.turns**2)


def pressure_rate_pa_per_s(params: ChamberParams, pressure_pa, opening, x_m, xd_m_per_s):
    """The polytropic energy equation: ``dp/dt`` [Pa/s] at the absolute chamber pressure ``pressure_pa``.

    Parameters
    ----------
    params : ChamberParams
    pressure_pa : float or numpy.ndarray
        Chamber pressure [Pa absolute].
    opening : float or numpy.ndarray
        Valve opening [-], in [-1, 1].
    x_m, xd_m_per_s : float or numpy.ndarray
        Contraction [m] and its rate [m/s].
    """
    n = params.polytropic_index
    rt = params.gas_constant_j_per_kg_k * params.temperature_k
    m_dot = valve_mass_flow(params, opening, pressure_pa)
    v_dot = volume_slope_m3_per_m(params, x_m) * xd_m_per_s
    return (n * rt * m_dot - n * pressure_pa * v_dot) / volume_m3(params, x_m)


def step_pressure(params: ChamberParams, pressure_pa, opening, x_m, xd_m_per_s, dt_s: float):
    """One classical RK4 step of the chamber pressure [Pa abs] over ``dt_s`` [s].

    The opening is held over the step and the contraction moves at the constant rate
    ``xd_m_per_s``, ``x(t) = x_m + xd_m_per_s*t`` (a muscle held still when it is 0).
    """
    xm = x_m + 0.5 * dt_s * xd_m_per_s
    x1 = x_m + dt_s * xd_m_per_s
    path = (x_m, xd_m_per_s, xm, xd_m_per_s, x1, xd_m_per_s)
    return step_pressure_on_path(params, pressure_pa, opening, path, dt_s)


def hermite_path(x0_m, xd0_m_per_s, x1_m, xd1_m_per_s, dt_s: float) -> tuple:
    """The path points an RK4 step needs, from the states at the two ends of a step.

    Returns ``(x0, xd0, x_mid, xd_mid, x1, xd1)``, the middle from the cubic Hermite curve
    through ``(x0, xd0)`` at 0 and ``(x1, xd1)`` at ``dt_s``: ``x_mid = (x0 + x1)/2 +
    dt*(xd0 - xd1)/8``, ``xd_mid = 1.5*(x1 - x0)/dt - (xd0 + xd1)/4``.
    """
    xm = 0.5 * (x0_m + x1_m) + (0.125 * dt_s) * (xd0_m_per_s - xd1_m_per_s)
    xdm = (1.5 / dt_s) * (x1_m - x0_m) - 0.25 * (xd0_m_per_s + xd1_m_per_s)
    return (x0_m, xd0_m_per_s, xm, xdm, x1_m, xd1_m_per_s)


def step_pressure_on_path(params: ChamberParams, pressure_pa, opening, path: tuple, dt_s: float):
    """One RK4 step of the chamber pressure [Pa abs] along a given muscle path.

    Parameters
    ----------
    path : tuple
        ``(x0, xd0, x_mid, xd_mid, x1, xd1)``: contraction [m] and its rate [m/s] at the
        start, the middle and the end of the step (:func:`hermite_path`).
    """
    x0, v0, xm, vm, x1, v1 = path
    h = dt_s
    k1 = pressure_rate_pa_per_s(params, pressure_pa, opening, x0, v0)
    k2 = pressure_rate_pa_per_s(params, pressure_pa + (0.5 * h) * k1, opening, xm, vm)
    k3 = pressure_rate_pa_per_s(params, pressure_pa + (0.5 * h) * k2, opening, xm, vm)
    k4 = pressure_rate_pa_per_s(params, pressure_pa + h * k3, opening, x1, v1)
    return pressure_pa + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


# -- pressure regulator -------------------------------------------------------------------


def regulator_opening(params: ChamberParams, command_gauge_pa, pressure_pa, integral, dt_s: float):
    """The inner PI pressure loop: valve opening and the next integrator state.

    Parameters
    ----------
    params : ChamberParams
    command_gauge_pa : float or numpy.ndarray
        The controller's pressure command [Pa gauge]; clipped to [0, supply gauge].
    pressure_pa : float or numpy.ndarray
        Chamber pressure [Pa absolute].
    integral : float or numpy.ndarray
        The integrator state [-] (0 at the start).
    dt_s : float
        The regulator's period, the physics step [s].

    Returns
    -------
    opening : float or numpy.ndarray
        Valve opening in [-1, 1].
    integral : float or numpy.ndarray
        The updated integrator state, in [-1, 1]; it is held while the opening saturates in
        the direction of the error (anti-windup).
    """
    command = clip(command_gauge_pa, 0.0, params.supply_gauge_pa)
    error = command - (pressure_pa - params.atmosphere_pa)
    raw = params.regulator_kp_per_pa * error + integral
    opening = clip(raw, -1.0, 1.0)
    wound = ((raw > 1.0) & (error > 0.0)) | ((raw < -1.0) & (error < 0.0))
    new_integral = where(wound, integral, clip(integral + (params.regulator_ki_per_pa_s * dt_s) * error, -1.0, 1.0))
    return opening, new_integral


def small_signal_time_constants_s(params: ChamberParams, pressure_gauge_pa: float, x_m: float) -> tuple[float, float]:
    """The regulator's small-signal time constants ``(tau_fill, tau_vent)`` [s] at a held muscle.

    ``tau = 1/(kp*G)`` with the valve's pressure gain ``G`` of the module docstring at the
    gauge pressure ``pressure_gauge_pa`` [Pa] and the contraction ``x_m`` [m] (volume held).

    Parameters
    ----------
    params : ChamberParams
        With ``regulator_kp_per_pa > 0``.
    pressure_gauge_pa : float
        Chamber gauge pressure [Pa], in (0, supply gauge).
    x_m : float
        Contraction [m].

    Returns
    -------
    (float, float)
        The time constants of a small rise and of a small fall [s].
    """
    p = check_range(
        "pressure_gauge_pa", pressure_gauge_pa, 0.0, params.supply_gauge_pa, low_open=True, high_open=True, unit="Pa"
    )
    if params.regulator_kp_per_pa <= 0.0:
        raise ValueError("Parameter `regulator_kp_per_pa`: must be > 0 for a small-signal time constant, got 0")
    p_abs = params.atmosphere_pa + p
    g_fill = pressure_rate_pa_per_s(params, p_abs, 1.0, x_m, 0.0)
    g_vent = -pressure_rate_pa_per_s(params, p_abs, -1.0, x_m, 0.0)
    kp = params.regulator_kp_per_pa
    return 1.0 / (kp * g_fill), 1.0 / (kp * g_vent)


def regulated_step(
    params: ChamberParams, command_gauge_pa, pressure_pa, integral, x_m, xd_m_per_s, dt_s: float
) -> tuple:
    """One physics step of the regulated chamber: PI opening, then an RK4 step of the pressure.

    Returns
    -------
    pressure_pa, integral, opening
        The chamber pressure after the step [Pa absolute], the regulator's integrator, and the
        opening held over the step.
    """
    opening, integral = regulator_opening(params, command_gauge_pa, pressure_pa, integral, dt_s)
    return step_pressure(params, pressure_pa, opening, x_m, xd_m_per_s, dt_s), integral, opening
