"""pm-mujoco: a MuJoCo testbed for pneumatic-muscle control (seed paper: NDOBC, 2014)."""

from .errors import DivergenceError
from .force_law import DEFLATING, INFLATING, muscle_force
from .gymnasium_ids import register_envs as register_gymnasium_ids
from .model import build_model, model_path
from .params import MuscleParams, PlantConfig, corner_params, muscle_set
from .plant import Plant

__all__ = [
    "DEFLATING",
    "INFLATING",
    "DivergenceError",
    "MuscleParams",
    "Plant",
    "PlantConfig",
    "build_model",
    "corner_params",
    "model_path",
    "muscle_force",
    "muscle_set",
]
__version__ = "0.1.0"


register_gymnasium_ids()  # pm_mujoco/Step-v0, ... when gymnasium is installed (nothing is built until make)
