"""The rig profile: what a real pneumatic-muscle rig adds to the ideal simulated loop.

The ideal loop (the design card, :data:`IDEAL`) gives the controller MuJoCo's exact state and
applies its pressure at once, and starts at rest at ``x0`` with the valve at its lower limit.
A real rig differs in five composable ways, each a field of :class:`Rig`:

- **position only**: no velocity sensor. The velocity a controller receives is the backward
  difference of the measured position (:mod:`pm_mujoco.core.sensing`); estimator-based
  controllers ignore it and estimate the velocity themselves;
- **an encoder** of resolution ``encoder_resolution_m`` and white **position noise** of
  standard deviation ``position_noise_std_m``, seeded by ``sensor_seed``;
- a **transport delay** of ``delay_samples`` whole control samples on the position;
- **chamber dynamics**: a first-order lag of the muscle pressure behind the valve command,
  time constant ``valve_time_constant_s``. The chamber pressure is measured (a pressure
  transducer at the muscle, read at every sample without delay): observers are told the mean
  chamber pressure over each hold (:func:`pm_mujoco.sim.engine.hold_mean_pressure`);
- a **physically consistent start** (``equilibrium_start``): at rest at the static
  equilibrium of the initial pressure, valve state included. The rig holds ``x0`` on the
  controller's model: the initial pressure is the model's holding pressure at ``x0``, and
  the plant starts where that pressure balances its own weight (``x0`` itself when the
  plant is the model). The ideal profile keeps the seed's start (at rest at ``x0`` with the
  valve at 0 Pa), so the design card's results do not change.

:data:`RIG` is the profile of a typical laboratory rig; the CLI's ``--rig`` selects it and
each knob (``--noise``, ``--encoder``, ``--delay``, ``--valve-lag``, ``--sensor-seed``)
overrides one field of whichever profile is in force (:func:`add_rig_arguments`,
:func:`rig_from_args`).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import equilibrium_position, muscle_curves
from pm_mujoco.core.params import SLIDER_RANGE_M, MuscleParams, PlantConfig, check_range
from pm_mujoco.core.sensing import Sensor

__all__ = [
    "IDEAL",
    "MAX_VALVE_LAG_S",
    "RIG",
    "Rig",
    "add_rig_arguments",
    "check_rig",
    "equilibrium_position_m",
    "resting_position_m",
    "rig_flags_given",
    "rig_from_args",
    "task_rig",
]

#: Largest accepted valve time constant [s].
MAX_VALVE_LAG_S = 0.2


@dataclass(frozen=True)
class Rig:
    """A sensing, actuation and start profile of the closed loop (see the module docstring).

    Attributes
    ----------
    position_only : bool
        No velocity sensor: the velocity given to the controller is differenced from the
        measured position.
    position_noise_std_m : float
        White Gaussian position noise [m], in [0, 1e-3].
    encoder_resolution_m : float
        Encoder quantisation step [m], in [0, 1e-3]; 0 means none.
    delay_samples : int
        Transport delay of the position [control samples], in [0, 10].
    valve_time_constant_s : float
        First-order chamber-pressure lag [s], in [0, 0.2]; 0 means instant.
    sensor_seed : int
        Seed of the position noise (>= 0).
    equilibrium_start : bool
        Start at rest at the static equilibrium of the model's holding pressure at ``x0``.
    """

    position_only: bool = False
    position_noise_std_m: float = 0.0
    encoder_resolution_m: float = 0.0
    delay_samples: int = 0
    valve_time_constant_s: float = 0.0
    sensor_seed: int = 0
    equilibrium_start: bool = False

    def __post_init__(self) -> None:
        for name in ("position_only", "equilibrium_start"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(name, f"must be a bool, got {getattr(self, name)!r}")
        # the sensor's fields are checked (and normalised to floats) by the Sensor they make up
        sensor = Sensor(
            position_noise_std_m=self.position_noise_std_m,
            encoder_resolution_m=self.encoder_resolution_m,
            delay_samples=self.delay_samples,
        )
        object.__setattr__(self, "position_noise_std_m", sensor.position_noise_std_m)
        object.__setattr__(self, "encoder_resolution_m", sensor.encoder_resolution_m)
        object.__setattr__(
            self,
            "valve_time_constant_s",
            check_range("valve_time_constant_s", self.valve_time_constant_s, 0.0, MAX_VALVE_LAG_S, unit="s"),
        )
        if isinstance(self.sensor_seed, bool) or not isinstance(self.sensor_seed, int) or self.sensor_seed < 0:
            raise ParameterError("sensor_seed", f"must be an integer >= 0, got {self.sensor_seed!r}")

    # -- derived -------------------------------------------------------------------------
    @property
    def is_ideal(self) -> bool:
        """True for the ideal loop: exact state, instant pressure, the seed's start (any noise seed)."""
        return self.replace(sensor_seed=0) == IDEAL

    @property
    def senses_exactly(self) -> bool:
        """True if the controller gets MuJoCo's exact state."""
        return self.sensor().is_exact

    def sensor(self) -> Sensor:
        """The :class:`~pm_mujoco.core.sensing.Sensor` of this profile."""
        return Sensor(
            position_noise_std_m=self.position_noise_std_m,
            encoder_resolution_m=self.encoder_resolution_m,
            delay_samples=self.delay_samples,
            velocity="difference" if self.position_only else "auto",
            seed=self.sensor_seed,
        )

    def plant_config(self, config: PlantConfig) -> PlantConfig:
        """``config`` with this profile's valve lag (the config's own lag if the profile has none)."""
        if self.valve_time_constant_s > 0.0:
            return config.replace(valve_time_constant_s=self.valve_time_constant_s)
        return config

    def start(self, config: PlantConfig, model: MuscleParams, x0_m: float) -> tuple[float, float | None]:
        """Initial position [m] and pressure [Pa] of a run of ``config`` that should start at ``x0_m``.

        Returns ``(x0_m, None)`` (the seed's start: the valve at its lower limit) unless
        :attr:`equilibrium_start`; then ``(x_eq, p0)``: ``p0`` is the controller model's
        holding pressure at ``x0_m`` (clamped to the supply), ``x_eq`` where ``p0`` holds the
        plant at rest without friction (:func:`resting_position_m`: on an end stop when the
        plant's equilibrium lies beyond it, as a real mass would rest there).
        """
        if not self.equilibrium_start:
            return x0_m, None
        p0 = min(max(model.holding_pressure_pa(x0_m), config.pressure_min_pa), config.pressure_max_pa)
        return resting_position_m(config.muscle, p0), p0

    def describe(self) -> str:
        """One line, e.g. ``"position only, noise 5 um, encoder 10 um, delay 1 sample, valve lag 10 ms, ..."``."""
        if self.is_ideal:
            return "ideal (exact state, instant pressure)"
        parts = ["position only"] if self.position_only else []
        sensed = self.sensor().describe()
        if sensed != "exact":
            parts.append(sensed.replace(", velocity differenced", ""))
        if self.valve_time_constant_s:
            parts.append(f"valve lag {self.valve_time_constant_s * 1e3:g} ms")
        if self.equilibrium_start:
            parts.append("equilibrium start")
        return ", ".join(parts)

    def as_dict(self) -> dict:
        """The fields, for JSON and manifests."""
        return {
            "position_only": self.position_only,
            "position_noise_std_m": self.position_noise_std_m,
            "encoder_resolution_m": self.encoder_resolution_m,
            "delay_samples": self.delay_samples,
            "valve_time_constant_s": self.valve_time_constant_s,
            "sensor_seed": self.sensor_seed,
            "equilibrium_start": self.equilibrium_start,
        }

    def replace(self, **changes) -> Rig:
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)


#: The ideal loop of the design card: exact MuJoCo state, instant pressure, the seed's start.
IDEAL = Rig()

#: A typical laboratory rig: position only, a 10 um encoder, 5 um noise, a one-sample delay,
#: a 10 ms chamber lag, and a start at rest at equilibrium.
RIG = Rig(
    position_only=True,
    position_noise_std_m=5.0e-6,
    encoder_resolution_m=1.0e-5,
    delay_samples=1,
    valve_time_constant_s=0.010,
    sensor_seed=0,
    equilibrium_start=True,
)


def equilibrium_position_m(muscle: MuscleParams, pressure_pa: float) -> float:
    """Where ``pressure_pa`` holds ``muscle``'s mass at rest without friction [m].

    ``F(P) - K(P)*x - M*g = 0``, so ``x = (F(P) - M*g)/K(P)``.

    Raises
    ------
    ValueError
        If ``K(P) <= 0`` (no stable equilibrium) or the position is outside the slider range.
    """
    x = equilibrium_position(muscle, pressure_pa)
    if math.isnan(x):
        stiffness = muscle_curves(muscle, pressure_pa)[1]
        raise ParameterError(
            "pressure_pa", f"K(P) = {stiffness:g} N/m <= 0 at {pressure_pa:g} Pa, no static equilibrium"
        )
    lo, hi = SLIDER_RANGE_M
    if not lo < x < hi or not math.isfinite(x):
        raise ParameterError(
            "pressure_pa",
            f"the equilibrium at {pressure_pa:g} Pa is x = {x:g} m, outside the slider range [{lo:g}, {hi:g}] m",
        )
    return x


def resting_position_m(muscle: MuscleParams, pressure_pa: float) -> float:
    """Where ``pressure_pa`` leaves ``muscle``'s mass at rest without friction [m]: its static
    equilibrium (:func:`equilibrium_position_m`) inside the slider range, else the end stop it
    presses on (the lower one if the equilibrium is below the range, the upper one if above or
    if ``K(P) <= 0`` and the net static force ``F(P) - M*g`` lifts the mass)."""
    lo, hi = SLIDER_RANGE_M
    x = equilibrium_position(muscle, pressure_pa)
    if math.isnan(x):  # no stable equilibrium: the mass goes where the net force at x = 0 pushes it
        force = muscle_curves(muscle, pressure_pa)[0] - muscle.weight_n
        return hi if force > 0.0 else lo
    return min(max(float(x), lo), hi)


def check_rig(rig, sensor=None) -> Rig | None:
    """``rig`` checked as a run's ``rig=`` argument (``None`` passes).

    Raises
    ------
    ValueError
        If ``rig`` is not a :class:`Rig`, or a ``sensor`` is given beside a rig that senses.
    """
    if rig is None:
        return None
    if not isinstance(rig, Rig):
        raise ParameterError("rig", f"must be a pm_mujoco.core.rig_profile.Rig or None, got {rig!r}")
    if sensor is not None and not rig.senses_exactly:
        raise ParameterError("sensor", "the rig profile already describes the sensing; give one of them")
    return rig


def add_rig_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--rig`` and one flag per knob of :class:`Rig` to ``parser``."""
    group = parser.add_argument_group("rig profile (default: the ideal loop)")
    group.add_argument(
        "--rig",
        action="store_true",
        help="a typical rig: position only, 10 um encoder, 5 um noise, 1-sample delay, 10 ms valve lag, "
        "equilibrium start; each flag below overrides one of these",
    )
    group.add_argument("--noise", type=float, metavar="M", help="position noise standard deviation [m] (rig 5e-6)")
    group.add_argument("--encoder", type=float, metavar="M", help="encoder resolution [m] (rig 1e-5)")
    group.add_argument("--delay", type=int, metavar="N", help="position delay [control samples] (rig 1)")
    group.add_argument("--valve-lag", type=float, metavar="S", help="chamber-pressure time constant [s] (rig 0.010)")
    group.add_argument("--sensor-seed", type=int, metavar="N", help="seed of the position noise (default 0)")


def rig_flags_given(args: argparse.Namespace) -> bool:
    """True if any flag of :func:`add_rig_arguments` was given (a knob set to 0 counts)."""
    return bool(getattr(args, "rig", False)) or any(getattr(args, dest, None) is not None for dest in _FLAGS)


def rig_from_args(args: argparse.Namespace) -> Rig:
    """The :class:`Rig` that :func:`add_rig_arguments`' flags describe.

    The base is :data:`RIG` with ``--rig``, else :data:`IDEAL`; each given knob overrides its
    field. A position sensor knob (noise, encoder or delay) on the ideal base makes it
    position only (a rig without a velocity sensor).
    """
    base = RIG if getattr(args, "rig", False) else IDEAL
    changes: dict = {}
    for dest, field_name in _FLAGS.items():
        value = getattr(args, dest, None)
        if value is not None:
            changes[field_name] = value
    if base is IDEAL and any(k in changes for k in ("position_noise_std_m", "encoder_resolution_m", "delay_samples")):
        changes["position_only"] = True
    try:
        return base.replace(**changes)
    except ValueError as exc:  # name the flag, not the field
        message = str(exc)
        for dest, field_name in _FLAGS.items():
            message = message.replace(f"Parameter `{field_name}`", "--" + dest.replace("_", "-"))
        raise ValueError(message) from None


#: argparse dest of each knob's flag -> the Rig field it sets.
_FLAGS = {
    "noise": "position_noise_std_m",
    "encoder": "encoder_resolution_m",
    "delay": "delay_samples",
    "valve_lag": "valve_time_constant_s",
    "sensor_seed": "sensor_seed",
}


def task_rig(value) -> Rig:
    """A task keyword ``rig``: a :class:`Rig`, ``"rig"`` (:data:`RIG`), ``"ideal"`` or ``None`` (:data:`IDEAL`).

    Raises
    ------
    ValueError
        For anything else.
    """
    if value is None or value == "ideal":
        return IDEAL
    if value == "rig":
        return RIG
    if isinstance(value, Rig):
        return value
    raise ParameterError("rig", f"must be a Rig, 'rig', 'ideal' or None, got {value!r}")
