"""An identification experiment on the simulated rig: an open-loop excitation pressure and its log.

The pressure signal is the static holding pressure of a position path (the pressure that would
hold the mass at ``xc(t)``, :meth:`~pm_mujoco.core.params.MuscleParams.holding_pressure_pa`), where
the path is the sum of two seeded multisines inside a position band (default 2..38 mm):

* a slow one, 10 components log-spaced over 0.1..2 Hz, 60 % of the half band: it visits
  both ends of the band (and of the pressure range) nearly quasi-statically, which fixes
  ``F(P)`` and ``K(P)``;
* a fast one, 12 components log-spaced over 3..20 Hz (around the mass's resonance,
  7-14 Hz), 40 % of the half band: it makes velocity and acceleration, which fix ``B(P)``
  and the Coulomb level.

The path is faded in over the first second from the band's middle, where the mass starts at
rest. The signal is played open loop (:class:`controllers.playback.PlaybackPressure`) through
the project's closed loop (:func:`pm_mujoco.sim.rollout.run_closed_loop`), so the plant is the
MuJoCo rig with its friction, supply clamp and end stops; the safety stop ends the run if the
mass reaches an end stop. The log has the position seen through a
:class:`~pm_mujoco.core.sensing.Sensor` (Gaussian noise, then an encoder's quantisation, then an
optional delay) and the pressure acting on the muscle plus seeded Gaussian noise.

**On the rig profile** (``valve_time_constant_s``, ``position_delay_s``; ``excite --rig`` takes
:data:`~pm_mujoco.core.rig_profile.RIG`'s 10 ms lag and 10 ms delay, docs/decisions.md, decision 25):

* the excitation pressure is the **valve command**; the muscle sees the chamber pressure, a
  first-order lag of it. The loop records the command (``Trajectory.pressure_pa``), so the
  logged pressure is the chamber pressure at each sample, the exact solution of the lag over
  each held command (:func:`chamber_pressure_pa`, which MuJoCo's chamber state follows to
  rounding), plus the pressure noise: what a transducer at the muscle reads, without delay.
  It varies continuously: identify such a log with ``pressure="linear"``;
* the position is **delayed** by ``position_delay_s`` (a whole number of log samples): the
  log's position at ``t`` is the reading taken at ``t - position_delay_s`` (the first reading
  before that). :data:`RIG`'s delay is one sample of the 100 Hz control loop, 10 ms, so
  ``excite --rig`` delays the position by 10 ms (10 samples at 1 kHz) against the pressure;
  :func:`pm_mujoco.design.identify.identify` takes a known delay (``position_delay_s``);
* the run starts at rest at the static equilibrium of the first pressure, chamber included
  (:meth:`pm_mujoco.core.rig_profile.Rig.start` on the plant's own muscle).

**On the realistic physics profile** (``physics="realistic"``, :mod:`pm_mujoco.core.physics`) the
excitation pressure is the pressure regulator's set point, and the logged pressure is the
chamber pressure a transducer at the muscle reads, averaged over each log period (the
pressure the loop tells its controller after each hold), plus the pressure noise: at 1 kHz,
one physics step per sample, it is the pressure that acted over the sample, so
``identify(pressure="hold")`` takes it as it acted. It replaces any valve lag.

The holding pressure is taken from the simulated muscle itself: on a real rig the same
curve is measured by a slow pressure ramp (docs/identify.md). The static map needs
``K(P) > 0`` over the band (an open-loop stable muscle); otherwise the run is refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

from controllers.playback import PlaybackPressure
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import holding_pressure, muscle_curves
from pm_mujoco.core.params import SLIDER_RANGE_M, PlantConfig, check_range, check_seed
from pm_mujoco.core.physics import physics_profile
from pm_mujoco.core.references import Step
from pm_mujoco.core.rig_profile import RIG, Rig
from pm_mujoco.core.sensing import MAX_DELAY_SAMPLES
from pm_mujoco.design.logs import RigLog
from pm_mujoco.sim.rollout import Trajectory, control_substeps, run_closed_loop

__all__ = [
    "DEFAULT_BAND_M",
    "RIG_CONTROL_RATE_HZ",
    "RIG_POSITION_DELAY_S",
    "RIG_VALVE_LAG_S",
    "ExcitationPath",
    "ExcitationRun",
    "chamber_pressure_pa",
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
#: The control rate :data:`~pm_mujoco.core.rig_profile.RIG`'s delay is counted in [Hz] (the closed loop's default).
RIG_CONTROL_RATE_HZ = 100.0
#: The position delay of ``excite --rig`` [s]: :data:`RIG`'s delay in time, 1 sample at 100 Hz.
RIG_POSITION_DELAY_S = RIG.delay_samples / RIG_CONTROL_RATE_HZ
#: The chamber lag of ``excite --rig`` [s] (:data:`RIG`'s).
RIG_VALVE_LAG_S = RIG.valve_time_constant_s


@dataclass(frozen=True)
class ExcitationRun:
    """An excitation experiment: the log a rig would record, and the truth behind it.

    Attributes
    ----------
    log : RigLog
        Time [s], measured position [m] (delayed by ``position_delay_s``), measured chamber
        pressure [Pa].
    x_true_m, p_true_pa : ndarray
        The true position (not delayed) [m] and the pressure acting on the muscle (the
        chamber pressure; the command without a valve lag) [Pa] at the same samples.
    path_m : ndarray
        The position path the pressure was made from [m].
    config : PlantConfig
        The simulated rig (with the valve lag the run used).
    p_command_pa : ndarray
        The valve command at the samples, after the supply clamp [Pa].
    position_delay_s : float
        The delay of the logged position [s].
    trajectory : Trajectory
        The closed-loop record of the run.
    """

    log: RigLog
    x_true_m: np.ndarray
    p_true_pa: np.ndarray
    path_m: np.ndarray
    config: PlantConfig
    p_command_pa: np.ndarray = field(default=None, repr=False)
    position_delay_s: float = 0.0
    trajectory: Trajectory = field(default=None, repr=False)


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
        raise ParameterError("band_m", f"must be a (low, high) pair in m, got {band_m!r}") from None
    low_stop, high_stop = SLIDER_RANGE_M
    lo = check_range("band_m[0]", lo, low_stop + 0.005, high_stop - 0.005, unit="m")
    hi = check_range("band_m[1]", hi, low_stop + 0.005, high_stop - 0.005, unit="m")
    if hi - lo < 0.002:
        raise ParameterError("band_m", f"high must exceed low by at least 0.002 m, got ({lo!r}, {hi!r}) m")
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
    p = holding_pressure(m, x)
    if np.any(np.isnan(p)):
        raise ParameterError("band_m", "the muscle has no holding pressure at some point of the band")
    stiffness = muscle_curves(m, p)[1]
    worst = int(np.argmin(stiffness))
    if stiffness[worst] <= 0.0:
        raise ParameterError(
            "band_m",
            f"the muscle's stiffness K(P) = {stiffness[worst]:.4g} N/m <= 0 at the holding "
            f"pressure {p[worst]:.6g} Pa of x = {x[worst]:.4g} m: an open-loop excitation would run away; "
            "narrow the band",
        )
    lo, hi = config.pressure_min_pa, config.pressure_max_pa
    if p.min() < lo or p.max() > hi:
        raise ParameterError(
            "band_m",
            f"the holding pressures {p.min():.6g}..{p.max():.6g} Pa leave the supply "
            f"limits {lo:g}..{hi:g} Pa; narrow the band",
        )
    return p


def chamber_pressure_pa(command_pa, period_s: float, valve_time_constant_s: float, p0_pa: float) -> np.ndarray:
    """The chamber pressure at the samples [Pa] of a first-order valve driven by a held command.

    ``tau*dPc/dt = u_k - Pc`` over ``[t_k, t_k + T)``, solved exactly:
    ``Pc_{k+1} = u_k + (Pc_k - u_k)*exp(-T/tau)``, ``Pc_0 = p0_pa``; without a lag
    (``tau = 0``) the chamber pressure is the command.

    Parameters
    ----------
    command_pa : array_like
        The held commands ``u_k`` [Pa].
    period_s : float
        Hold ``T`` [s], > 0.
    valve_time_constant_s : float
        ``tau`` [s], >= 0.
    p0_pa : float
        The chamber pressure at the first sample [Pa].
    """
    u = np.asarray(command_pa, dtype=float)
    period = check_range("period_s", period_s, 0.0, np.inf, low_open=True, unit="s")
    tau = check_range("valve_time_constant_s", valve_time_constant_s, 0.0, np.inf, unit="s")
    if tau == 0.0:
        return u.copy()
    a = np.exp(-period / tau)
    return lfilter([0.0, 1.0 - a], [1.0, -a], u, zi=[float(p0_pa)])[0]


class _Listening(PlaybackPressure):
    """The excitation, keeping every pressure the loop tells it (``told``)."""

    def reset(self) -> None:
        super().reset()
        self.told: list[float] = []

    def notify_applied(self, pressure_pa: float) -> None:
        super().notify_applied(pressure_pa)
        self.told.append(float(pressure_pa))


def _delay_samples(position_delay_s: float, period_s: float) -> int:
    """``position_delay_s`` as whole log samples (at most :data:`MAX_DELAY_SAMPLES`)."""
    delay = check_range("position_delay_s", position_delay_s, 0.0, MAX_DELAY_SAMPLES * period_s, unit="s")
    d = round(delay / period_s)
    if abs(delay - d * period_s) > 1e-9 * period_s:
        raise ParameterError(
            "position_delay_s", f"must be a whole number of log periods (1/rate_hz = {period_s:g} s), got {delay!r} s"
        )
    return d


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
    valve_time_constant_s: float = 0.0,
    position_delay_s: float = 0.0,
    backend: str = "native",
    physics="seed",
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
    valve_time_constant_s : float
        Chamber lag behind the valve command [s], in [0, 0.2] (:class:`~pm_mujoco.core.rig_profile.Rig`'s
        range); 0 keeps ``config``'s own lag (none by default). With a lag the logged pressure
        is the chamber pressure (the module docstring).
    position_delay_s : float
        Delay of the logged position behind the pressure [s]: a whole number of log periods,
        at most 10 of them (0.01 s at 1 kHz).
    backend : {"native", "hook"}
        Force path (``"hook"`` for a muscle with separate deflation damping).
    physics : {"seed", "realistic"} or RealisticPhysics
        The physics profile (module docstring); default the seed's.

    Raises
    ------
    ValueError
        A bad input, a muscle the band cannot be held on open loop, or a run that reached an
        end stop (the message gives the time).
    """
    config = config or PlantConfig()
    if not isinstance(config, PlantConfig):
        raise ParameterError("config", f"must be a PlantConfig, got {config!r}")
    duration = check_range("duration_s", duration_s, 2.0, 3600.0, unit="s")
    rate = check_range("rate_hz", rate_hz, 100.0, 1.0e4, unit="Hz")
    control_substeps(rate, config.timestep_s)
    seed = check_seed("seed", seed, allow_none=False, allow_generator=False)
    period = 1.0 / rate
    # the rig profile of the run: its sensor (noise, encoder, delay), valve lag and start
    rig = Rig(
        position_only=True,
        position_noise_std_m=position_noise_std_m,
        encoder_resolution_m=encoder_resolution_m,
        delay_samples=_delay_samples(position_delay_s, period),
        valve_time_constant_s=valve_time_constant_s,
        sensor_seed=seed,
        equilibrium_start=True,
    )
    config = rig.plant_config(config)
    noise_p = check_range("pressure_noise_std_pa", pressure_noise_std_pa, 0.0, 1.0e5, unit="Pa")
    n = round(duration / period) + 1
    t = np.arange(n) * period
    path = excitation_path(t, band_m, seed)
    pressures = excitation_pressures(config, path)
    profile = physics_profile(physics)
    if profile is not None and profile.replaces_valve_lag:
        config = config.replace(valve_time_constant_s=0.0)  # the chamber replaces the lag
    controller = _Listening(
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
        controller_model=config.muscle,  # the start: at rest where the first pressure holds the plant
        rig=rig,
        physics=profile,
    )
    if traj.diverged:
        raise ValueError(
            f"the excitation drove the mass to the safety stop at t={traj.divergence_time_s:.3f} s "
            f"({traj.divergence}); narrow the band"
        )
    _, p0 = rig.start(config, config.muscle, x_start)
    if profile is None:
        # the loop records the valve command; the muscle (and a transducer at it) sees the chamber
        chamber = chamber_pressure_pa(traj.pressure_pa, period, config.valve_time_constant_s, p0)
    else:  # told at each sample: the set point, then after the hold the chamber pressure that acted
        held = np.array(controller.told[1::2])
        chamber = np.append(held, held[-1]) if held.size else traj.pressure_pa.copy()
    rng = np.random.default_rng([seed, 1])  # a stream of its own, independent of the sensor's
    p_log = chamber + noise_p * rng.standard_normal(chamber.size)
    log = RigLog(traj.t_s.copy(), traj.x_measured_m.copy(), p_log)
    return ExcitationRun(
        log,
        traj.x_m.copy(),
        chamber,
        path,
        config,
        p_command_pa=traj.pressure_pa.copy(),
        position_delay_s=rig.delay_samples * period,
        trajectory=traj,
    )
