"""An identification experiment on the simulated rig: an open-loop excitation pressure and its log.

The pressure signal is the static holding pressure of a position path (the pressure that would
hold the mass at ``xc(t)``, :meth:`~pm_mujoco.params.MuscleParams.holding_pressure_pa`), where
the path is the sum of two seeded multisines inside a position band (default 2..38 mm):

* a slow one, 10 components log-spaced over 0.1..2 Hz, 60 % of the half band: it visits
  both ends of the band (and of the pressure range) nearly quasi-statically, which fixes
  ``F(P)`` and ``K(P)``;
* a fast one, 12 components log-spaced over 3..20 Hz (around the mass's resonance,
  7-14 Hz), 40 % of the half band: it makes velocity and acceleration, which fix ``B(P)``
  and the Coulomb level.

The path is faded in over the first second from the band's middle, where the mass starts at
rest. The signal is played open loop (:class:`controllers.playback.PlaybackPressure`) through
the project's closed loop (:func:`pm_mujoco.rollout.run_closed_loop`), so the plant is the
MuJoCo rig with its friction, supply clamp and end stops; the safety stop ends the run if the
mass reaches an end stop. The log has the position seen through a
:class:`~pm_mujoco.sensing.Sensor` (Gaussian noise, then an encoder's quantisation) and the
applied pressure plus seeded Gaussian noise.

The holding pressure is taken from the simulated muscle itself: on a real rig the same
curve is measured by a slow pressure ramp (docs/IDENTIFY.md). The static map needs
``K(P) > 0`` over the band (an open-loop stable muscle); otherwise the run is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.playback import PlaybackPressure

from .params import SLIDER_RANGE_M, PlantConfig, check_range, check_seed
from .references import Step
from .rig_log import RigLog
from .rollout import control_substeps, run_closed_loop
from .sensing import MAX_NOISE_STD_M, MAX_RESOLUTION_M, Sensor

__all__ = [
    "DEFAULT_BAND_M",
    "ExcitationPath",
    "ExcitationRun",
    "excitation_path",
    "excitation_pressures",
    "run_excitation",
]

#: Default position band of the excitation path [m].
DEFAULT_BAND_M = (0.002, 0.038)
#: Frequencies of the slow and fast multisines [Hz] and their share of the half band.
_SLOW_HZ, _SLOW_SHARE = np.geomspace(0.1, 2.0, 10), 0.6
_FAST_HZ, _FAST_SHARE = np.geomspace(3.0, 20.0, 12), 0.4
#: Fade-in time of the path [s].
_FADE_S = 1.0


@dataclass(frozen=True)
class ExcitationRun:
    """An excitation experiment: the log a rig would record, and the truth behind it.

    Attributes
    ----------
    log : RigLog
        Time [s], measured position [m], measured pressure [Pa].
    x_true_m, p_true_pa : ndarray
        The true position and applied pressure at the same samples.
    path_m : ndarray
        The position path the pressure was made from [m].
    config : PlantConfig
        The simulated rig.
    """

    log: RigLog
    x_true_m: np.ndarray
    p_true_pa: np.ndarray
    path_m: np.ndarray
    config: PlantConfig


class ExcitationPath:
    """The position path ``xc(t)`` [m]: two seeded multisines in a band, faded in.

    Each multisine is scaled to a peak of 1 over the sample times ``t_s``, then their weighted
    sum too: on those samples ``xc`` reaches one end of the band and stays inside it. The
    scales are fixed at construction, so calling the path at any other time gives the same
    continuous signal.

    Parameters
    ----------
    t_s : array_like
        The sample times [s] that fix the scaling.
    band_m : (float, float)
        The band [m].
    seed : int
        Seed of the phases.
    """

    def __init__(self, t_s, band_m: tuple[float, float] = DEFAULT_BAND_M, seed: int = 0) -> None:
        self.low_m, self.high_m = _check_band(band_m)
        rng = np.random.default_rng(check_seed("seed", seed, allow_none=False, allow_generator=False))
        self._phases_slow = rng.uniform(0.0, 2.0 * np.pi, _SLOW_HZ.size)
        self._phases_fast = rng.uniform(0.0, 2.0 * np.pi, _FAST_HZ.size)
        t = np.asarray(t_s, dtype=float)
        self._peak_slow = np.max(np.abs(self._sines(t, _SLOW_HZ, self._phases_slow)))
        self._peak_fast = np.max(np.abs(self._sines(t, _FAST_HZ, self._phases_fast)))
        self._peak = 1.0
        self._peak = np.max(np.abs(self._shape(t)))

    @staticmethod
    def _sines(t: np.ndarray, freqs: np.ndarray, phases: np.ndarray) -> np.ndarray:
        return np.sin(2.0 * np.pi * freqs[:, None] * t[None, :] + phases[:, None]).sum(axis=0)

    def _shape(self, t: np.ndarray) -> np.ndarray:
        slow = self._sines(t, _SLOW_HZ, self._phases_slow) / self._peak_slow
        fast = self._sines(t, _FAST_HZ, self._phases_fast) / self._peak_fast
        return (_SLOW_SHARE * slow + _FAST_SHARE * fast) / self._peak

    def __call__(self, t_s) -> np.ndarray:
        """``xc`` [m] at the times ``t_s`` [s] (an array)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        fade = np.clip(t / _FADE_S, 0.0, 1.0)
        fade = fade * fade * (3.0 - 2.0 * fade)  # smoothstep: no kick at t = 0
        lo, hi = self.low_m, self.high_m
        return 0.5 * (lo + hi) + 0.5 * (hi - lo) * fade * self._shape(t)


def excitation_path(t_s: np.ndarray, band_m: tuple[float, float] = DEFAULT_BAND_M, seed: int = 0) -> np.ndarray:
    """The position path ``xc(t)`` [m] at the sample times ``t_s`` (:class:`ExcitationPath`)."""
    return ExcitationPath(t_s, band_m, seed)(t_s)


def _check_band(band_m) -> tuple[float, float]:
    try:
        lo, hi = band_m
    except (TypeError, ValueError):
        raise ValueError(f"Parameter `band_m`: must be a (low, high) pair in m, got {band_m!r}") from None
    low_stop, high_stop = SLIDER_RANGE_M
    lo = check_range("band_m[0]", lo, low_stop + 0.005, high_stop - 0.005, unit="m")
    hi = check_range("band_m[1]", hi, low_stop + 0.005, high_stop - 0.005, unit="m")
    if hi - lo < 0.002:
        raise ValueError(f"Parameter `band_m`: high must exceed low by at least 0.002 m, got ({lo!r}, {hi!r}) m")
    return lo, hi


def excitation_pressures(config: PlantConfig, path_m: np.ndarray) -> np.ndarray:
    """The holding pressure of ``config``'s muscle along ``path_m`` [Pa] (no friction).

    Raises
    ------
    ValueError
        The muscle's stiffness ``K(P)`` is not positive somewhere on the path (the open-loop
        mass would run away to an end stop), or a pressure is outside the supply limits.
    """
    m = config.muscle
    x = np.asarray(path_m, dtype=float)
    denom = m.F1 - m.K1 * x
    if np.any(denom <= 0.0):
        raise ValueError("Parameter `band_m`: the muscle has no holding pressure at some point of the band")
    p = (m.weight_n - m.F0 + m.K0 * x) / denom
    stiffness = m.K0 + m.K1 * p
    worst = int(np.argmin(stiffness))
    if stiffness[worst] <= 0.0:
        raise ValueError(
            f"Parameter `band_m`: the muscle's stiffness K(P) = {stiffness[worst]:.4g} N/m <= 0 at the holding "
            f"pressure {p[worst]:.6g} Pa of x = {x[worst]:.4g} m: an open-loop excitation would run away; "
            "narrow the band"
        )
    lo, hi = config.pressure_min_pa, config.pressure_max_pa
    if p.min() < lo or p.max() > hi:
        raise ValueError(
            f"Parameter `band_m`: the holding pressures {p.min():.6g}..{p.max():.6g} Pa leave the supply "
            f"limits {lo:g}..{hi:g} Pa; narrow the band"
        )
    return p


def run_excitation(
    config: PlantConfig | None = None,
    *,
    duration_s: float = 30.0,
    rate_hz: float = 1000.0,
    band_m: tuple[float, float] = DEFAULT_BAND_M,
    seed: int = 0,
    position_noise_std_m: float = 5.0e-6,
    encoder_resolution_m: float = 1.0e-5,
    pressure_noise_std_pa: float = 500.0,
    backend: str = "native",
) -> ExcitationRun:
    """Run the excitation on the simulated rig and return its log.

    Parameters
    ----------
    config : PlantConfig, optional
        The rig (default ``PlantConfig()``: set C, 2 N Coulomb, 5 N*s/m viscous).
    duration_s : float
        Length of the run [s], in [2, 3600].
    rate_hz : float
        Control and logging rate [Hz], in [100, 1e4]; its period must be a whole number of
        physics steps.
    band_m : (float, float)
        Position band of the path [m], inside the slider range less 5 mm at each end.
    seed : int
        Seed of the path's phases and of all noise, in [0, 2**32 - 1].
    position_noise_std_m : float
        Gaussian position noise [m] (before quantisation), in [0, 1e-3].
    encoder_resolution_m : float
        Encoder step [m], in [0, 1e-3]; 0 means none.
    pressure_noise_std_pa : float
        Gaussian noise on the logged pressure [Pa], in [0, 1e5].
    backend : {"native", "hook"}
        Force path (``"hook"`` for a muscle with separate deflation damping).

    Raises
    ------
    ValueError
        A bad input, a muscle the band cannot be held on open loop, or a run that reached an
        end stop (the message gives the time).
    """
    config = config or PlantConfig()
    if not isinstance(config, PlantConfig):
        raise ValueError(f"Parameter `config`: must be a PlantConfig, got {config!r}")
    duration = check_range("duration_s", duration_s, 2.0, 3600.0, unit="s")
    rate = check_range("rate_hz", rate_hz, 100.0, 1.0e4, unit="Hz")
    control_substeps(rate, config.timestep_s)
    seed = check_seed("seed", seed, allow_none=False, allow_generator=False)
    sensor = Sensor(
        position_noise_std_m=check_range("position_noise_std_m", position_noise_std_m, 0.0, MAX_NOISE_STD_M, unit="m"),
        encoder_resolution_m=check_range("encoder_resolution_m", encoder_resolution_m, 0.0, MAX_RESOLUTION_M, unit="m"),
        seed=seed,
    )
    noise_p = check_range("pressure_noise_std_pa", pressure_noise_std_pa, 0.0, 1.0e5, unit="Pa")
    period = 1.0 / rate
    n = round(duration / period) + 1
    t = np.arange(n) * period
    path = excitation_path(t, band_m, seed)
    pressures = excitation_pressures(config, path)
    controller = PlaybackPressure(
        pressures, dt_s=period, pressure_limits_pa=(config.pressure_min_pa, config.pressure_max_pa), name="excitation"
    )
    x_start = float(path[0])
    traj = run_closed_loop(
        controller,
        Step(amplitude_m=0.0, initial_m=x_start),  # unused by the open-loop law; recorded as xr
        config,
        backend=backend,
        control_rate_hz=rate,
        duration_s=duration,
        x0_m=x_start,
        on_divergence="return",
        sensor=sensor,
    )
    if traj.diverged:
        raise ValueError(
            f"the excitation drove the mass to the safety stop at t={traj.divergence_time_s:.3f} s "
            f"({traj.divergence}); narrow the band"
        )
    rng = np.random.default_rng([seed, 1])  # a stream of its own, independent of the sensor's
    p_log = traj.pressure_pa + noise_p * rng.standard_normal(traj.pressure_pa.size)
    log = RigLog(traj.t_s.copy(), traj.x_measured_m.copy(), p_log)
    return ExcitationRun(log, traj.x_m.copy(), traj.pressure_pa.copy(), path, config)
