"""The scenarios of ``pm-mujoco reproduce``: what is run, at which rate, with which gains.

* the **seed scenarios** (group ``"seed"``, the ideal loop): controllers ``ndobc`` and
  ``ndobc-no-observer`` (both with the ``100hz`` preset), ``pid`` (``PID_GAINS`` around the
  inverse-model feedforward: the fair comparison) and ``pid-plain`` (the same gains around a
  constant bias), against plants ``C``, ``C1`` and ``C2``, on the 15 mm step and the sine
  ``0.015*sin(3t) + 0.015`` m, at 100 Hz;
* the **rig scenarios** (group ``"rig"``): the same four controllers with the ``rig`` preset
  on the rig profile (:data:`pm_mujoco.core.rig_profile.RIG`: position only, 10 um encoder, 5 um noise, a
  one-sample delay, a 10 ms valve lag, the equilibrium start), same plants and references;
* the **100 Hz finding** (group ``"100hz-finding"``): the ``paper`` preset (the seed's
  ``K = 700``, ``Kp = 500``; with and without the observer) at 100 Hz and at 1 kHz on plant C,
  both references;
* the **realistic physics** (group ``"realistic"``): NDOBC, the fair PID and ADRC with the
  ``rig`` preset on the rig profile and the realistic physics profile
  (:mod:`pm_mujoco.core.physics`: regulator, valve, chamber, force hysteresis), same plants and
  references, :data:`REALISTIC_DURATION_S` long at most (one batch of all 18 runs);
* **friction in the controller's model** (group ``"friction"``): NDOBC (``100hz``) and the fair
  PID on the ideal loop with ``friction=True`` (:func:`controllers.presets.make_controller`), plants
  C, C1, C2, the sine; the runs without are the seed scenarios' (``--friction-comp`` is off by
  default, so the paper's results stand).

The controller's model is always set C (:data:`CONTROLLER_MODEL`).
"""

from __future__ import annotations

from dataclasses import dataclass

import controllers.presets as presets
from controllers import Controller
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import Reference, Sine, Step
from pm_mujoco.core.rig_profile import RIG, Rig

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_MODEL",
    "FAST_RATE_HZ",
    "MIXED_GROUPS",
    "PLANTS",
    "PROFILES",
    "REALISTIC_CONTROLLERS",
    "REALISTIC_DURATION_S",
    "REALISTIC_PHYSICS",
    "REFERENCES",
    "SEED_RATE_HZ",
    "STABILITY_REFERENCE_M",
    "T_START_S",
    "Scenario",
    "make_scenario_controller",
    "scenario_gains",
    "scenario_plant",
    "scenario_rig",
    "scenarios",
]

#: Controllers of the seed scenarios (``make_controller`` kinds).
CONTROLLERS = ("ndobc", "ndobc-no-observer", "pid", "pid-plain")
#: The profiles of the comparison: the ideal loop (group ``seed``) and the rig (group ``rig``).
PROFILES = ("ideal", "rig")
#: Plant parameter sets (seed Table 1).
PLANTS = ("C", "C1", "C2")
#: The seed's two references.
REFERENCES: dict[str, Reference] = {"step": Step(amplitude_m=0.015), "sine": Sine()}
#: The seed's control rate ("simulation interval 10 ms") [Hz].
SEED_RATE_HZ = 100.0
#: The fast rate of the 100 Hz finding [Hz].
FAST_RATE_HZ = 1000.0
#: The controller's model (Table 1 set).
CONTROLLER_MODEL = "C"
#: Start of the metrics window [s].
T_START_S = 1.0
#: Constant reference of the stability linearisation [m].
STABILITY_REFERENCE_M = 0.015
#: Controllers of the realistic-physics group (all with the ``rig`` preset).
REALISTIC_CONTROLLERS = ("ndobc", "pid", "adrc")
#: The physics profiles the realistic group can run on: those with a chamber, which replaces the rig's
#: valve lag (the hysteresis alone takes no lag, :mod:`pm_mujoco.core.physics`).
REALISTIC_PHYSICS = ("realistic", "chamber")
#: Longest simulated time of a realistic-physics run [s]: the chamber is stepped in Python at the
#: physics rate, so the group is kept to a few seconds of wall clock (the metrics window
#: ``t >= 1 s`` then holds about two periods of the sine).
REALISTIC_DURATION_S = 5.0
#: Groups whose scenarios of different controllers run as one batch
#: (:class:`controllers.vectorized.MixedLanes`).
MIXED_GROUPS = ("realistic", "friction")


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run of the job.

    Attributes
    ----------
    group : str
        ``"seed"``, ``"rig"``, ``"100hz-finding"``, ``"realistic"`` or ``"friction"``.
    controller : str
        ``make_controller`` kind.
    preset : str or None
        Gain preset; ``None`` for the PIDs in the ideal loop (their one gain set). ``"rig"``
        means the rig profile.
    plant : str
        Table 1 set of the plant.
    reference : str
        ``"step"`` or ``"sine"``.
    rate_hz : float
        Control rate [Hz].
    physics : str
        The plant's physics profile (:data:`pm_mujoco.core.physics.PHYSICS_PROFILES`), ``"seed"``
        but for the realistic group.
    friction : bool
        Friction in the controller's model (the friction group).
    """

    group: str
    controller: str
    preset: str | None
    plant: str
    reference: str
    rate_hz: float
    physics: str = "seed"
    friction: bool = False

    @property
    def id(self) -> str:
        """``controller/preset/plant/reference/rateHz``, then ``/<physics>`` off the seed's physics and
        ``/friction`` with friction in the controller's model."""
        out = f"{self.controller}/{self.preset or '-'}/{self.plant}/{self.reference}/{self.rate_hz:g}Hz"
        return out + (f"/{self.physics}" if self.physics != "seed" else "") + ("/friction" if self.friction else "")

    @property
    def profile(self) -> str:
        """``"rig"`` for the rig preset's runs, else ``"ideal"``."""
        return "rig" if self.preset == "rig" else "ideal"

    def stability_key(self) -> tuple:
        """What the spectral radius depends on (not the reference)."""
        return (self.controller, self.preset, self.plant, self.rate_hz, self.physics, self.friction)

    @property
    def controller_key(self) -> tuple:
        """What the controller depends on: the scenarios of a batch with one key share one controller."""
        return (self.controller, self.preset, self.rate_hz, self.friction)


def scenarios(physics: str = "realistic") -> list[Scenario]:
    """All scenarios in run order: the 24 seed scenarios, the 24 rig scenarios, the 8
    paper-gain runs, the 18 runs of the realistic group (on ``physics``, one of
    :data:`REALISTIC_PHYSICS`), then the 6 runs with friction in the controller's model."""
    if physics not in REALISTIC_PHYSICS:
        names = ", ".join(REALISTIC_PHYSICS)
        raise ParameterError(
            "physics", f"must be one of {names} (the realistic group's profile, with a chamber), got {physics!r}"
        )
    out = []
    for group in ("seed", "rig"):
        for reference in REFERENCES:
            for controller in CONTROLLERS:
                if group == "rig":
                    preset = "rig"
                else:
                    preset = None if controller.startswith("pid") else "100hz"
                for plant in PLANTS:
                    out.append(Scenario(group, controller, preset, plant, reference, SEED_RATE_HZ))
    for reference in REFERENCES:
        for rate in (SEED_RATE_HZ, FAST_RATE_HZ):
            for controller in ("ndobc", "ndobc-no-observer"):
                out.append(Scenario("100hz-finding", controller, "paper", "C", reference, rate))
    for reference in REFERENCES:
        for controller in REALISTIC_CONTROLLERS:
            for plant in PLANTS:
                out.append(Scenario("realistic", controller, "rig", plant, reference, SEED_RATE_HZ, physics=physics))
    for controller, preset in (("ndobc", "100hz"), ("pid", None)):
        for plant in PLANTS:
            out.append(Scenario("friction", controller, preset, plant, "sine", SEED_RATE_HZ, friction=True))
    return out


def scenario_gains(sc: Scenario) -> dict[str, float]:
    """The gains ``sc`` runs with, read from ``controllers.presets`` now (``PID_GAINS`` or the NDOBC preset)."""
    if sc.controller == "adrc":
        from controllers.adrc import ADRC_GAINS

        return dict(presets.ADRC_RIG_GAINS if sc.preset == "rig" else ADRC_GAINS)
    if sc.preset == "rig":
        return presets.rig_gains(sc.controller, friction=sc.friction)
    if sc.controller.startswith("pid"):
        return dict(presets.PID_GAINS)
    return dict(presets.NDOBC_PRESETS[sc.preset])


def scenario_rig(sc: Scenario) -> Rig | None:
    """The rig profile of ``sc`` (:data:`pm_mujoco.core.rig_profile.RIG` for the rig scenarios), else ``None``."""
    return RIG if sc.profile == "rig" else None


def scenario_plant(sc: Scenario, base: PlantConfig) -> PlantConfig:
    """``base`` with the muscle set of ``sc``'s plant."""
    return base.replace(muscle=muscle_set(sc.plant))


def make_scenario_controller(sc: Scenario, config: PlantConfig) -> Controller:
    """A fresh controller of ``sc``: its kind and preset at its rate, model set C, ``config``'s pressure limits."""
    return presets.make_controller(
        sc.controller,
        preset=sc.preset or "100hz",
        rig=scenario_rig(sc),
        control_rate_hz=sc.rate_hz,
        model=muscle_set(CONTROLLER_MODEL),
        pressure_limits_pa=(config.pressure_min_pa, config.pressure_max_pa),
        friction=True if sc.friction else None,
    )
