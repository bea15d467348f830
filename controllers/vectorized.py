"""Vectorised (numpy) twins of the scalar controllers, for ``n`` trajectories at once.

Each class runs ``n`` independent copies of one scalar controller: inputs are arrays of
shape ``(n,)`` (or scalars, broadcast), outputs likewise. The arithmetic is the scalar
code's, operation for operation and in the same order, on float64 arrays: numpy's
element-wise ``+ - * /`` round exactly as Python floats do, so lane ``i`` of a twin gives
bit-for-bit the pressures of the scalar controller fed lane ``i``'s inputs
(``tests/test_batch.py`` pins it in closed loop).

Build a twin from a configured scalar controller with :func:`vectorize`, or construct one
directly with the scalar constructor's parameters (validated by that constructor, so the
errors are the scalar ones).

Differences from the scalar protocol
------------------------------------
* ``compute(..., active=mask)`` advances only the lanes where ``mask`` is True: the others
  keep their state, counters and last command, and their inputs are not checked (the
  batched loop passes the trajectories that have not failed).
* :attr:`VectorController.flags` holds one counter per lane (int64 arrays).
* A non-finite input raises ``ValueError`` naming the input and the first bad lane.
"""

from __future__ import annotations

import math

import numpy as np

from pm_mujoco.params import MuscleParams

from .base import DEFAULT_PRESSURE_LIMITS_PA, INPUT_NAMES, Controller
from .constant import ConstantPressure
from .ndobc import NDOBC
from .pid import PID

__all__ = ["VectorConstant", "VectorController", "VectorNDOBC", "VectorPID", "vectorize"]


def _check_n(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"Parameter `n`: must be an integer >= 1 (number of trajectories), got {n!r}")
    return int(n)


class VectorController:
    """``n`` lanes of one scalar controller; see the module docstring.

    Parameters
    ----------
    scalar : Controller
        A configured scalar controller; its configuration (not its state) is copied.
    n : int
        Number of lanes (trajectories), >= 1.

    Attributes
    ----------
    n : int
        Number of lanes.
    name : str
        The scalar controller's label.
    scalar_repr : str
        ``repr()`` of the scalar controller (for run metadata).
    flags : dict of str to numpy.ndarray
        Per-lane event counters (int64, shape ``(n,)``), the scalar controller's keys.
    """

    #: The scalar class this twin reproduces.
    scalar_type: type[Controller] = Controller

    def __init__(self, scalar: Controller, n: int) -> None:
        if type(scalar) is not self.scalar_type:
            raise ValueError(f"Parameter `scalar`: must be a {self.scalar_type.__name__}, got {type(scalar).__name__}")
        self.n = _check_n(n)
        self.name = scalar.name
        self.scalar_repr = repr(scalar)
        self._dt_s = scalar.dt_s
        self._p_min, self._p_max = scalar.pressure_limits_pa
        self.flags: dict[str, np.ndarray] = {key: np.zeros(self.n, dtype=np.int64) for key in scalar.flags}
        self._last_command_pa = np.full(self.n, math.nan)
        self._applied_pa = np.full(self.n, math.nan)

    # -- configuration -------------------------------------------------------------------
    @property
    def dt_s(self) -> float:
        """Control period [s]."""
        return self._dt_s

    @property
    def pressure_limits_pa(self) -> tuple[float, float]:
        """(min, max) commanded gauge pressure [Pa]."""
        return (self._p_min, self._p_max)

    @property
    def last_command_pa(self) -> np.ndarray:
        """The last clamped output per lane [Pa] (``nan`` before the first); a copy."""
        return self._last_command_pa.copy()

    @property
    def last_applied_pa(self) -> np.ndarray:
        """The pressure assumed applied during the latest sample, per lane [Pa]; a copy."""
        return self._applied_pa.copy()

    @property
    def disturbance_estimate_n(self) -> np.ndarray:
        """Per-lane disturbance estimate [N]; ``nan`` for controllers without one."""
        return np.full(self.n, math.nan)

    def lane_flags(self, i: int) -> dict[str, int]:
        """The counters of lane ``i`` as the scalar controller's ``flags`` dict."""
        return {key: int(value[i]) for key, value in self.flags.items()}

    # -- protocol ------------------------------------------------------------------------
    def reset(self) -> None:
        """Clear every lane's state and zero the counters."""
        for value in self.flags.values():
            value[:] = 0
        self._last_command_pa = np.full(self.n, math.nan)
        self._applied_pa = np.full(self.n, math.nan)

    def compute(self, t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2, active=None) -> np.ndarray:
        """Commanded pressure per lane [Pa], clamped; see :meth:`controllers.Controller.compute`.

        Parameters
        ----------
        t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2 : float or array_like
            The scalar inputs, each a scalar or shape ``(n,)``.
        active : array_like of bool, optional
            Lanes to advance, shape ``(n,)``; default all.

        Returns
        -------
        numpy.ndarray
            Shape ``(n,)``: the new command on active lanes, the previous one elsewhere.
        """
        mask = self._mask(active)
        inputs = self._inputs((t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2), mask)
        with np.errstate(all="ignore"):  # inactive lanes may hold anything
            p = self._law(*inputs, mask)
        return self._finish(p, mask)

    def notify_applied(self, pressure_pa, active=None) -> None:
        """The pressure each lane's plant applied this sample [Pa] (see the scalar method)."""
        mask = self._mask(active)
        p = self._lanes("pressure_pa", pressure_pa)
        self._check_finite("pressure_pa", p, mask)
        self._applied_pa = p.copy() if mask is None else np.where(mask, p, self._applied_pa)

    # -- helpers ---------------------------------------------------------------------------
    def _law(self, t, x, xd, xr, xrd, xrdd, mask) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _mask(self, active) -> np.ndarray | None:
        if active is None:
            return None
        mask = np.asarray(active)
        if mask.dtype != bool or mask.shape != (self.n,):
            raise ValueError(f"Parameter `active`: must be a bool array of shape ({self.n},), got {mask!r}")
        return None if mask.all() else mask

    def _lanes(self, name: str, value) -> np.ndarray:
        if type(value) is np.ndarray and value.shape == (self.n,) and value.dtype == np.float64:
            return value  # the hot path: the batched loop passes float64 lanes
        try:
            arr = np.asarray(value, dtype=float)
            return np.broadcast_to(arr, (self.n,))
        except (TypeError, ValueError):
            raise ValueError(
                f"Parameter `{name}`: must be a real number or an array of shape ({self.n},), got {value!r}"
            ) from None

    def _check_finite(self, name: str, arr: np.ndarray, mask: np.ndarray | None) -> None:
        ok = np.isfinite(arr)
        if mask is not None:
            ok |= ~mask
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise ValueError(f"Parameter `{name}`: must be finite, got {float(arr[i])!r} at lane {i}")

    def _inputs(self, values, mask) -> list:
        out: list = []
        for name, value in zip(INPUT_NAMES, values, strict=True):
            if isinstance(value, (float, int)) and not isinstance(value, bool):
                # a scalar common to every lane (e.g. the time): numpy broadcasts it as is
                v = float(value)
                if not math.isfinite(v):
                    raise ValueError(f"Parameter `{name}`: must be finite, got {v!r}")
                out.append(v)
                continue
            arr = self._lanes(name, value)
            self._check_finite(name, arr, mask)
            out.append(arr)
        return out

    def _count(self, key: str, event: np.ndarray, mask: np.ndarray | None) -> None:
        if mask is not None:
            event = event & mask
        self.flags[key] += event

    def _keep(self, new: np.ndarray, old, mask: np.ndarray | None) -> np.ndarray:
        """``new`` on active lanes, ``old`` elsewhere."""
        return new if mask is None else np.where(mask, new, old)

    def _finish(self, p: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        """Vector :meth:`Controller._finish`: clamp, count saturation, record."""
        high = p > self._p_max
        low = p < self._p_min
        bad = p != p
        if mask is not None:
            bad &= mask
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise FloatingPointError(
                f"{self.name}: the pressure law gave NaN at lane {i} (inputs too large for float arithmetic)"
            )
        self._count("saturated", high | low, mask)
        out = np.where(high, self._p_max, np.where(low, self._p_min, p))
        out = self._keep(out, self._last_command_pa, mask)
        self._last_command_pa = out
        self._applied_pa = self._keep(out, self._applied_pa, mask)
        return out.copy()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n={self.n}, {self.scalar_repr})"


class VectorNDOBC(VectorController):
    """``n`` lanes of :class:`controllers.NDOBC` (same parameters, same validation).

    Parameters
    ----------
    n : int
        Number of lanes.
    model, Kp, K, c1, c2, dt_s, use_observer, pressure_limits_pa, h1_min, name
        As :class:`controllers.NDOBC`.
    """

    scalar_type = NDOBC

    def __init__(
        self,
        n: int,
        model: MuscleParams | None = None,
        *,
        Kp: float,
        K: float,
        c1: float | None = None,
        c2: float | None = None,
        dt_s: float = 0.01,
        use_observer: bool = True,
        pressure_limits_pa: tuple[float, float] = DEFAULT_PRESSURE_LIMITS_PA,
        h1_min: float | None = None,
        name: str | None = None,
    ) -> None:
        scalar = NDOBC(
            model,
            Kp=Kp,
            K=K,
            c1=c1,
            c2=c2,
            dt_s=dt_s,
            use_observer=use_observer,
            pressure_limits_pa=pressure_limits_pa,
            h1_min=h1_min,
            name=name,
        )
        self._configure(scalar, n)

    @classmethod
    def from_scalar(cls, scalar: NDOBC, n: int) -> VectorNDOBC:
        """The twin of a configured :class:`controllers.NDOBC`."""
        self = cls.__new__(cls)
        self._configure(scalar, n)
        return self

    def _configure(self, scalar: NDOBC, n: int) -> None:
        VectorController.__init__(self, scalar, n)
        model = scalar.model
        self.model = model
        self.use_observer = scalar.use_observer
        self._Kp = scalar.Kp
        self._K = scalar.K
        self._c1 = scalar.c1
        self._c2 = scalar.c2
        self._h1_min = scalar.h1_min
        self._beta = scalar.beta
        # The scalar controller's cached floats, computed the same way.
        self._M = model.mass_kg
        self._B0 = model.B0
        self._B1 = model.B1
        self._K0 = model.K0
        self._K1 = model.K1
        self._F1 = model.F1
        self._mg_minus_f0 = model.weight_n - model.F0
        self.reset()

    @property
    def disturbance_estimate_n(self) -> np.ndarray:
        """The latest ``w_hat`` per lane [N] (0 before the first sample); ``nan`` without observer."""
        if not self.use_observer:
            return np.full(self.n, math.nan)
        return self._w_hat.copy()

    @property
    def observer_state(self) -> np.ndarray:
        """The observer's ``z`` per lane [N]; ``nan`` before the first sample."""
        return self._z.copy()

    def reset(self) -> None:
        """Clear the observers and the counters of every lane."""
        super().reset()
        n = self.n
        self._started = np.zeros(n, dtype=bool)
        self._z = np.full(n, math.nan)
        self._w_hat = np.zeros(n)
        self._zd_base = np.zeros(n)
        self._zd_gain = np.zeros(n)

    def _law(self, t, x, xd, xr, xrd, xrdd, mask) -> np.ndarray:
        # Line for line :meth:`controllers.NDOBC.compute`.
        m = self._M
        e = x - xr
        ed = xd - xrd
        h0 = m * xrdd + self._B0 * xrd + self._K0 * xr + self._mg_minus_f0 - self._Kp * e
        h1 = self._F1 - self._B1 * xd - self._K1 * x
        if self.use_observer:
            c1 = self._c1
            c2 = self._c2
            x2 = ed + e
            rho = c1 * e + c2 * x2
            z_next = self._z + self._dt_s * (self._zd_base + self._zd_gain * self._applied_pa)
            z = np.where(self._started, z_next, -rho)
            w_hat = z + rho
            zd_base = -c1 * ed - (c2 / m) * ((self._B0 - self._beta - m) * e - (self._B0 - m) * x2 - h0 + w_hat)
            zd_gain = -(c2 / m) * h1
            self._z = self._keep(z, self._z, mask)
            self._w_hat = self._keep(w_hat, self._w_hat, mask)
            self._zd_base = self._keep(zd_base, self._zd_base, mask)
            self._zd_gain = self._keep(zd_gain, self._zd_gain, mask)
        else:
            w_hat = 0.0
        self._started = self._keep(np.ones(self.n, dtype=bool), self._started, mask)
        clamp = h1 < self._h1_min
        den = np.where(clamp, self._h1_min, h1)
        self._count("h1_clamped", clamp, mask)
        return (h0 - self._K * ed - w_hat) / den


class VectorPID(VectorController):
    """``n`` lanes of :class:`controllers.PID` (same parameters, same validation).

    Parameters
    ----------
    n : int
        Number of lanes.
    kp, ki, kd, dt_s, p_offset_pa, pressure_limits_pa, derivative, derivative_filter_s, model, name
        As :class:`controllers.PID`.
    """

    scalar_type = PID

    def __init__(
        self,
        n: int,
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
        name: str = "PID",
    ) -> None:
        scalar = PID(
            kp=kp,
            ki=ki,
            kd=kd,
            dt_s=dt_s,
            p_offset_pa=p_offset_pa,
            pressure_limits_pa=pressure_limits_pa,
            derivative=derivative,
            derivative_filter_s=derivative_filter_s,
            model=model,
            name=name,
        )
        self._configure(scalar, n)

    @classmethod
    def from_scalar(cls, scalar: PID, n: int) -> VectorPID:
        """The twin of a configured :class:`controllers.PID`."""
        self = cls.__new__(cls)
        self._configure(scalar, n)
        return self

    def _configure(self, scalar: PID, n: int) -> None:
        VectorController.__init__(self, scalar, n)
        self._kp = scalar.kp
        self._ki = scalar.ki
        self._kd = scalar.kd
        self._tf = scalar.derivative_filter_s
        self._p_offset = scalar.p_offset_pa
        self.derivative = scalar.derivative
        self._measured = scalar.derivative == "measured"
        self.reset()

    @property
    def integral_m_s(self) -> np.ndarray:
        """The error integral per lane [m*s]; a copy."""
        return self._integral.copy()

    def reset(self) -> None:
        """Zero every lane's integral, derivative state and counters."""
        super().reset()
        n = self.n
        self._integral = np.zeros(n)
        self._d = np.zeros(n)
        self._e_prev = np.zeros(n)
        self._started = np.zeros(n, dtype=bool)

    def _law(self, t, x, xd, xr, xrd, xrdd, mask) -> np.ndarray:
        # Line for line :meth:`controllers.PID.compute`.
        dt = self._dt_s
        tf = self._tf
        e = xr - x
        if self._measured:
            d = xrd - xd
            if tf > 0.0:
                d = np.where(self._started, (tf * self._d + dt * d) / (tf + dt), d)
        else:
            d = np.where(self._started, (tf * self._d + (e - self._e_prev)) / (tf + dt), 0.0)
        self._d = self._keep(d, self._d, mask)
        self._e_prev = self._keep(e, self._e_prev, mask)
        self._started = self._keep(np.ones(self.n, dtype=bool), self._started, mask)
        base = self._p_offset + self._kp * e + self._kd * d
        p_held = base + self._ki * self._integral
        frozen = ((p_held >= self._p_max) & (e > 0.0)) | ((p_held <= self._p_min) & (e < 0.0))
        self._count("integral_frozen", frozen, mask)
        integral = np.where(frozen, self._integral, self._integral + dt * e)
        self._integral = self._keep(integral, self._integral, mask)
        return np.where(frozen, p_held, base + self._ki * integral)


class VectorConstant(VectorController):
    """``n`` lanes of :class:`controllers.ConstantPressure` (same parameters, same validation)."""

    scalar_type = ConstantPressure

    def __init__(
        self,
        n: int,
        pressure_pa: float,
        *,
        dt_s: float = 0.01,
        pressure_limits_pa: tuple[float, float] = DEFAULT_PRESSURE_LIMITS_PA,
        name: str = "constant",
    ) -> None:
        scalar = ConstantPressure(pressure_pa, dt_s=dt_s, pressure_limits_pa=pressure_limits_pa, name=name)
        self._configure(scalar, n)

    @classmethod
    def from_scalar(cls, scalar: ConstantPressure, n: int) -> VectorConstant:
        """The twin of a configured :class:`controllers.ConstantPressure`."""
        self = cls.__new__(cls)
        self._configure(scalar, n)
        return self

    def _configure(self, scalar: ConstantPressure, n: int) -> None:
        VectorController.__init__(self, scalar, n)
        self._pressure = scalar.pressure_pa
        self.reset()

    def _law(self, t, x, xd, xr, xrd, xrdd, mask) -> np.ndarray:
        return np.full(self.n, self._pressure)


_TWINS: dict[type, type[VectorController]] = {
    NDOBC: VectorNDOBC,
    PID: VectorPID,
    ConstantPressure: VectorConstant,
}


def vectorize(controller: Controller, n: int) -> VectorController:
    """The ``n``-lane numpy twin of a configured scalar controller (reset, not its state).

    Parameters
    ----------
    controller : Controller
        An :class:`~controllers.NDOBC`, :class:`~controllers.PID` or
        :class:`~controllers.ConstantPressure` (exactly these classes: a subclass may
        change the law, so it has no twin).
    n : int
        Number of lanes, >= 1.

    Raises
    ------
    ValueError
        For another controller type or a bad ``n``.
    """
    twin = _TWINS.get(type(controller))
    if twin is None:
        known = ", ".join(cls.__name__ for cls in _TWINS)
        raise ValueError(f"Parameter `controller`: no vectorised twin for {type(controller).__name__}; known: {known}")
    return twin.from_scalar(controller, n)  # type: ignore[attr-defined]
