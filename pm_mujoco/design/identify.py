"""Identify a muscle's coefficients (eq. 1-5) and Coulomb friction from a rig log.

The model fitted (the seed's eq. 1-5 with the rig's friction, one damping set)::

    M*xdd = F0 + F1*P - (K0 + K1*P)*x - (B0 + B1*P)*xd - Fc*sgn(xd) - M*g

``M`` is known (weigh the load); ``x`` [m] is the contraction, ``P`` [Pa] the gauge pressure,
``Fc`` [N] the Coulomb level. A rig's viscous friction ``c*xd`` cannot be told apart from
``B0*xd``: the fitted ``B0`` includes it, and the muscle file gets ``viscous_ns_per_m = 0``.

A known delay of the logged position behind the pressure (a position sensor read late, as on
``excite --rig``) is taken out first: with ``position_delay_s = D`` the position logged at
``t + D`` is taken as the position at ``t`` (linear interpolation in the log; exact on a
uniform log when ``D`` is a whole number of samples), and the last ``D`` of the log, which
has no position, is dropped. With ``position_delay_s = "auto"`` the delay is estimated
first, on the log's sample grid up to ``max_position_delay_s``, by the training part's
output-error residual (:mod:`pm_mujoco.design.identify_delay`).

Method, in three steps (:func:`identify`):

1. **Checks and equation error.** The log is put on a uniform grid of step ``h`` <= 1 ms
   (linear interpolation; a uniform log at >= 1 kHz is its own grid). A Savitzky-Golay filter
   (cubic, about 21 ms) gives smoothed ``x``, ``xd`` and ``xdd``. On the samples where the mass
   moves (``|xd|`` >= 5 mm/s), linear least squares of ``M*(xdd + g)`` on
   ``[1, P, -x, -P*x, -xd, -P*xd, -sgn(xd)]`` gives a first estimate. Before that, the
   excitation is checked (pressure span, position span, motion, and the conditioning of the
   regressor); a log that cannot identify a coefficient is refused, naming it. Differentiated
   noisy, quantised signals bias this estimate (by 10-30 % on F and K here, more on B).
2. **Output error.** The training part (by default the first 70 % of the log) is cut into
   windows (1 s). Each window is simulated from the smoothed state at its start, with the
   logged pressure as input (held from each sample to the next by default; linearly
   interpolated with ``pressure="linear"``), by fixed-step RK4 on the grid, all windows and
   all finite-difference perturbations at once (numpy). ``scipy.optimize.least_squares``
   (Levenberg-Marquardt) minimises the simulated-minus-logged position over the 7
   parameters, starting from step 1. The Coulomb friction of the simulation opposes the
   other forces plus the force that would stop the mass within 1 ms, clipped at ``Fc``:
   sliding it is ``Fc*sgn(xd)``, and a mass it can hold stops and stays (like MuJoCo's
   friction constraint; the simulation matches the MuJoCo rig to 3 nm over 6 s).
   Pressure noise enters this simulation as an input (errors in variables); at 0.5 kPa it is
   the largest error left (up to 0.3 % on ``F(P)`` and ``K(P)`` and 4 % on ``B(P)`` on the
   muscles of docs/identify.md).
3. **Uncertainty and validation.** The 1-sigma uncertainty is the square root of the
   diagonal of ``s^2 (J^T J)^-1`` at the solution (``J`` the Jacobian of the output-error
   residual, ``s^2`` its mean square per degree of freedom). It treats the residual as white;
   it is not (quantisation, model error), so it is a lower bound. The held-out part (the last
   30 %) is simulated in one piece from the smoothed state at its start, and compared with the
   logged position (RMS in mm).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import Coefficients, curve_force, muscle_curves
from pm_mujoco.core.params import COEFFICIENT_NAMES, GRAVITY_M_PER_S2, MASS_KG, MuscleParams, check_range
from pm_mujoco.design.identify_delay import (
    DEFAULT_MAX_POSITION_DELAY_S,
    MAX_POSITION_DELAY_S,
    check_max_delay,
    search_delay,
)
from pm_mujoco.design.logs import RigLog, check_log

__all__ = [
    "CI95_SIGMAS",
    "MAX_POSITION_DELAY_S",
    "PARAMETER_NAMES",
    "PARAMETER_UNITS",
    "PRESSURE_MODES",
    "IdentifyResult",
    "advance_position",
    "curves_at",
    "identify",
    "simulate_log",
]

#: The fitted parameters, in order: the six coefficients and the Coulomb level [N].
PARAMETER_NAMES = (*COEFFICIENT_NAMES, "coulomb_n")
#: Half-width of a 95 % confidence interval in standard deviations (normal).
CI95_SIGMAS = 1.96
#: How the logged pressure acts between two samples.
PRESSURE_MODES = ("hold", "linear")

_MAX_STEP_S = 1.0e-3  # internal RK4 step at most [s]
_FRICTION_TAU_S = 1.0e-3  # time in which friction stops a mass it can hold [s]
_SAVGOL_S = 0.021  # Savitzky-Golay window [s]
_MOVING_M_PER_S = 5.0e-3  # equation error uses samples with |xd| above this [m/s]
_MIN_PRESSURE_SPAN_PA = 5.0e3
_MIN_POSITION_SPAN_M = 1.0e-3
_MIN_MOVING_FRACTION = 0.05
_MAX_CONDITION = 1.0e6
_MIN_DURATION_S = 2.0
#: Unit of each parameter.
PARAMETER_UNITS = {
    "F0": "N",
    "F1": "N/Pa",
    "K0": "N/m",
    "K1": "N/(m*Pa)",
    "B0": "N*s/m",
    "B1": "N*s/(m*Pa)",
    "coulomb_n": "N",
}


@dataclass(frozen=True)
class IdentifyResult:
    """The outcome of :func:`identify`.

    Attributes
    ----------
    muscle : MuscleParams
        The fitted coefficients (``B0`` includes the rig's viscous friction) and the mass used.
    coulomb_n : float
        The fitted Coulomb level [N].
    std : dict of str to float
        1-sigma uncertainty of each parameter (:data:`PARAMETER_NAMES`), from the Jacobian.
    equation_error : dict of str to float
        The first estimate (step 1).
    pressure_range_pa : (float, float)
        1st and 99th percentile of the logged pressure [Pa].
    curve_std : dict of str to (float, float)
        1-sigma uncertainty of ``F(P)`` [N], ``K(P)`` [N/m], ``B(P)`` [N*s/m] at both ends of
        the pressure range.
    train_rms_mm, validation_rms_mm : float
        RMS of simulated minus logged position on the training windows and on the held-out
        part [mm].
    split_time_s : float
        Where the held-out part starts [s].
    validation_t_s, validation_x_log_m, validation_x_sim_m : ndarray
        The held-out samples: time [s], logged and simulated position [m].
    log_t_s, log_x_m, log_p_pa : ndarray
        The whole log (for the figure).
    rate_hz : float
        Mean sampling rate of the log [Hz].
    step_s : float
        RK4 step of the simulations [s].
    windows : int
        Number of training windows.
    pressure_mode : str
        ``"hold"`` or ``"linear"``.
    position_delay_s : float
        The position delay taken out before the fit [s] (0: none).
    position_delay_estimated : bool
        The delay was estimated (``position_delay_s="auto"``).
    delay_scan : DelayScan or None
        How it was estimated (:class:`pm_mujoco.design.identify_delay.DelayScan`); None if given.
    iterations : int
        Function evaluations of the output-error fit.
    runtime_s : float
        Wall time of :func:`identify` [s].
    """

    muscle: MuscleParams
    coulomb_n: float
    std: dict
    equation_error: dict
    pressure_range_pa: tuple[float, float]
    curve_std: dict
    train_rms_mm: float
    validation_rms_mm: float
    split_time_s: float
    validation_t_s: np.ndarray = field(repr=False)
    validation_x_log_m: np.ndarray = field(repr=False)
    validation_x_sim_m: np.ndarray = field(repr=False)
    log_t_s: np.ndarray = field(repr=False)
    log_x_m: np.ndarray = field(repr=False)
    log_p_pa: np.ndarray = field(repr=False)
    rate_hz: float = math.nan
    step_s: float = math.nan
    windows: int = 0
    pressure_mode: str = "hold"
    position_delay_s: float = 0.0
    position_delay_estimated: bool = False
    delay_scan: object = field(default=None, repr=False)
    iterations: int = 0
    runtime_s: float = math.nan

    def parameters(self) -> dict[str, float]:
        """The fitted parameters by name (:data:`PARAMETER_NAMES`)."""
        return {**self.muscle.coefficients(), "coulomb_n": self.coulomb_n}

    def ci95_relative(self) -> dict[str, float]:
        """Each coefficient's 95 % confidence half-width over its magnitude, ``1.96 * std / |value|``.

        What ``muscle.json`` stores as ``ci95_relative`` (:mod:`pm_mujoco.core.muscle_files`).
        ``std`` is a lower bound (module docstring, step 3), so this is too; ``pm-mujoco tune``
        widens it. A coefficient fitted as exactly 0 or with an undefined ``std`` gets ``inf``.
        """
        out = {}
        for name, value in self.muscle.coefficients().items():
            std = self.std[name]
            out[name] = CI95_SIGMAS * std / abs(value) if value != 0.0 and math.isfinite(std) else math.inf
        return out

    def curves(self) -> dict[str, tuple[float, float]]:
        """``F(P)`` [N], ``K(P)`` [N/m] and ``B(P)`` [N*s/m] at both ends of the pressure range."""
        return curves_at(self.parameters(), self.pressure_range_pa)


def curves_at(params: dict, pressures_pa) -> dict[str, tuple[float, ...]]:
    """``F(P) = F0 + F1*P``, ``K(P)``, ``B(P)`` of a parameter dict at the given pressures."""
    coefficients = Coefficients(*(params[name] for name in COEFFICIENT_NAMES))
    at = [muscle_curves(coefficients, p) for p in pressures_pa]
    return {name: tuple(float(c[i]) for c in at) for i, name in enumerate(("F", "K", "B"))}


def advance_position(log: RigLog, delay_s: float) -> RigLog:
    """``log`` with its position moved ``delay_s`` [s] earlier: the reading logged at ``t + delay_s`` at ``t``.

    Linear interpolation between the logged positions; the samples after
    ``t_end - delay_s`` (whose position was never logged) are dropped. ``delay_s = 0``
    returns ``log``.

    Raises
    ------
    ValueError
        ``delay_s`` outside [0, 1] s.
    """
    delay = check_range("position_delay_s", delay_s, 0.0, MAX_POSITION_DELAY_S, unit="s")
    if delay == 0.0:
        return log
    t = log.t_s
    keep = t + delay <= t[-1] + 1e-9 * delay
    t_keep = t[keep]
    x = np.interp(np.minimum(t_keep + delay, t[-1]), t, log.x_m)
    return RigLog(t_keep.copy(), x, log.p_pa[keep].copy())


# -- the grid --------------------------------------------------------------------------------
def _grid_step(t: np.ndarray) -> float:
    dt = float(np.median(np.diff(t)))
    return dt / math.ceil(dt / _MAX_STEP_S - 1e-9) if dt > _MAX_STEP_S else dt


def _pressure_at(log: RigLog, t: np.ndarray, mode: str, tol_s: float) -> np.ndarray:
    """The logged pressure at times ``t``: held from each sample (``"hold"``) or interpolated.

    With ``"hold"`` a time within ``tol_s`` before a sample counts as that sample's.
    """
    if mode == "linear":
        return np.interp(t, log.t_s, log.p_pa)
    i = np.searchsorted(log.t_s, t + tol_s, side="right") - 1
    return log.p_pa[np.clip(i, 0, log.t_s.size - 1)]


@dataclass
class _Grid:
    """The uniform grid ``t0 + h*i`` of a log and its smoothed signals."""

    t: np.ndarray
    h: float
    x: np.ndarray  # smoothed position [m]
    v: np.ndarray  # smoothed velocity [m/s]
    a: np.ndarray  # smoothed acceleration [m/s^2]
    p: np.ndarray  # smoothed pressure [Pa]


def _make_grid(log: RigLog) -> _Grid:
    h = _grid_step(log.t_s)
    n = math.ceil((log.t_s[-1] - log.t_s[0]) / h - 1e-9) + 1  # the last node at or after the last sample
    t = log.t_s[0] + h * np.arange(n)
    x = np.interp(t, log.t_s, log.x_m)
    p = np.interp(t, log.t_s, log.p_pa)
    win = max(5, round(_SAVGOL_S / h) | 1)
    xs = savgol_filter(x, win, 3)
    v = savgol_filter(x, win, 3, deriv=1, delta=h)
    a = savgol_filter(x, win, 3, deriv=2, delta=h)
    ps = savgol_filter(p, win, 3)
    return _Grid(t, h, xs, v, a, ps)


# -- step 1: excitation checks and equation error --------------------------------------------
_REGRESSOR_NAMES = PARAMETER_NAMES


def _regressor(x, v, p) -> np.ndarray:
    return np.column_stack([np.ones_like(x), p, -x, -p * x, -v, -p * v, -np.sign(v)])


def _check_excitation(log: RigLog, grid: _Grid) -> np.ndarray:
    """Refuse a log that cannot identify every parameter; return the moving samples' mask."""
    p1, p99 = np.percentile(log.p_pa, [1, 99])
    if p99 - p1 < _MIN_PRESSURE_SPAN_PA:
        raise ValueError(
            f"too little excitation: the pressure spans only {(p99 - p1) / 1e3:.3g} kPa (1st to 99th percentile); "
            f"F1, K1 and B1 are not identifiable (they multiply the pressure; need a span >= "
            f"{_MIN_PRESSURE_SPAN_PA / 1e3:g} kPa)"
        )
    x1, x99 = np.percentile(log.x_m, [1, 99])
    if x99 - x1 < _MIN_POSITION_SPAN_M:
        raise ValueError(
            f"too little excitation: the position spans only {(x99 - x1) * 1e3:.3g} mm (1st to 99th percentile); "
            f"K0 and K1 are not identifiable (they multiply the position; need a span >= "
            f"{_MIN_POSITION_SPAN_M * 1e3:g} mm)"
        )
    moving = np.abs(grid.v) >= _MOVING_M_PER_S
    if moving.mean() < _MIN_MOVING_FRACTION or not (np.any(grid.v[moving] > 0) and np.any(grid.v[moving] < 0)):
        raise ValueError(
            f"too little excitation: the mass moves (|velocity| >= {_MOVING_M_PER_S * 1e3:g} mm/s) in both "
            f"directions during only {100 * moving.mean():.3g} % of the log "
            f"(need >= {100 * _MIN_MOVING_FRACTION:g} %); "
            "B0, B1 and coulomb_n are not identifiable"
        )
    A = _regressor(grid.x[moving], grid.v[moving], grid.p[moving])
    scale = np.sqrt(np.mean(A * A, axis=0))
    _, s, vt = np.linalg.svd(A / scale, full_matrices=False)
    cond = s[0] / s[-1] if s[-1] > 0 else math.inf
    if not cond < _MAX_CONDITION:
        weak = vt[-1] / np.max(np.abs(vt[-1]))
        names = [n for n, w in zip(_REGRESSOR_NAMES, weak, strict=True) if abs(w) > 0.3]
        raise ValueError(
            f"too little excitation: the regressor is ill-conditioned (condition number {cond:.3g} > "
            f"{_MAX_CONDITION:g}); not identifiable: {', '.join(names)}"
        )
    return moving


def _equation_error(grid: _Grid, moving: np.ndarray, mass_kg: float, gravity: float) -> np.ndarray:
    A = _regressor(grid.x[moving], grid.v[moving], grid.p[moving])
    y = mass_kg * (grid.a[moving] + gravity)
    scale = np.sqrt(np.mean(A * A, axis=0))
    theta, *_ = np.linalg.lstsq(A / scale, y, rcond=None)
    return theta / scale


# -- the simulator -------------------------------------------------------------------------
def _stage_pressures(log: RigLog, t_start: np.ndarray, h: float, nsteps: int, mode: str) -> np.ndarray:
    """Pressures at the RK4 stages, ``(n_windows, nsteps, 3)``: at ``t``, ``t + h/2``, ``t + h``.

    With ``"hold"`` the last stage takes the left limit at ``t + h`` (the value held over the
    step, not the next sample's).
    """
    end = 1.0 - 1e-3 if mode == "hold" else 1.0
    offsets = np.array([0.0, 0.5, end])
    t = t_start[:, None, None] + h * (np.arange(nsteps)[None, :, None] + offsets[None, None, :])
    return _pressure_at(log, t, mode, tol_s=1e-6 * h)


def _simulate(theta: np.ndarray, x0, v0, pstages: np.ndarray, h: float, mass_kg: float, gravity: float):
    """RK4 of eq. 1-5 with smoothed Coulomb friction.

    ``theta`` is ``(n_sets, 7)``; ``x0``, ``v0`` are ``(n_windows,)`` or ``(n_sets, n_windows)``; ``pstages``
    ``(n_windows, nsteps, 3)``. Returns ``x``, ``v`` of shape ``(n_sets, n_windows, nsteps + 1)``.
    """
    th = np.asarray(theta, dtype=float)
    coefficients = Coefficients(*(th[:, i : i + 1] for i in range(6)))
    fc = th[:, 6:7]
    inv_m = 1.0 / mass_kg
    w = mass_kg * gravity
    fc = np.abs(fc)
    nsets, nwin = th.shape[0], pstages.shape[0]
    nsteps = pstages.shape[1]
    xs = np.empty((nsets, nwin, nsteps + 1))
    vs = np.empty((nsets, nwin, nsteps + 1))
    x = np.broadcast_to(x0, (nsets, nwin)).copy()
    v = np.broadcast_to(v0, (nsets, nwin)).copy()
    xs[:, :, 0] = x
    vs[:, :, 0] = v
    m_tau = mass_kg / _FRICTION_TAU_S
    clip = np.clip
    half = 0.5 * h
    sixth = h / 6.0
    for i in range(nsteps):
        pa, pb, pc = pstages[:, i, 0], pstages[:, i, 1], pstages[:, i, 2]
        ca, cb, cc = muscle_curves(coefficients, pa), muscle_curves(coefficients, pb), muscle_curves(coefficients, pc)
        # force without friction; friction opposes it plus what stops the mass within tau, up to Fc
        q = curve_force(ca, x, v) - w
        a1 = (q - clip(q + m_tau * v, -fc, fc)) * inv_m
        x2, v2 = x + half * v, v + half * a1
        q = curve_force(cb, x2, v2) - w
        a2 = (q - clip(q + m_tau * v2, -fc, fc)) * inv_m
        x3, v3 = x + half * v2, v + half * a2
        q = curve_force(cb, x3, v3) - w
        a3 = (q - clip(q + m_tau * v3, -fc, fc)) * inv_m
        x4, v4 = x + h * v3, v + h * a3
        q = curve_force(cc, x4, v4) - w
        a4 = (q - clip(q + m_tau * v4, -fc, fc)) * inv_m
        x = x + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        xs[:, :, i + 1] = x
        vs[:, :, i + 1] = v
    return xs, vs


class _Windows:
    """Windows of the grid and the log samples in each, for the output-error residual."""

    def __init__(self, log: RigLog, grid: _Grid, starts: np.ndarray, nsteps: int, mode: str, mass, gravity):
        self.h = grid.h
        self.nsteps = nsteps
        self.mass, self.gravity = mass, gravity
        self.t_start = grid.t[starts]
        self.x0 = grid.x[starts]
        self.v0 = grid.v[starts]
        self.pstages = _stage_pressures(log, self.t_start, grid.h, nsteps, mode)
        t_end = self.t_start + grid.h * nsteps
        # the log samples inside each window, its ends included: (window, step, fraction)
        win, idx = [], []
        for w, (a, b) in enumerate(zip(self.t_start, t_end, strict=True)):
            lo, hi = np.searchsorted(log.t_s, [a - 1e-9 * self.h, b + 1e-9 * self.h])
            win.append(np.full(hi - lo, w))
            idx.append(np.arange(lo, hi))
        self.win = np.concatenate(win)
        self.idx = np.concatenate(idx)
        s = (log.t_s[self.idx] - self.t_start[self.win]) / grid.h
        self.step = np.clip(np.floor(s + 1e-9).astype(int), 0, nsteps - 1)
        tau = np.clip(s - self.step, 0.0, 1.0)
        self.tau = tau
        self.x_log = log.x_m[self.idx]
        # cubic Hermite basis
        self.h00 = 2 * tau**3 - 3 * tau**2 + 1
        self.h10 = (tau**3 - 2 * tau**2 + tau) * grid.h
        self.h01 = -2 * tau**3 + 3 * tau**2
        self.h11 = (tau**3 - tau**2) * grid.h

    def positions(self, theta: np.ndarray, x0=None, v0=None) -> np.ndarray:
        """Simulated position at the window samples, ``(n_sets, n_samples)`` [m].

        ``x0``, ``v0``: the windows' initial states (default: the smoothed log's).
        """
        x0 = self.x0 if x0 is None else x0
        v0 = self.v0 if v0 is None else v0
        xs, vs = _simulate(theta, x0, v0, self.pstages, self.h, self.mass, self.gravity)
        w, j = self.win, self.step
        return self.h00 * xs[:, w, j] + self.h10 * vs[:, w, j] + self.h01 * xs[:, w, j + 1] + self.h11 * vs[:, w, j + 1]


# -- the fit --------------------------------------------------------------------------------
def identify(
    log: RigLog,
    *,
    mass_kg: float = MASS_KG,
    gravity_m_per_s2: float = GRAVITY_M_PER_S2,
    pressure: str = "hold",
    train_fraction: float = 0.7,
    window_s: float = 1.0,
    position_delay_s: float | str = 0.0,
    max_position_delay_s: float | None = None,
) -> IdentifyResult:
    """Fit the six coefficients and the Coulomb level to a rig log (see the module docstring).

    Parameters
    ----------
    log : RigLog
        The log (from :func:`pm_mujoco.design.logs.read_log`), >= 100 Hz, uniform or not.
    mass_kg : float
        The moving mass [kg], in (0, 100]; it is not identifiable together with ``F0`` and
        must be known.
    gravity_m_per_s2 : float
        Gravitational acceleration [m/s^2].
    pressure : {"hold", "linear"}
        How the logged pressure acts between samples: held from each sample to the next
        (``"hold"``: a logged valve command or the simulator's applied pressure) or linearly
        interpolated (``"linear"``: a sampled chamber pressure that varies continuously).
    train_fraction : float
        Share of the log (by time, from the start) used for the fit, in [0.3, 0.95]; the
        rest is held out for validation.
    window_s : float
        Length of the output-error windows [s], in [0.1, 10].
    position_delay_s : float or "auto"
        Known delay of the logged position behind the logged pressure [s], in [0, 1]; it is
        taken out before the fit (:func:`advance_position`), and the result's log, split and
        validation are those of the shifted log. ``"auto"``: estimate it on the log's sample
        grid in ``[0, max_position_delay_s]`` (:mod:`pm_mujoco.design.identify_delay`; a few full
        fits), then fit with it; the result is that of the chosen known delay, with
        ``position_delay_estimated`` and ``delay_scan`` set.
    max_position_delay_s : float, optional
        Upper bound of the ``"auto"`` search [s], in (0, 1] and at least one sample period
        (default 0.03 s); only with ``position_delay_s="auto"``.

    Raises
    ------
    ValueError
        A bad argument, a log too short (< 2 s, or a training part < 2 windows), or too little
        excitation (the message names the coefficients that cannot be identified).
    """
    t_wall = time.perf_counter()
    mass = check_range("mass_kg", mass_kg, 0.0, 100.0, low_open=True, unit="kg")
    gravity = check_range("gravity_m_per_s2", gravity_m_per_s2, 0.0, 100.0, unit="m/s^2")
    if pressure not in PRESSURE_MODES:
        raise ParameterError("pressure", f"must be one of {', '.join(PRESSURE_MODES)}, got {pressure!r}")
    frac = check_range("train_fraction", train_fraction, 0.3, 0.95)
    window = check_range("window_s", window_s, 0.1, 10.0, unit="s")
    if not isinstance(log, RigLog):
        raise ParameterError("log", f"must be a RigLog, got {type(log).__name__}")
    if isinstance(position_delay_s, str):
        if position_delay_s != "auto":
            raise ParameterError(
                "position_delay_s",
                f"must be a delay in [0, {MAX_POSITION_DELAY_S:g}] s or 'auto', got {position_delay_s!r}",
            )
        return _identify_auto(log, max_position_delay_s, mass, gravity, pressure, frac, window, t_wall)
    if max_position_delay_s is not None:
        raise ParameterError(
            "max_position_delay_s",
            "only with position_delay_s='auto', "
            f"got {max_position_delay_s!r} with position_delay_s={position_delay_s!r}",
        )
    delay = check_range("position_delay_s", position_delay_s, 0.0, MAX_POSITION_DELAY_S, unit="s")
    log = advance_position(check_log(log), delay)
    if log.duration_s < _MIN_DURATION_S:
        raise ValueError(f"log: too short: {log.duration_s:.3g} s, need at least {_MIN_DURATION_S:g} s")

    grid = _make_grid(log)
    moving = _check_excitation(log, grid)
    theta_ee = _equation_error(grid, moving, mass, gravity)

    # training windows on the grid
    t_split = log.t_s[0] + frac * log.duration_s
    nsteps = max(1, round(window / grid.h))
    n_train_steps = int(np.searchsorted(grid.t, t_split)) - 1
    nwin = n_train_steps // nsteps
    if nwin < 2:
        raise ValueError(
            f"log: too short: the training part ({frac:.0%} of {log.duration_s:.3g} s) holds fewer than two "
            f"{window:g} s windows"
        )
    starts = np.arange(nwin) * nsteps
    windows = _Windows(log, grid, starts, nsteps, pressure, mass, gravity)

    # the 7 unknowns, scaled to about 1 (the windows start from the smoothed log's state)
    typical = np.array([103.0, 7.2e-4, 1.5e4, 5.7e-2, 52.0, 1.2e-4, 2.0])
    scale = np.maximum(np.abs(theta_ee), 0.1 * typical)
    theta0 = theta_ee.copy()
    theta0[6] = max(theta0[6], 0.0)

    cache: dict = {}

    def residual(u):
        key = u.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = windows.positions((u * scale)[None, :])[0] - windows.x_log
        return cache[key]

    def jacobian(u):  # forward differences, all 7 perturbations in one vectorised simulation
        d = 1e-6 * np.maximum(np.abs(u), 1.0)
        x = windows.positions(np.vstack([u, u + np.diag(d)]) * scale)
        return ((x[1:] - x[0]) / d[:, None]).T

    fit = least_squares(residual, theta0 / scale, jac=jacobian, method="lm", xtol=1e-8, ftol=1e-8, max_nfev=200)
    theta = fit.x * scale
    res = fit.fun
    jac = fit.jac / scale[None, :]
    dof = max(1, res.size - theta.size)
    s2 = float(res @ res) / dof
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov = np.full((7, 7), math.nan)
    std = {n: float(math.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(PARAMETER_NAMES)}

    p_range = tuple(float(v) for v in np.percentile(log.p_pa, [1, 99]))
    curve_std = {}
    for k, name in enumerate(("F", "K", "B")):
        i, j = 2 * k, 2 * k + 1
        curve_std[name] = tuple(
            float(math.sqrt(max(cov[i, i] + 2 * p * cov[i, j] + p * p * cov[j, j], 0.0))) for p in p_range
        )

    # validation: the held-out part in one piece
    k0 = int(np.searchsorted(grid.t, t_split))
    n_val = grid.t.size - 1 - k0
    val = _Windows(log, grid, np.array([k0]), n_val, pressure, mass, gravity)
    x_val = val.positions(theta[None, :])[0]
    val_rms_mm = float(np.sqrt(np.mean((x_val - val.x_log) ** 2)) * 1e3)

    try:
        muscle = MuscleParams(**dict(zip(COEFFICIENT_NAMES, (float(v) for v in theta[:6]), strict=True)), mass_kg=mass)
    except ValueError as exc:
        raise ValueError(f"the fit gave an invalid muscle ({exc}); the log does not fit eq. 1-5") from None
    return IdentifyResult(
        muscle=muscle,
        coulomb_n=float(theta[6]),
        std=std,
        equation_error=dict(zip(PARAMETER_NAMES, (float(v) for v in theta_ee), strict=True)),
        pressure_range_pa=p_range,
        curve_std=curve_std,
        train_rms_mm=float(np.sqrt(np.mean(res**2)) * 1e3),
        validation_rms_mm=val_rms_mm,
        split_time_s=float(t_split),
        validation_t_s=log.t_s[val.idx],
        validation_x_log_m=val.x_log,
        validation_x_sim_m=x_val,
        log_t_s=log.t_s,
        log_x_m=log.x_m,
        log_p_pa=log.p_pa,
        rate_hz=log.rate_hz,
        step_s=grid.h,
        windows=nwin,
        pressure_mode=pressure,
        position_delay_s=delay,
        iterations=int(fit.nfev),
        runtime_s=time.perf_counter() - t_wall,
    )


def _equation_error_rms(log: RigLog, delay_s: float, mass_kg: float, gravity: float, train_fraction: float) -> float:
    """Equation-error residual RMS [N] on the training part of ``log`` shifted by ``delay_s`` [s].

    ``inf`` when fewer than 10 training samples move (the delay search's stage 1,
    :mod:`pm_mujoco.design.identify_delay`).
    """
    shifted = advance_position(log, delay_s)
    grid = _make_grid(shifted)
    t_split = shifted.t_s[0] + train_fraction * shifted.duration_s
    use = (np.abs(grid.v) >= _MOVING_M_PER_S) & (grid.t < t_split)
    if use.sum() < 10:
        return math.inf
    A = _regressor(grid.x[use], grid.v[use], grid.p[use])
    y = mass_kg * (grid.a[use] + gravity)
    scale = np.sqrt(np.mean(A * A, axis=0))
    scale[scale == 0] = 1.0
    theta, *_ = np.linalg.lstsq(A / scale, y, rcond=None)
    r = y - (A / scale) @ theta
    return float(np.sqrt(np.mean(r * r)))


def _identify_auto(log, max_delay_s, mass, gravity, pressure, frac, window, t_wall) -> IdentifyResult:
    bound = check_max_delay(DEFAULT_MAX_POSITION_DELAY_S if max_delay_s is None else max_delay_s)
    log = check_log(log)
    if log.duration_s < _MIN_DURATION_S:
        raise ValueError(f"log: too short: {log.duration_s:.3g} s, need at least {_MIN_DURATION_S:g} s")

    def fit_at(delay_s: float) -> IdentifyResult:
        return identify(
            log,
            mass_kg=mass,
            gravity_m_per_s2=gravity,
            pressure=pressure,
            train_fraction=frac,
            window_s=window,
            position_delay_s=delay_s,
        )

    def equation_error_at(delay_s: float) -> float:
        return _equation_error_rms(log, delay_s, mass, gravity, frac)

    result, scan = search_delay(log, bound, fit_at, equation_error_at)
    return replace(result, position_delay_estimated=True, delay_scan=scan, runtime_s=time.perf_counter() - t_wall)


def simulate_log(
    params: dict, log: RigLog, *, mass_kg: float = MASS_KG, pressure: str = "hold", x0_m=None, v0_m_per_s=0.0
) -> np.ndarray:
    """Simulate ``params`` (:data:`PARAMETER_NAMES`) driven by ``log``'s pressure; position [m] at its samples.

    Starts from ``x0_m``, ``v0_m_per_s`` (default: the smoothed log's state at its start).
    """
    grid = _make_grid(log)
    theta = np.array([params[n] for n in PARAMETER_NAMES], dtype=float)
    w = _Windows(log, grid, np.array([0]), grid.t.size - 1, pressure, mass_kg, GRAVITY_M_PER_S2)
    if x0_m is not None:
        w.x0 = np.array([float(x0_m)])
        w.v0 = np.array([float(v0_m_per_s)])
    return w.positions(theta[None, :])[0]
