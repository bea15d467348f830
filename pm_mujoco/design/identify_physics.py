"""The three-element fit (:mod:`pm_mujoco.design.identify`) on excitation logs of the physics profiles.

The excitation of :mod:`pm_mujoco.design.excite` (1 kHz, seed 0, 5 um noise, 10 um encoder,
500 Pa pressure noise, equilibrium start) is played on set C with a physics profile of
:mod:`pm_mujoco.core.physics`. On a profile with a chamber the command is the regulator's set
point and the log holds what a pressure transducer at the muscle reads: the chamber pressure
over each 1 ms sample (:func:`~pm_mujoco.design.excite.run_excitation` with ``physics``; with
one physics step per sample it is the pressure that acted over it, so
``identify(pressure="hold")`` takes it as it acted). The fit's held-out output-error residual
then says how much of the plant the three-element model explains: the chamber's dynamics are in
the measured pressure, the force hysteresis is not in the model
(``scripts/identify_realistic.py`` prints the table; ``tests/test_identify_realistic.py`` pins it).
"""

from __future__ import annotations

from pm_mujoco.core.hysteresis import HysteresisParams
from pm_mujoco.core.params import PlantConfig
from pm_mujoco.core.physics import RealisticPhysics
from pm_mujoco.design.excite import run_excitation
from pm_mujoco.design.identify import IdentifyResult, identify

__all__ = ["PHYSICS_CASES", "excitation_log", "fit_on_physics"]

#: The profiles compared: a label and the ``physics`` option of each.
PHYSICS_CASES = {
    "seed": "seed",
    "chamber only": "chamber",
    "realistic (chamber + 12 N hysteresis)": "realistic",
    "chamber + 24 N hysteresis": RealisticPhysics(hysteresis=HysteresisParams(width_n=24.0)),
}


def excitation_log(physics, duration_s: float = 30.0, config: PlantConfig | None = None):
    """The 1 kHz excitation log [SI] of ``config`` (default set C) on the physics profile ``physics``,
    ``duration_s`` [s] long (:func:`pm_mujoco.design.excite.run_excitation`)."""
    return run_excitation(PlantConfig() if config is None else config, duration_s=duration_s, physics=physics).log


def fit_on_physics(physics, duration_s: float = 30.0, config: PlantConfig | None = None) -> IdentifyResult:
    """:func:`~pm_mujoco.design.identify.identify` (``pressure="hold"``) of :func:`excitation_log`."""
    return identify(excitation_log(physics, duration_s, config), pressure="hold")
