"""Physics profiles of the plant: the seed's, and a realistic chamber with hysteresis. No MuJoCo import.

``"seed"`` (the default)
    The seed's model: the commanded pressure acts on the muscle at once (or through
    ``PlantConfig.valve_time_constant_s``, a first-order lag).
``"realistic"``
    :class:`RealisticPhysics`: the command is the set point of a pressure regulator that
    fills and vents a chamber through an ISO 6358 valve (:mod:`pm_mujoco.core.chamber`), and
    the muscle force has a rate-independent hysteresis (:mod:`pm_mujoco.core.hysteresis`).
``"chamber"``
    The regulator, valve and chamber alone (no force hysteresis).
``"hysteresis"``
    The force hysteresis alone: the muscle gets the commanded pressure at once, as on the
    seed's physics, and the hysteresis operators follow it.

Stepping (:class:`ChamberLanes`)
--------------------------------
The chamber state lives beside MuJoCo's, one value per lane (floats or arrays), and is
stepped by the simulator once per physics step ``dt``:

1. :meth:`ChamberLanes.before_step`: the regulator's opening from the chamber pressure
   (held over the step); the muscle gets the chamber's gauge pressure and the hysteretic
   force, both held over the step (a zero-order hold at the physics rate);
2. MuJoCo takes one step of the mechanics;
3. :meth:`ChamberLanes.after_step`: one RK4 step of the chamber pressure along the muscle's
   path over the step (the cubic Hermite curve through the states at its two ends), then
   the hysteresis operators move to the new pressure.

So the equations are: mechanics with the force ``F(P_k) - K(P_k)*x - B(P_k)*xd + h_k`` on
``[t_k, t_k + dt)``, the chamber ``dp/dt`` of :func:`~pm_mujoco.core.chamber.pressure_rate_pa_per_s`
with the opening ``u_k`` and the continuous ``x(t)``; ``P_k``, ``u_k``, ``h_k`` taken at ``t_k``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pm_mujoco.core import chamber as _chamber
from pm_mujoco.core import hysteresis as _hysteresis
from pm_mujoco.core.chamber import ChamberParams
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.hysteresis import HysteresisParams

__all__ = ["PHYSICS_PROFILES", "ChamberLanes", "RealisticPhysics", "physics_profile"]

#: The names of the physics profiles: the one list every ``physics`` option and ``--physics`` flag takes.
PHYSICS_PROFILES = ("seed", "realistic", "chamber", "hysteresis")


@dataclass(frozen=True)
class RealisticPhysics:
    """The realistic profile's parts.

    Attributes
    ----------
    chamber : ChamberParams or None
        Valve, chamber and regulator (default :class:`~pm_mujoco.core.chamber.ChamberParams`);
        ``None`` for the hysteresis alone (the muscle gets the command at once).
    hysteresis : HysteresisParams or None
        The force hysteresis; ``None`` for the chamber alone.
    """

    chamber: ChamberParams | None = field(default_factory=ChamberParams)
    hysteresis: HysteresisParams | None = field(default_factory=HysteresisParams)

    def __post_init__(self) -> None:
        if self.chamber is not None and not isinstance(self.chamber, ChamberParams):
            raise ParameterError("chamber", f"must be a ChamberParams or None, got {self.chamber!r}")
        if self.hysteresis is not None and not isinstance(self.hysteresis, HysteresisParams):
            raise ParameterError("hysteresis", f"must be a HysteresisParams or None, got {self.hysteresis!r}")
        if self.chamber is None and self.hysteresis is None:
            raise ParameterError("chamber", "and hysteresis cannot both be None (that is the seed's physics)")

    @property
    def replaces_valve_lag(self) -> bool:
        """Whether the profile has a chamber, which replaces a first-order valve lag
        (``PlantConfig.valve_time_constant_s``, the rig's included); the hysteresis alone takes none."""
        return self.chamber is not None

    @property
    def name(self) -> str:
        """``"realistic"`` (both parts), ``"chamber"`` or ``"hysteresis"`` (one part)."""
        if self.chamber is None:
            return "hysteresis"
        return "realistic" if self.hysteresis is not None else "chamber"

    def describe(self) -> dict:
        """The profile as plain data (for run metadata)."""
        import dataclasses

        c, h = self.chamber, self.hysteresis
        return {
            "physics": self.name,
            "chamber": None if c is None else dataclasses.asdict(c),
            "hysteresis": None if h is None else dataclasses.asdict(h),
        }


def physics_profile(physics) -> RealisticPhysics | None:
    """Resolve a ``physics`` option: ``"seed"`` or ``None`` -> ``None``; ``"realistic"`` -> the defaults;
    ``"chamber"``, ``"hysteresis"`` -> the defaults of that part alone.

    A :class:`RealisticPhysics` is returned unchanged; anything else raises ``ValueError``
    naming ``physics``.
    """
    if physics is None or physics == "seed":
        return None
    if physics == "realistic":
        return RealisticPhysics()
    if physics == "chamber":
        return RealisticPhysics(hysteresis=None)
    if physics == "hysteresis":
        return RealisticPhysics(chamber=None)
    if isinstance(physics, RealisticPhysics):
        return physics
    names = ", ".join(PHYSICS_PROFILES)
    raise ParameterError("physics", f"must be one of {names} or a RealisticPhysics, got {physics!r}")


class ChamberLanes:
    """The chamber, regulator and hysteresis state of 1 lane (floats) or N lanes (arrays).

    Parameters
    ----------
    physics : RealisticPhysics
    dt_s : float
        The physics step [s].
    """

    def __init__(self, physics: RealisticPhysics, dt_s: float) -> None:
        self.physics = physics
        #: No chamber (the hysteresis alone): the pressure is the command at once.
        self.instant = physics.chamber is None
        self.params = ChamberParams() if self.instant else physics.chamber  # the atmosphere's pressure
        self.hysteresis = physics.hysteresis
        self.dt_s = float(dt_s)
        self.pressure_pa = self.params.atmosphere_pa  # absolute
        self.integral = 0.0
        self.command_pa = 0.0  # gauge
        self.opening = 0.0
        self.h_state: tuple = ()
        self.hysteresis_n = 0.0
        self._hold_sum_pa = 0.0
        self._hold_steps = 0

    def reset(self, pressure_gauge_pa) -> None:
        """Chamber at ``pressure_gauge_pa`` [Pa gauge] (float or array), command equal, regulator at rest."""
        params = self.params
        self.pressure_pa = params.atmosphere_pa + pressure_gauge_pa
        self.command_pa = pressure_gauge_pa + 0.0
        self.integral = 0.0 * pressure_gauge_pa
        self.opening = 0.0 * pressure_gauge_pa
        if self.hysteresis is not None:
            self.h_state = _hysteresis.initial_state(self.hysteresis, pressure_gauge_pa)
            self.hysteresis_n = 0.0 * pressure_gauge_pa
        else:
            self.hysteresis_n = 0.0 * pressure_gauge_pa
        self.begin_hold()

    @property
    def gauge_pa(self):
        """The chamber's gauge pressure now [Pa]."""
        return self.pressure_pa - self.params.atmosphere_pa

    def begin_hold(self) -> None:
        """Start a control hold: :attr:`hold_mean_gauge_pa` averages the physics steps from here on."""
        self._hold_sum_pa = 0.0
        self._hold_steps = 0

    @property
    def hold_mean_gauge_pa(self):
        """The mean gauge pressure [Pa] that acted on the muscle over the physics steps since
        :meth:`begin_hold` (each step's held pressure, equally weighted); the chamber's gauge
        pressure now if no step was taken.

        This is what a pressure transducer at the muscle, averaged over a control sample, reads:
        the pressure the observers are told had acted during the last hold.
        """
        if self._hold_steps == 0:
            return self.gauge_pa
        return self._hold_sum_pa / self._hold_steps

    def before_step(self) -> tuple:
        """Start a physics step: the regulator's opening; returns ``(gauge pressure [Pa], hysteresis force [N])``
        that act on the muscle over the step."""
        if self.instant:
            self.pressure_pa = self.params.atmosphere_pa + self.command_pa
            if self.hysteresis is not None:
                self._move_hysteresis()
        else:
            self.opening, self.integral = _chamber.regulator_opening(
                self.params, self.command_pa, self.pressure_pa, self.integral, self.dt_s
            )
        gauge = self.pressure_pa - self.params.atmosphere_pa
        self._hold_sum_pa = self._hold_sum_pa + gauge
        self._hold_steps += 1
        return gauge, self.hysteresis_n

    def after_step(self, x0_m, xd0_m_per_s, x1_m, xd1_m_per_s) -> None:
        """End a physics step: RK4 of the chamber along the muscle's path, then the hysteresis update.

        Without a chamber the pressure stays the command's (it moved in :meth:`before_step`)."""
        if self.instant:
            return
        path = _chamber.hermite_path(x0_m, xd0_m_per_s, x1_m, xd1_m_per_s, self.dt_s)
        self.pressure_pa = _chamber.step_pressure_on_path(self.params, self.pressure_pa, self.opening, path, self.dt_s)
        if self.hysteresis is not None:
            self._move_hysteresis()

    def _move_hysteresis(self) -> None:
        """The hysteresis operators move to the chamber's pressure now."""
        gauge = self.pressure_pa - self.params.atmosphere_pa
        self.h_state = _hysteresis.update_state(self.hysteresis, self.h_state, gauge)
        self.hysteresis_n = _hysteresis.hysteresis_force_n(self.hysteresis, self.h_state, gauge)
