"""The Gymnasium ids of the package, registered by ``import pm_mujoco`` (when gymnasium is installed).

Registration only records the entry point :class:`pm_mujoco.envs.gymnasium_env.PneumaticMuscleEnv`;
nothing is built or imported until ``gymnasium.make``. (Gymnasium 1.x no longer reads the
``gymnasium.envs`` entry-point group, so the ids are registered on import.)
"""

from __future__ import annotations

__all__ = ["ENTRY_POINT", "GYMNASIUM_IDS", "register_envs"]

#: Gymnasium id -> dm_control task name of :mod:`pm_mujoco.envs.suite`.
GYMNASIUM_IDS = {
    "pm_mujoco/Step-v0": "step",
    "pm_mujoco/Sine-v0": "sine",
    "pm_mujoco/RandomSteps-v0": "random_steps",
    "pm_mujoco/Chirp-v0": "chirp",
}
ENTRY_POINT = "pm_mujoco.envs.gymnasium_env:PneumaticMuscleEnv"


def register_envs() -> bool:
    """Register :data:`GYMNASIUM_IDS` with gymnasium (idempotent); False if gymnasium is not installed."""
    try:
        import gymnasium
    except ImportError:
        return False
    registry = gymnasium.envs.registration.registry
    for env_id, task in GYMNASIUM_IDS.items():
        if env_id not in registry:
            gymnasium.register(id=env_id, entry_point=ENTRY_POINT, kwargs={"task": task}, nondeterministic=False)
    return True
