"""pm-mujoco: a MuJoCo testbed for pneumatic-muscle control (seed paper: NDOBC, 2014).

The package is layered; each subpackage imports only those listed before it:

========================  =================================================================
:mod:`pm_mujoco.core`     parameters, force law, references, metrics, sensing, rig profile
                          (no MuJoCo; :mod:`controllers` builds on this layer only)
:mod:`pm_mujoco.sim`      the MJCF model, the force hook, the plant, the engine, rollouts
:mod:`pm_mujoco.design`   excitation, identification, stability, margins, tuning
:mod:`pm_mujoco.jobs`     resumable jobs: sweep, compare, tune, reproduce
:mod:`pm_mujoco.envs`     the dm_control suite, the Gymnasium ids, controllers as policies
:mod:`pm_mujoco.views`    plot style, figures, offscreen rendering
:mod:`pm_mujoco.cli`      the ``pm-mujoco`` command line
========================  =================================================================

``import pm_mujoco`` loads only the core and registers the Gymnasium ids
(``pm_mujoco/Sine-v0``, ...); the names below that need the simulator (``Plant``,
``build_model``, ``model_path``) are imported on first use.
"""

from __future__ import annotations

import importlib

from pm_mujoco.core.errors import DivergenceError
from pm_mujoco.core.force_law import DEFLATING, INFLATING, muscle_force
from pm_mujoco.core.params import MuscleParams, PlantConfig, corner_params, muscle_set
from pm_mujoco.envs.gymnasium_ids import register_envs as register_gymnasium_ids

__all__ = [
    "DEFLATING",
    "INFLATING",
    "DivergenceError",
    "MuscleParams",
    "Plant",
    "PlantConfig",
    "__version__",
    "build_model",
    "corner_params",
    "model_path",
    "muscle_force",
    "muscle_set",
]
__version__ = "0.1.0"

#: Public names that live in the simulator layer, imported on first access (PEP 562).
_SIMULATOR_NAMES = {
    "Plant": "pm_mujoco.sim.plant",
    "build_model": "pm_mujoco.sim.model",
    "model_path": "pm_mujoco.sim.model",
}


def __getattr__(name: str):
    module = _SIMULATOR_NAMES.get(name)
    if module is None:
        raise AttributeError(f"module 'pm_mujoco' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_SIMULATOR_NAMES))


register_gymnasium_ids()  # pm_mujoco/Step-v0, ... when gymnasium is installed (nothing is built until make)
