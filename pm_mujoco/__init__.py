"""pm-mujoco: a MuJoCo testbed for pneumatic-muscle control (seed paper: NDOBC, 2014)."""

from .errors import DivergenceError
from .force_law import DEFLATING, INFLATING, muscle_force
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


def _register_gymnasium_ids() -> None:
    """Register the Gymnasium ids (pm_mujoco/Step-v0, ...) when gymnasium is installed."""
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        return
    from .gymnasium_env import register_envs

    register_envs()


_register_gymnasium_ids()
