"""Reference trajectories ``xr(t)`` [m] with exact first and second derivatives.

Every reference is a small frozen dataclass; calling it at a time ``t_s`` [s] returns
``(xr [m], xrd [m/s], xrdd [m/s^2])`` as plain floats (the control-loop hot path, pure
``math``), and :meth:`Reference.sample` gives the same values on a numpy time grid.

The seed's two scenarios are the defaults of :class:`Step` (15 mm at ``t = 0``) and
:class:`Sine` (``xr = 0.015*sin(3t) + 0.015`` m).

Validation
----------
At construction each parameter must be finite and inside its documented range, and the
whole trajectory (:meth:`Reference.bounds_m`, over all time) must lie inside the slider's
working band :data:`REFERENCE_BAND_M` = ``SLIDER_RANGE_M`` shrunk by
:data:`REFERENCE_MARGIN_M` (2 mm) at each end, i.e. ``[-0.008, 0.048]`` m. Violations
raise ``ValueError`` naming the parameter, its value and the allowed range.

Ideal steps (``Step``, ``Square``, ``MultiStep``) have zero derivatives everywhere,
including at the jumps; a jump time belongs to the new level (``t >= t_step``).
Negative times are allowed and evaluate the trajectory at that time.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import SLIDER_RANGE_M, check_finite, check_range

__all__ = [
    "REFERENCES",
    "REFERENCE_BAND_M",
    "REFERENCE_MARGIN_M",
    "Chirp",
    "MultiStep",
    "Reference",
    "Sine",
    "Square",
    "Step",
    "make_reference",
]

#: Margin kept from each slider end stop [m].
REFERENCE_MARGIN_M = 0.002
#: The band every reference must stay inside [m]: ``SLIDER_RANGE_M`` minus the margin.
REFERENCE_BAND_M = (SLIDER_RANGE_M[0] + REFERENCE_MARGIN_M, SLIDER_RANGE_M[1] - REFERENCE_MARGIN_M)

_BAND_LO, _BAND_HI = REFERENCE_BAND_M
_BAND_WIDTH = _BAND_HI - _BAND_LO
#: Slack on the band check [m], so that e.g. offset 0.024 + amplitude 0.024 passes.
_BAND_TOL = 1e-12
#: Largest allowed time parameter (step time, period, dwell, duration) [s].
_MAX_TIME_S = 1.0e4
_MAX_FREQ_HZ = 50.0
_MAX_OMEGA_RAD_S = 100.0
_TWO_PI = 2.0 * math.pi


def _mm(value_m: float) -> str:
    return f"{value_m * 1e3:g}"


class Reference(ABC):
    """A reference trajectory ``xr(t)`` [m] with exact derivatives.

    Subclasses implement :meth:`_at` (scalar, ``math`` only), :meth:`_sample`
    (numpy), :meth:`bounds_m` and :meth:`describe`.
    """

    #: Registry name, e.g. ``"step"``.
    name: ClassVar[str] = ""

    def __call__(self, t_s: float) -> tuple[float, float, float]:
        """Evaluate at time ``t_s`` [s] (any finite value, negative allowed).

        Returns
        -------
        tuple of float
            ``(xr [m], xrd [m/s], xrdd [m/s^2])``.

        Raises
        ------
        ValueError
            If ``t_s`` is not finite.
        """
        t = float(t_s)
        if not math.isfinite(t):
            raise ParameterError("t_s", f"must be finite, got {t!r}")
        return self._at(t)

    def sample(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate on an array of times ``t_s`` [s] (any shape).

        The values equal those of :meth:`__call__` element by element, up to the last
        bit of ``numpy`` vs ``math`` sine/cosine (piecewise-constant references are
        bit-identical).

        Returns
        -------
        tuple of numpy.ndarray
            ``(xr [m], xrd [m/s], xrdd [m/s^2])``, each of the shape of ``t_s``, float64.
        """
        t = np.asarray(t_s, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ParameterError("t_s", "all times must be finite")
        return self._sample(t)

    @abstractmethod
    def _at(self, t: float) -> tuple[float, float, float]: ...

    @abstractmethod
    def _sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    @abstractmethod
    def bounds_m(self) -> tuple[float, float]:
        """Minimum and maximum of ``xr`` over all time [m]."""

    @abstractmethod
    def describe(self) -> str:
        """One-line human description, e.g. ``"step 15 mm at t=0 s"``."""

    def to_dict(self) -> dict:
        """``{"name": ..., <parameter>: <value>, ...}``; ``make_reference(**d)`` rebuilds it."""
        out: dict = {"name": self.name}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    def _check_band(self, *names: str) -> None:
        lo, hi = self.bounds_m()
        if lo < _BAND_LO - _BAND_TOL or hi > _BAND_HI + _BAND_TOL:
            which = ", ".join(f"`{n}`" for n in names)
            values = ", ".join(f"{n}={getattr(self, n)!r}" for n in names)
            label = "Parameter" if len(names) == 1 else "Parameters"
            raise ValueError(
                f"{label} {which}: trajectory range [{lo:g}, {hi:g}] m must lie inside "
                f"[{_BAND_LO:g}, {_BAND_HI:g}] m (slider range {SLIDER_RANGE_M} m minus "
                f"{REFERENCE_MARGIN_M:g} m margin), got {values}"
            )


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


@dataclass(frozen=True)
class Step(Reference):
    """Ideal step: ``xr = initial_m`` for ``t < t_step_s``, ``initial_m + amplitude_m`` after.

    Parameters
    ----------
    amplitude_m : float
        Signed step size [m], in ``[-0.056, 0.056]`` (a step down is negative). Default 15 mm.
    t_step_s : float
        Step time [s], in ``[0, 1e4]``. Default 0 (the seed's step).
    initial_m : float
        Level before the step [m], in ``[-0.008, 0.048]``. Default 0.

    Notes
    -----
    Both levels must lie in ``[-0.008, 0.048]`` m. Derivatives are 0 everywhere.
    """

    amplitude_m: float = 0.015
    t_step_s: float = 0.0
    initial_m: float = 0.0
    name: ClassVar[str] = "step"

    def __post_init__(self) -> None:
        _set(
            self,
            "amplitude_m",
            check_range("amplitude_m", self.amplitude_m, -_BAND_WIDTH, _BAND_WIDTH, unit="m"),
        )
        _set(self, "t_step_s", check_range("t_step_s", self.t_step_s, 0.0, _MAX_TIME_S, unit="s"))
        _set(self, "initial_m", check_range("initial_m", self.initial_m, _BAND_LO, _BAND_HI, unit="m"))
        _set(self, "_final", self.initial_m + self.amplitude_m)
        self._check_band("initial_m", "amplitude_m")

    @property
    def final_m(self) -> float:
        """Level after the step [m]."""
        return self._final  # type: ignore[attr-defined]

    def _at(self, t: float) -> tuple[float, float, float]:
        return (self._final if t >= self.t_step_s else self.initial_m), 0.0, 0.0  # type: ignore[attr-defined]

    def _sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xr = np.where(t >= self.t_step_s, self.final_m, self.initial_m)
        return xr, np.zeros_like(t), np.zeros_like(t)

    def bounds_m(self) -> tuple[float, float]:
        return min(self.initial_m, self.final_m), max(self.initial_m, self.final_m)

    def describe(self) -> str:
        if self.initial_m == 0.0:
            return f"step {_mm(self.amplitude_m)} mm at t={self.t_step_s:g} s"
        return f"step {_mm(self.initial_m)} -> {_mm(self.final_m)} mm at t={self.t_step_s:g} s"


@dataclass(frozen=True)
class Sine(Reference):
    """Sine: ``xr = offset_m + amplitude_m * sin(omega_rad_s * t + phase_rad)``.

    Parameters
    ----------
    amplitude_m : float
        Amplitude [m], in ``[0, 0.028]``. Default 15 mm.
    omega_rad_s : float
        Angular frequency [rad/s], in ``(0, 100]``. Default 3 rad/s.
    offset_m : float
        Centre [m], in ``[-0.008, 0.048]``. Default 15 mm.
    phase_rad : float
        Phase [rad], in ``[-2 pi, 2 pi]``. Default 0.

    Notes
    -----
    The defaults are the seed's ``0.015*sin(3t) + 0.015``; ``offset +- amplitude`` must
    lie in ``[-0.008, 0.048]`` m.
    """

    amplitude_m: float = 0.015
    omega_rad_s: float = 3.0
    offset_m: float = 0.015
    phase_rad: float = 0.0
    name: ClassVar[str] = "sine"

    def __post_init__(self) -> None:
        _set(self, "amplitude_m", check_range("amplitude_m", self.amplitude_m, 0.0, _BAND_WIDTH / 2, unit="m"))
        _set(
            self,
            "omega_rad_s",
            check_range("omega_rad_s", self.omega_rad_s, 0.0, _MAX_OMEGA_RAD_S, low_open=True, unit="rad/s"),
        )
        _set(self, "offset_m", check_range("offset_m", self.offset_m, _BAND_LO, _BAND_HI, unit="m"))
        _set(self, "phase_rad", check_range("phase_rad", self.phase_rad, -_TWO_PI, _TWO_PI, unit="rad"))
        self._check_band("offset_m", "amplitude_m")

    def _at(self, t: float) -> tuple[float, float, float]:
        a, w = self.amplitude_m, self.omega_rad_s
        phi = w * t + self.phase_rad
        s = math.sin(phi)
        return self.offset_m + a * s, a * w * math.cos(phi), -a * w * w * s

    def _sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a, w = self.amplitude_m, self.omega_rad_s
        phi = w * t + self.phase_rad
        s = np.sin(phi)
        return self.offset_m + a * s, a * w * np.cos(phi), -a * w * w * s

    def bounds_m(self) -> tuple[float, float]:
        return self.offset_m - self.amplitude_m, self.offset_m + self.amplitude_m

    def describe(self) -> str:
        phase = f", phase {self.phase_rad:g} rad" if self.phase_rad else ""
        return (
            f"sine {_mm(self.amplitude_m)} mm at {self.omega_rad_s:g} rad/s "
            f"({self.omega_rad_s / _TWO_PI:.3g} Hz) about {_mm(self.offset_m)} mm{phase}"
        )


@dataclass(frozen=True)
class Square(Reference):
    """Square wave: ``offset_m + amplitude_m`` in each period's first half, ``offset_m - amplitude_m`` after.

    Period ``k`` covers ``[k*period_s, (k+1)*period_s)``; the high half is
    ``[k*period_s, (k+0.5)*period_s)`` (for negative ``k`` too). Derivatives are 0.

    Parameters
    ----------
    amplitude_m : float
        Half peak-to-peak [m], in ``[0, 0.028]``. Default 10 mm.
    period_s : float
        Period [s], in ``[0.02, 1e4]`` (at most 50 Hz). Default 4 s.
    offset_m : float
        Centre [m], in ``[-0.008, 0.048]``. Default 15 mm.
    """

    amplitude_m: float = 0.01
    period_s: float = 4.0
    offset_m: float = 0.015
    name: ClassVar[str] = "square"

    def __post_init__(self) -> None:
        _set(self, "amplitude_m", check_range("amplitude_m", self.amplitude_m, 0.0, _BAND_WIDTH / 2, unit="m"))
        _set(
            self,
            "period_s",
            check_range("period_s", self.period_s, 1.0 / _MAX_FREQ_HZ, _MAX_TIME_S, unit="s"),
        )
        _set(self, "offset_m", check_range("offset_m", self.offset_m, _BAND_LO, _BAND_HI, unit="m"))
        _set(self, "_hi", self.offset_m + self.amplitude_m)
        _set(self, "_lo", self.offset_m - self.amplitude_m)
        self._check_band("offset_m", "amplitude_m")

    def _at(self, t: float) -> tuple[float, float, float]:
        u = t / self.period_s
        return (self._hi if u - math.floor(u) < 0.5 else self._lo), 0.0, 0.0  # type: ignore[attr-defined]

    def _sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u = t / self.period_s
        xr = np.where(u - np.floor(u) < 0.5, self._hi, self._lo)  # type: ignore[attr-defined]
        return xr, np.zeros_like(t), np.zeros_like(t)

    def bounds_m(self) -> tuple[float, float]:
        return self._lo, self._hi  # type: ignore[attr-defined]

    def describe(self) -> str:
        return f"square +-{_mm(self.amplitude_m)} mm about {_mm(self.offset_m)} mm, period {self.period_s:g} s"


@dataclass(frozen=True)
class MultiStep(Reference):
    """Staircase: level ``levels_m[k]`` on ``[k*dwell_s, (k+1)*dwell_s)``, the last level forever.

    Times before 0 give the first level. Derivatives are 0.

    Parameters
    ----------
    levels_m : sequence of float
        1 to 1000 levels [m], each in ``[-0.008, 0.048]``; stored as a tuple.
    dwell_s : float
        Time per level [s], in ``(0, 1e4]``. Default 2.5 s.
    """

    levels_m: tuple[float, ...] = (0.005, 0.015, 0.025, 0.010)
    dwell_s: float = 2.5
    name: ClassVar[str] = "multistep"

    def __post_init__(self) -> None:
        levels = self.levels_m
        if isinstance(levels, (str, bytes)) or not hasattr(levels, "__len__"):
            raise ParameterError("levels_m", f"must be a sequence of levels in m, got {levels!r}")
        if not 1 <= len(levels) <= 1000:
            raise ParameterError("levels_m", f"must have 1 to 1000 levels, got {len(levels)}")
        checked = tuple(check_range(f"levels_m[{i}]", v, _BAND_LO, _BAND_HI, unit="m") for i, v in enumerate(levels))
        _set(self, "levels_m", checked)
        _set(self, "dwell_s", check_range("dwell_s", self.dwell_s, 0.0, _MAX_TIME_S, low_open=True, unit="s"))
        _set(self, "_levels_array", np.array(checked, dtype=float))
        self._check_band("levels_m")

    def _at(self, t: float) -> tuple[float, float, float]:
        k = math.floor(t / self.dwell_s)
        last = len(self.levels_m) - 1
        return self.levels_m[0 if k < 0 else (last if k > last else k)], 0.0, 0.0

    def _sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = np.clip(np.floor(t / self.dwell_s), 0, len(self.levels_m) - 1).astype(np.intp)
        return self._levels_array[k], np.zeros_like(t), np.zeros_like(t)  # type: ignore[attr-defined]

    def bounds_m(self) -> tuple[float, float]:
        return min(self.levels_m), max(self.levels_m)

    def describe(self) -> str:
        levels = ", ".join(_mm(v) for v in self.levels_m)
        return f"multistep {levels} mm, {self.dwell_s:g} s each"


@dataclass(frozen=True)
class Chirp(Reference):
    """Linear chirp: ``xr = offset_m + amplitude_m * sin(phi(t))``.

    ``phi(t) = 2 pi (f0 t + (f1 - f0) t^2 / (2 T))`` for ``0 <= t <= T``; the
    instantaneous frequency ``phi'/(2 pi)`` sweeps linearly from ``f0_hz`` at ``t = 0``
    to ``f1_hz`` at ``t = T = duration_s``. Outside the sweep the frequency is held and
    the phase stays continuous: ``phi = 2 pi f0 t`` for ``t < 0`` and
    ``phi = pi T (f0 + f1) + 2 pi f1 (t - T)`` for ``t > T``. ``xr`` and ``xrd`` are
    continuous; ``xrdd`` jumps at ``t = 0`` and ``t = T`` (where it takes the sweep's value).

    Parameters
    ----------
    amplitude_m : float
        Amplitude [m], in ``[0, 0.028]``. Default 10 mm.
    offset_m : float
        Centre [m], in ``[-0.008, 0.048]``. Default 15 mm.
    f0_hz, f1_hz : float
        Start and end frequencies [Hz], each in ``(0, 50]``; ``f1_hz < f0_hz`` sweeps down.
        Defaults 0.1 and 2 Hz.
    duration_s : float
        Sweep duration ``T`` [s], in ``(0, 1e4]``. Default 10 s.
    """

    amplitude_m: float = 0.01
    offset_m: float = 0.015
    f0_hz: float = 0.1
    f1_hz: float = 2.0
    duration_s: float = 10.0
    name: ClassVar[str] = "chirp"

    def __post_init__(self) -> None:
        _set(self, "amplitude_m", check_range("amplitude_m", self.amplitude_m, 0.0, _BAND_WIDTH / 2, unit="m"))
        _set(self, "offset_m", check_range("offset_m", self.offset_m, _BAND_LO, _BAND_HI, unit="m"))
        for name in ("f0_hz", "f1_hz"):
            _set(
                self,
                name,
                check_range(name, getattr(self, name), 0.0, _MAX_FREQ_HZ, low_open=True, unit="Hz"),
            )
        _set(
            self,
            "duration_s",
            check_range("duration_s", self.duration_s, 0.0, _MAX_TIME_S, low_open=True, unit="s"),
        )
        # Precomputed constants, shared by _at and _sample so both round identically.
        _set(self, "_half_k", 0.5 * (self.f1_hz - self.f0_hz) / self.duration_s)  # Hz/s / 2
        _set(self, "_wk", _TWO_PI * (self.f1_hz - self.f0_hz) / self.duration_s)  # rad/s^2
        _set(self, "_w0", _TWO_PI * self.f0_hz)
        _set(self, "_w1", _TWO_PI * self.f1_hz)
        _set(self, "_phi_end", math.pi * self.duration_s * (self.f0_hz + self.f1_hz))
        self._check_band("offset_m", "amplitude_m")

    def instantaneous_frequency_hz(self, t_s: float) -> float:
        """``phi'(t) / (2 pi)`` [Hz]: ``f0_hz`` before 0, linear sweep, ``f1_hz`` after ``T``."""
        t = check_finite("t_s", t_s)
        if t < 0.0:
            return self.f0_hz
        if t > self.duration_s:
            return self.f1_hz
        return self.f0_hz + (self.f1_hz - self.f0_hz) * t / self.duration_s

    def _at(self, t: float) -> tuple[float, float, float]:
        if t < 0.0:
            phi, phid, phidd = self._w0 * t, self._w0, 0.0  # type: ignore[attr-defined]
        elif t <= self.duration_s:
            phi = _TWO_PI * (self.f0_hz * t + self._half_k * t * t)  # type: ignore[attr-defined]
            phid = self._w0 + self._wk * t  # type: ignore[attr-defined]
            phidd = self._wk  # type: ignore[attr-defined]
        else:
            phi = self._phi_end + self._w1 * (t - self.duration_s)  # type: ignore[attr-defined]
            phid, phidd = self._w1, 0.0  # type: ignore[attr-defined]
        a = self.amplitude_m
        s, c = math.sin(phi), math.cos(phi)
        return self.offset_m + a * s, a * c * phid, a * (c * phidd - s * phid * phid)

    def _sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        before = t < 0.0
        after = t > self.duration_s
        sweep = ~(before | after)
        phi = np.empty_like(t)
        phid = np.empty_like(t)
        phidd = np.zeros_like(t)
        tb, ts, ta = t[before], t[sweep], t[after]
        phi[before] = self._w0 * tb  # type: ignore[attr-defined]
        phid[before] = self._w0  # type: ignore[attr-defined]
        phi[sweep] = _TWO_PI * (self.f0_hz * ts + self._half_k * ts * ts)  # type: ignore[attr-defined]
        phid[sweep] = self._w0 + self._wk * ts  # type: ignore[attr-defined]
        phidd[sweep] = self._wk  # type: ignore[attr-defined]
        phi[after] = self._phi_end + self._w1 * (ta - self.duration_s)  # type: ignore[attr-defined]
        phid[after] = self._w1  # type: ignore[attr-defined]
        a = self.amplitude_m
        s, c = np.sin(phi), np.cos(phi)
        return self.offset_m + a * s, a * c * phid, a * (c * phidd - s * phid * phid)

    def bounds_m(self) -> tuple[float, float]:
        return self.offset_m - self.amplitude_m, self.offset_m + self.amplitude_m

    def describe(self) -> str:
        return (
            f"chirp {_mm(self.amplitude_m)} mm about {_mm(self.offset_m)} mm, "
            f"{self.f0_hz:g} -> {self.f1_hz:g} Hz over {self.duration_s:g} s"
        )


#: Registry: name -> class.
REFERENCES: dict[str, type[Reference]] = {cls.name: cls for cls in (Step, Sine, Square, MultiStep, Chirp)}


def make_reference(name: str, **kwargs) -> Reference:
    """Build a reference by registry name: ``"step"``, ``"sine"``, ``"square"``, ``"multistep"``, ``"chirp"``.

    Parameters
    ----------
    name : str
        Key of :data:`REFERENCES`.
    **kwargs
        Constructor parameters of that class.

    Raises
    ------
    ValueError
        For an unknown name (the message lists the valid names), an unknown parameter
        (the message lists the accepted ones), or an invalid value.
    """
    cls = REFERENCES.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ParameterError("name", f"unknown reference {name!r}; valid names: {', '.join(REFERENCES)}")
    accepted = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(kwargs) - set(accepted))
    if unknown:
        raise ParameterError(unknown[0], f"not accepted by reference {name!r}; accepted: {', '.join(accepted)}")
    return cls(**kwargs)
