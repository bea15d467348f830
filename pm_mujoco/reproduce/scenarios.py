"""The scenarios of ``pm-mujoco reproduce``: what is run, at which rate, with which gains.

* the **seed scenarios** (group ``"seed"``): controllers ``ndobc`` and ``ndobc-no-observer``
  (both with the ``100hz`` preset) and ``pid`` (``PID_GAINS``), against plants ``C``, ``C1``
  and ``C2``, on the 15 mm step and the sine ``0.015*sin(3t) + 0.015`` m, at 100 Hz;
* the **100 Hz finding** (group ``"100hz-finding"``): the ``paper`` preset (the seed's
  ``K = 700``, ``Kp = 500``; with and without the observer) at 100 Hz and at 1 kHz on plant C,
  both references.

The controller's model is always set C (:data:`CONTROLLER_MODEL`).
"""

from __future__ import annotations

from dataclasses import dataclass

import controllers.presets as presets
from controllers import Controller

from ..params import PlantConfig, muscle_set
from ..references import Reference, Sine, Step

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_MODEL",
    "FAST_RATE_HZ",
    "PLANTS",
    "REFERENCES",
    "SEED_RATE_HZ",
    "STABILITY_REFERENCE_M",
    "T_START_S",
    "Scenario",
    "make_scenario_controller",
    "scenario_gains",
    "scenario_plant",
    "scenarios",
]

#: Controllers of the seed scenarios (``make_controller`` kinds).
CONTROLLERS = ("ndobc", "ndobc-no-observer", "pid")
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
        ``"seed"`` or ``"100hz-finding"``.
    controller : str
        ``make_controller`` kind.
    preset : str or None
        NDOBC preset; ``None`` for PID.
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

    def stability_key(self) -> tuple:
        """What the spectral radius depends on (not the reference)."""
        return (self.controller, self.preset, self.plant, self.rate_hz)


def scenarios() -> list[Scenario]:
    """All scenarios in run order: the 18 seed scenarios, then the 8 paper-gain runs."""
    out = []
    for reference in REFERENCES:
        for controller in CONTROLLERS:
            preset = None if controller == "pid" else "100hz"
            for plant in PLANTS:
                out.append(Scenario("seed", controller, preset, plant, reference, SEED_RATE_HZ))
    for reference in REFERENCES:
        for rate in (SEED_RATE_HZ, FAST_RATE_HZ):
            for controller in ("ndobc", "ndobc-no-observer"):
                out.append(Scenario("100hz-finding", controller, "paper", "C", reference, rate))
    return out


def scenario_gains(sc: Scenario) -> dict[str, float]:
    """The gains ``sc`` runs with, read from ``controllers.presets`` now (``PID_GAINS`` or the NDOBC preset)."""
    if sc.controller == "pid":
        return dict(presets.PID_GAINS)
    return dict(presets.NDOBC_PRESETS[sc.preset])


def scenario_plant(sc: Scenario, base: PlantConfig) -> PlantConfig:
    """``base`` with the muscle set of ``sc``'s plant."""
    return base.replace(muscle=muscle_set(sc.plant))


def make_scenario_controller(sc: Scenario, config: PlantConfig) -> Controller:
    """A fresh controller of ``sc``: its kind and preset at its rate, model set C, ``config``'s pressure limits."""
    return presets.make_controller(
        sc.controller,
        preset=sc.preset or "100hz",
        control_rate_hz=sc.rate_hz,
        model=muscle_set(CONTROLLER_MODEL),
        pressure_limits_pa=(config.pressure_min_pa, config.pressure_max_pa),
    )
