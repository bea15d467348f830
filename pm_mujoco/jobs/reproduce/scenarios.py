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
  both references.

The controller's model is always set C (:data:`CONTROLLER_MODEL`).
"""

from __future__ import annotations

from dataclasses import dataclass

import controllers.presets as presets
from controllers import Controller
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import Reference, Sine, Step
from pm_mujoco.core.rig_profile import RIG, Rig

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_MODEL",
    "FAST_RATE_HZ",
    "PLANTS",
    "PROFILES",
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


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run of the job.

    Attributes
    ----------
    group : str
        ``"seed"``, ``"rig"`` or ``"100hz-finding"``.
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
    """

    group: str
    controller: str
    preset: str | None
    plant: str
    reference: str
    rate_hz: float

    @property
    def id(self) -> str:
        """``controller/preset/plant/reference/rateHz``."""
        return f"{self.controller}/{self.preset or '-'}/{self.plant}/{self.reference}/{self.rate_hz:g}Hz"

    @property
    def profile(self) -> str:
        """``"rig"`` for the rig preset's runs, else ``"ideal"``."""
        return "rig" if self.preset == "rig" else "ideal"

    def stability_key(self) -> tuple:
        """What the spectral radius depends on (not the reference)."""
        return (self.controller, self.preset, self.plant, self.rate_hz)


def scenarios() -> list[Scenario]:
    """All scenarios in run order: the 24 seed scenarios, the 24 rig scenarios, then the 8
    paper-gain runs."""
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
    return out


def scenario_gains(sc: Scenario) -> dict[str, float]:
    """The gains ``sc`` runs with, read from ``controllers.presets`` now (``PID_GAINS`` or the NDOBC preset)."""
    if sc.preset == "rig":
        return dict(presets.RIG_PRESETS["ndobc" if sc.controller.startswith("ndobc") else "pid"])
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
    )
