"""The run metrics: the single definition used by all code and docs.

Inputs are arrays sampled on the control grid: times ``t`` [s] (strictly increasing),
position ``x`` [m], reference ``xr`` [m] and applied gauge pressure ``P`` [Pa]. The error
is ``e = x - xr`` (positive = above the reference). ``W`` is the evaluation window, the
samples with ``t >= t_start_s`` (default 1 s, docs/design.md, "Scenarios and metrics"); it must hold at
least 2 samples.

Definitions
-----------
``rms_mm``
    ``1000 * sqrt(mean(e[W]**2))``.
``max_abs_mm``
    ``1000 * max(|e[W]|)``.
``final_error_mm``
    ``1000 * e[-1]``, signed, at the last sample.
``overshoot_percent``
    Step runs only (else NaN). With ``step = (t_step, x0, x1)`` and ``S`` the samples
    with ``t >= t_step`` (independent of ``t_start_s``):
    ``max(0, 100 * max over S of (x - x1) * sign(x1 - x0) / |x1 - x0|)``.
``settling_time_s``
    Step runs only (else NaN); 2 % band. Let ``i`` be the last sample in ``S`` with
    ``|x - x1| > 0.02 * |x1 - x0|``. Then ``t[i+1] - t_step`` (the time of that sample
    plus one sample interval, minus ``t_step``); 0 if no sample of ``S`` is outside the
    band; ``inf`` if the last sample is still outside.
``pressure_min_kpa``, ``pressure_max_kpa``
    ``min(P[W]) / 1000``, ``max(P[W]) / 1000``.
``pressure_rate_rms_kpa_per_s``
    RMS over consecutive pairs of samples both in ``W`` of the finite difference
    ``(P[k+1] - P[k]) / (t[k+1] - t[k]) / 1000``.
``t_start_s``
    The window start used [s].

The start transient (:func:`transient_metrics`, over the first ``window_s`` = 1 s, the
samples with ``t < window_s``, which the window ``W`` above leaves out):

``overshoot_percent``
    How far the mass passes the reference in the direction of the start's jump, relative
    to the jump: with ``J = xr[0] - x[0]``,
    ``max(0, 100 * max over t < window_s of (x - xr) * sign(J) / |J|)``; NaN if
    ``|J| < 1 um``. For a step at ``t = 0`` this is the step overshoot; for the sine (whose
    reference starts at 15 mm) it is relative to the 15 mm jump at the start.
``pressure_peak_kpa``, ``pressure_low_kpa``
    ``max(P)``, ``min(P)`` over ``t < window_s`` [kPa].
``time_at_limit_s``
    Time the applied pressure spends at a supply limit (within 1 Pa) over ``t < window_s``:
    the number of such samples times the sample interval [s].
``bang_bang``
    Whether both supply limits are reached in that time.

:meth:`TrackingMetrics.to_dict` gives a JSON-safe dict: NaN and +-inf become ``None``
(so "not a step" and "never settled" both read ``None`` there; use the dataclass to
tell them apart).

Over many runs (a sweep), :func:`run_percentile` is the percentile of a metric: the
smallest run value ``v`` such that at least ``q`` % of the runs are ``<= v``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import check_finite
from pm_mujoco.core.references import Reference, Step

__all__ = [
    "SETTLING_BAND",
    "TRANSIENT_WINDOW_S",
    "TrackingMetrics",
    "TransientMetrics",
    "run_percentile",
    "step_spec",
    "tracking_metrics",
    "transient_metrics",
]

#: Settling band, as a fraction of the step size.
SETTLING_BAND = 0.02
#: The start transient's window [s]: the first second, which the tracking window leaves out.
TRANSIENT_WINDOW_S = 1.0
#: Distance from a supply limit that counts as at it [Pa].
LIMIT_TOLERANCE_PA = 1.0


@dataclass(frozen=True)
class TrackingMetrics:
    """Metrics of one run; see the module docstring for the exact definitions.

    Attributes
    ----------
    rms_mm, max_abs_mm, final_error_mm : float
        RMS, max absolute and final signed error ``x - xr`` [mm].
    overshoot_percent : float
        Step overshoot [%] (>= 0), NaN when not a step.
    settling_time_s : float
        2 % settling time after the step [s]; NaN when not a step, inf if it never settles.
    pressure_min_kpa, pressure_max_kpa : float
        Pressure range over the window [kPa].
    pressure_rate_rms_kpa_per_s : float
        RMS of the pressure rate over the window [kPa/s].
    t_start_s : float
        Start of the evaluation window [s].
    """

    rms_mm: float
    max_abs_mm: float
    final_error_mm: float
    overshoot_percent: float
    settling_time_s: float
    pressure_min_kpa: float
    pressure_max_kpa: float
    pressure_rate_rms_kpa_per_s: float
    t_start_s: float

    def to_dict(self) -> dict[str, float | None]:
        """Plain ``{field: float}`` dict, JSON-safe: NaN and +-inf are replaced by ``None``."""
        return {
            f.name: (v if math.isfinite(v) else None)
            for f in dataclasses.fields(self)
            for v in (float(getattr(self, f.name)),)
        }


def _as_1d(name: str, values) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, "must be a 1-D array of real numbers") from None
    if arr.ndim != 1:
        raise ParameterError(name, f"must be 1-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ParameterError(name, f"must be finite, got {arr[bad]!r} at index {bad}")
    return arr


def _check_step(step) -> tuple[float, float, float]:
    try:
        t_step, x0, x1 = step
    except (TypeError, ValueError):
        raise ParameterError("step", f"must be a (t_step_s, initial_m, final_m) tuple, got {step!r}") from None
    t_step = check_finite("step[0] (t_step_s)", t_step)
    x0 = check_finite("step[1] (initial_m)", x0)
    x1 = check_finite("step[2] (final_m)", x1)
    if x1 == x0:
        raise ParameterError("step", f"final_m must differ from initial_m, both are {x0!r}")
    return t_step, x0, x1


def _step_response(t: np.ndarray, x: np.ndarray, step) -> tuple[float, float]:
    """Overshoot [%] and 2 % settling time [s] of ``x`` for ``step = (t_step, x0, x1)``.

    Arrays are assumed validated (see :func:`tracking_metrics`, which is the public entry).
    """
    t_step, x0, x1 = _check_step(step)
    after = t >= t_step
    if not np.any(after):
        raise ParameterError("step", f"no sample at or after t_step_s={t_step!r} (last t={t[-1]!r})")
    idx = np.flatnonzero(after)
    xs = x[idx]
    size = abs(x1 - x0)
    sign = 1.0 if x1 > x0 else -1.0
    overshoot = max(0.0, 100.0 * float(np.max((xs - x1) * sign)) / size)
    outside = np.flatnonzero(np.abs(xs - x1) > SETTLING_BAND * size)
    if outside.size == 0:
        settling = 0.0
    else:
        last = int(idx[outside[-1]])
        settling = math.inf if last == t.size - 1 else float(t[last + 1] - t_step)
    return overshoot, settling


def tracking_metrics(
    t_s,
    x_m,
    xr_m,
    pressure_pa,
    *,
    t_start_s: float = 1.0,
    step: tuple[float, float, float] | None = None,
) -> TrackingMetrics:
    """Compute :class:`TrackingMetrics` of one run (definitions in the module docstring).

    Parameters
    ----------
    t_s : array_like
        Sample times [s], 1-D, finite, strictly increasing.
    x_m, xr_m : array_like
        Position and reference [m], same length as ``t_s``, finite.
    pressure_pa : array_like
        Applied gauge pressure [Pa], same length, finite.
    t_start_s : float
        Start of the evaluation window [s]; at least 2 samples must have ``t >= t_start_s``.
    step : tuple of float, optional
        ``(t_step_s, initial_m, final_m)`` for a step run (see :func:`step_spec`);
        ``final_m != initial_m`` and at least one sample at ``t >= t_step_s``.

    Raises
    ------
    ValueError
        Naming the offending parameter: unequal lengths, non-finite values, times not
        strictly increasing, fewer than 2 samples in the window, or a bad ``step``.
    """
    t = _as_1d("t_s", t_s)
    x = _as_1d("x_m", x_m)
    xr = _as_1d("xr_m", xr_m)
    p = _as_1d("pressure_pa", pressure_pa)
    for name, arr in (("x_m", x), ("xr_m", xr), ("pressure_pa", p)):
        if arr.size != t.size:
            raise ParameterError(name, f"length {arr.size} differs from len(t_s) = {t.size}")
    if t.size >= 2 and not np.all(np.diff(t) > 0.0):
        bad = int(np.flatnonzero(np.diff(t) <= 0.0)[0])
        raise ParameterError(
            "t_s", f"must be strictly increasing, got t[{bad}]={t[bad]!r} >= t[{bad + 1}]={t[bad + 1]!r}"
        )
    t_start = check_finite("t_start_s", t_start_s)
    window = t >= t_start
    n_window = int(np.count_nonzero(window))
    if n_window < 2:
        raise ParameterError("t_start_s", f"at least 2 samples must have t >= {t_start!r} s, got {n_window}")

    e = (x - xr)[window]
    tw, pw = t[window], p[window]
    rate = np.diff(pw) / np.diff(tw)
    if step is None:
        overshoot, settling = math.nan, math.nan
    else:
        overshoot, settling = _step_response(t, x, step)
    return TrackingMetrics(
        rms_mm=1e3 * float(np.sqrt(np.mean(e * e))),
        max_abs_mm=1e3 * float(np.max(np.abs(e))),
        final_error_mm=1e3 * float(x[-1] - xr[-1]),
        overshoot_percent=float(overshoot),
        settling_time_s=float(settling),
        pressure_min_kpa=float(np.min(pw)) / 1e3,
        pressure_max_kpa=float(np.max(pw)) / 1e3,
        pressure_rate_rms_kpa_per_s=float(np.sqrt(np.mean(rate * rate))) / 1e3,
        t_start_s=t_start,
    )


def step_spec(reference: Reference) -> tuple[float, float, float] | None:
    """``(t_step_s, initial_m, final_m)`` for a :class:`~pm_mujoco.core.references.Step`, else ``None``.

    A zero-amplitude ``Step`` (a constant hold) also gives ``None``: there is no step to
    measure overshoot or settling against.
    """
    if isinstance(reference, Step) and reference.amplitude_m != 0.0:
        return reference.t_step_s, reference.initial_m, reference.final_m
    return None


@dataclass(frozen=True)
class TransientMetrics:
    """The start transient of one run; see the module docstring for the definitions.

    Attributes
    ----------
    overshoot_percent : float
        Overshoot past the reference relative to the start's jump [%] (NaN without a jump).
    pressure_peak_kpa, pressure_low_kpa : float
        Highest and lowest applied pressure [kPa].
    time_at_limit_s : float
        Time at a supply limit [s].
    bang_bang : bool
        Both supply limits reached.
    window_s : float
        The transient window [s].
    """

    overshoot_percent: float
    pressure_peak_kpa: float
    pressure_low_kpa: float
    time_at_limit_s: float
    bang_bang: bool
    window_s: float

    def to_dict(self) -> dict[str, float | bool | None]:
        """JSON-safe dict (NaN becomes ``None``)."""
        out: dict[str, float | bool | None] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v if isinstance(v, bool) else (float(v) if math.isfinite(v) else None)
        return out


def transient_metrics(
    t_s,
    x_m,
    xr_m,
    pressure_pa,
    *,
    supply_pa: tuple[float, float],
    window_s: float = TRANSIENT_WINDOW_S,
) -> TransientMetrics:
    """Metrics of the start transient (module docstring) over ``t < window_s``.

    Parameters
    ----------
    t_s, x_m, xr_m, pressure_pa : array_like
        The run's samples [s, m, m, Pa].
    supply_pa : (float, float)
        The plant's supply limits [Pa].
    window_s : float
        The transient window [s], > 0.
    """
    t = _as_1d("t_s", t_s)
    x, xr, p = (_as_1d(name, v) for name, v in (("x_m", x_m), ("xr_m", xr_m), ("pressure_pa", pressure_pa)))
    if not (len(x) == len(xr) == len(p) == len(t)):
        raise ParameterError("x_m", "t_s, x_m, xr_m and pressure_pa must have the same length")
    window = float(check_finite("window_s", window_s))
    if not window > 0.0:
        raise ParameterError("window_s", f"must be > 0 s, got {window_s!r}")
    low, high = (float(check_finite("supply_pa", v)) for v in supply_pa)
    w = t < window
    if w.sum() < 2:
        raise ParameterError("t_s", f"at least 2 samples must have t < {window!r} s, got {int(w.sum())}")
    jump = xr[0] - x[0]
    if abs(jump) < 1e-6:
        overshoot = math.nan
    else:
        overshoot = max(0.0, 100.0 * float(np.max((x[w] - xr[w]) * math.copysign(1.0, jump))) / abs(jump))
    at_low = p[w] <= low + LIMIT_TOLERANCE_PA
    at_high = p[w] >= high - LIMIT_TOLERANCE_PA
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return TransientMetrics(
        overshoot_percent=overshoot,
        pressure_peak_kpa=float(np.max(p[w])) / 1000.0,
        pressure_low_kpa=float(np.min(p[w])) / 1000.0,
        time_at_limit_s=float(np.count_nonzero(at_low | at_high)) * dt,
        bang_bang=bool(at_low.any() and at_high.any()),
        window_s=window,
    )


def run_percentile(values, q: float) -> float:
    """The ``q``-th percentile of per-run values: the smallest value ``v`` with at least ``q`` % of them ``<= v``.

    numpy's ``method="inverted_cdf"``: always one run's value, and well defined with failed
    runs counted as ``+inf``.

    Parameters
    ----------
    values : array_like
        One value per run (e.g. RMS error [mm]); ``+inf`` for a failed run.
    q : float
        Percentile, in [0, 100].

    Returns
    -------
    float
    """
    return float(np.percentile(values, q, method="inverted_cdf"))
