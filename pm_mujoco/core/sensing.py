"""Realistic position sensing for the closed loop: noise, encoder quantisation, a one-sample delay.

By default :func:`pm_mujoco.sim.rollout.run_closed_loop` hands the controller MuJoCo's exact
state. Pass ``sensor=Sensor(...)`` and the controller sees what a rig's position sensor
would report instead; the recorded ``x_m``/``xd_m_per_s`` stay the true state and the
measured values are recorded beside them (``x_measured_m``, ``xd_measured_m_per_s``).

The measurement model, once per control sample ``k`` (period ``T``), from the true ``x_k``:

1. **Noise**: ``y_k = x_k + n_k`` with ``n_k ~ N(0, position_noise_std_m^2)``, independent
   per sample, drawn from ``numpy.random.default_rng(seed)`` (standard normals in blocks of
   :data:`NOISE_BLOCK`, scaled: the same seed gives the same noise, run after run).
2. **Quantisation** (an encoder or ADC of resolution ``q = encoder_resolution_m``):
   ``y_k <- round(y_k / q) * q``, the nearest multiple of ``q`` (ties to even). With noise
   on, the noisy value is quantised (an analogue sensor read through an ADC).
3. **Velocity**: a rig with a position sensor has no velocity sensor, so whenever the
   position reading is imperfect (noise or quantisation on; ``velocity="auto"``) the
   velocity is the backward difference of the measured position over the control period,
   ``v_k = (y_k - y_{k-1}) / T``, optionally low-passed by a first-order filter
   (``velocity_filter_s = Tf`` > 0, backward Euler, as the PID's derivative filter):
   ``v_k <- (Tf*v_{k-1} + T*v_k) / (Tf + T)``. The first sample after :meth:`SensorStream.reset`
   has no previous position and reports ``v_0 = 0`` (the closed loop starts at rest).
   With a perfect position reading (``"auto"``, no noise, no quantisation) the exact
   velocity is passed through: a delay alone does not make the velocity unavailable (it
   delays it, see 4). ``velocity="difference"`` or ``"exact"`` forces either source.
4. **Delay** (``delay_samples = d``, a whole number of control samples, 0 to
   :data:`MAX_DELAY_SAMPLES`): the controller receives the pair ``(y, v)`` measured at sample
   ``k - d`` (transport and processing delay). Before ``d`` readings exist, the oldest one
   (the first) is used.

A :class:`Sensor` is a frozen, validated description; :meth:`Sensor.make_stream` builds the
stateful :class:`SensorStream` that a run uses (``reset()``, ``measure(x, xd)``).
"""

from __future__ import annotations

import math
import numbers
from collections import deque
from dataclasses import dataclass

import numpy as np

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import check_range

__all__ = [
    "MAX_DELAY_SAMPLES",
    "MAX_NOISE_STD_M",
    "MAX_RESOLUTION_M",
    "NOISE_BLOCK",
    "VELOCITY_SOURCES",
    "Sensor",
    "SensorStream",
]

#: Largest accepted position-noise standard deviation [m] (1 mm: 1/60 of the slider's travel).
MAX_NOISE_STD_M = 1.0e-3
#: Largest accepted encoder resolution [m].
MAX_RESOLUTION_M = 1.0e-3
#: Largest accepted measurement delay [control samples].
MAX_DELAY_SAMPLES = 10
#: Largest accepted velocity-filter time constant [s].
MAX_VELOCITY_FILTER_S = 1.0
#: Standard normals drawn per call of the generator (part of the noise stream's definition).
NOISE_BLOCK = 1024
#: Accepted values of :attr:`Sensor.velocity`.
VELOCITY_SOURCES = ("auto", "exact", "difference")


def _check_int(name: str, value, low: int, high: int | None = None) -> int:
    """``value`` as an int in ``[low, high]``; bools, floats and strings are refused."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(name, f"must be an integer, got {value!r}")
    v = int(value)
    if v < low or (high is not None and v > high):
        upper = "inf)" if high is None else f"{high}]"
        raise ParameterError(name, f"must be in [{low}, {upper}, got {v!r}")
    return v


@dataclass(frozen=True)
class Sensor:
    """How the controller's position (and velocity) measurement differs from the true state.

    The default ``Sensor()`` is exact: ``measure(x, xd)`` returns ``(x, xd)`` unchanged.

    Attributes
    ----------
    position_noise_std_m : float
        Standard deviation of additive white Gaussian position noise [m], in [0, 1e-3].
    encoder_resolution_m : float
        Quantisation step [m], in [0, 1e-3]; 0 means none. The reading is
        ``round(x/q)*q``.
    delay_samples : int
        Measurement delay in whole control samples, 0 (none) to :data:`MAX_DELAY_SAMPLES`.
    velocity : {"auto", "exact", "difference"}
        Velocity source. ``"auto"`` (default): the backward difference of the measured
        position when noise or quantisation is on, else the exact velocity.
    velocity_filter_s : float
        First-order filter time constant on the differenced velocity [s], in [0, 1];
        0 (default) means unfiltered. Must be 0 when the velocity is exact.
    seed : int
        Seed of the noise generator (``numpy.random.default_rng``), an integer >= 0.
    """

    position_noise_std_m: float = 0.0
    encoder_resolution_m: float = 0.0
    delay_samples: int = 0
    velocity: str = "auto"
    velocity_filter_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        _set = object.__setattr__
        _set(
            self,
            "position_noise_std_m",
            check_range("position_noise_std_m", self.position_noise_std_m, 0.0, MAX_NOISE_STD_M, unit="m"),
        )
        _set(
            self,
            "encoder_resolution_m",
            check_range("encoder_resolution_m", self.encoder_resolution_m, 0.0, MAX_RESOLUTION_M, unit="m"),
        )
        _set(self, "delay_samples", _check_int("delay_samples", self.delay_samples, 0, MAX_DELAY_SAMPLES))
        if self.velocity not in VELOCITY_SOURCES:
            raise ParameterError("velocity", f"must be one of {', '.join(VELOCITY_SOURCES)}, got {self.velocity!r}")
        _set(
            self,
            "velocity_filter_s",
            check_range("velocity_filter_s", self.velocity_filter_s, 0.0, MAX_VELOCITY_FILTER_S, unit="s"),
        )
        if self.velocity_filter_s > 0.0 and not self.differentiates:
            raise ParameterError(
                "velocity_filter_s",
                f"filters the differenced velocity, but this sensor passes "
                f"the exact velocity through (no noise, no quantisation, velocity={self.velocity!r}); "
                f"got {self.velocity_filter_s!r} s, use 0 or velocity='difference'",
            )
        _set(self, "seed", _check_int("seed", self.seed, 0))

    @property
    def differentiates(self) -> bool:
        """True if the reported velocity is the difference of the measured position."""
        if self.velocity == "auto":
            return self.position_noise_std_m > 0.0 or self.encoder_resolution_m > 0.0
        return self.velocity == "difference"

    @property
    def is_exact(self) -> bool:
        """True if the measurement equals the true state (every imperfection off)."""
        return (
            self.position_noise_std_m == 0.0
            and self.encoder_resolution_m == 0.0
            and self.delay_samples == 0
            and not self.differentiates
        )

    def make_stream(self, period_s: float) -> SensorStream:
        """A fresh :class:`SensorStream` for a loop with control period ``period_s`` [s]."""
        return SensorStream(self, period_s)

    def describe(self) -> str:
        """One line, e.g. ``"noise 5 um, encoder 10 um, delay 1 sample, velocity differenced, seed 0"``."""
        parts = []
        if self.position_noise_std_m:
            parts.append(f"noise {self.position_noise_std_m * 1e6:g} um")
        if self.encoder_resolution_m:
            parts.append(f"encoder {self.encoder_resolution_m * 1e6:g} um")
        if self.delay_samples:
            d = self.delay_samples
            parts.append(f"delay {d} sample{'s' if d > 1 else ''}")
        if self.differentiates:
            filt = f" (filter {self.velocity_filter_s:g} s)" if self.velocity_filter_s else ""
            parts.append(f"velocity differenced{filt}")
        if not parts:
            return "exact"
        return ", ".join(parts) + f", seed {self.seed}"


class SensorStream:
    """The stateful measurement of one run (see the module docstring for the model).

    Parameters
    ----------
    sensor : Sensor
    period_s : float
        Control period ``T`` [s], in (0, 1]: the differencing step.
    """

    def __init__(self, sensor: Sensor, period_s: float) -> None:
        if not isinstance(sensor, Sensor):
            raise ParameterError("sensor", f"must be a pm_mujoco.core.sensing.Sensor, got {sensor!r}")
        self.sensor = sensor
        self.period_s = check_range("period_s", period_s, 0.0, 1.0, low_open=True, unit="s")
        self._std = sensor.position_noise_std_m
        self._res = sensor.encoder_resolution_m
        self._delay = sensor.delay_samples
        self._diff = sensor.differentiates
        self._tf = sensor.velocity_filter_s
        self.reset()

    def reset(self) -> None:
        """Restart the noise stream from the seed and forget all history."""
        self._rng = np.random.default_rng(self.sensor.seed)
        self._noise: list[float] = []
        self._next = 0
        self._y_prev = math.nan
        self._v_prev = 0.0
        self._held: deque[tuple[float, float]] = deque()
        self.samples = 0

    def _normal(self) -> float:
        if self._next == len(self._noise):
            self._noise = self._rng.standard_normal(NOISE_BLOCK).tolist()
            self._next = 0
        n = self._noise[self._next]
        self._next += 1
        return n

    def measure(self, x_m: float, xd_m_per_s: float) -> tuple[float, float]:
        """The reading at this sample of the true state ``(x_m [m], xd_m_per_s [m/s])``.

        Call it exactly once per control period.

        Returns
        -------
        (float, float)
            Measured position [m] and velocity [m/s], plain floats.
        """
        y = float(x_m)
        if self._std > 0.0:
            y += self._std * self._normal()
        if self._res > 0.0:
            y = round(y / self._res) * self._res
        if self._diff:
            if self.samples == 0:
                v = 0.0
            else:
                v = (y - self._y_prev) / self.period_s
                if self._tf > 0.0:
                    v = (self._tf * self._v_prev + self.period_s * v) / (self._tf + self.period_s)
            self._y_prev = y
            self._v_prev = v
        else:
            v = float(xd_m_per_s)
        self.samples += 1
        if self._delay:
            held = self._held
            held.append((y, v))
            return held.popleft() if len(held) > self._delay else held[0]
        return y, v
