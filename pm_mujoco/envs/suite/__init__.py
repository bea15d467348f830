"""dm_control suite tasks for the pneumatic muscle, in the style of ``dm_control.suite``.

One domain, ``pneumatic_muscle`` (:mod:`pm_mujoco.envs.suite.pneumatic_muscle`), with the
tasks ``step``, ``sine``, ``random_steps`` and ``chirp``. dm_control's own ``suite.load``
only knows its built-in domains, so load them here::

    from pm_mujoco.envs import suite
    env = suite.load("random_steps", task_kwargs={"random": 0, "plant": "C1"})
    time_step = env.reset()
    while not time_step.last():
        time_step = env.step([2.0e5])  # pressure [Pa]

Observations, actions, reward and task keyword arguments are documented in
:mod:`pm_mujoco.envs.suite.pneumatic_muscle` and :class:`~pm_mujoco.envs.suite.pneumatic_muscle.Tracking`.
"""

from __future__ import annotations

from dm_control.rl import control

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.envs.suite import pneumatic_muscle

__all__ = ["ALL_TASKS", "DOMAIN_NAME", "SUITE", "TASK_NAMES", "load", "pneumatic_muscle"]

DOMAIN_NAME = pneumatic_muscle.DOMAIN_NAME
#: The registry: task name -> factory ``(time_limit, random, environment_kwargs, **task_kwargs)``.
SUITE = pneumatic_muscle.SUITE
#: Task names, in registration order.
TASK_NAMES = tuple(SUITE)
#: ``(domain, task)`` pairs, as ``dm_control.suite.ALL_TASKS``.
ALL_TASKS = tuple((DOMAIN_NAME, name) for name in TASK_NAMES)


def load(
    task_name: str, task_kwargs: dict | None = None, environment_kwargs: dict | None = None
) -> control.Environment:
    """Build a task of the ``pneumatic_muscle`` domain as a ``control.Environment``.

    Parameters
    ----------
    task_name : str
        One of :data:`TASK_NAMES` (``"pneumatic_muscle/<task>"`` is accepted too).
    task_kwargs : dict, optional
        Keyword arguments of the task factory: ``time_limit`` [s], ``random``, ``plant``,
        ``scales``, ``coulomb_friction_n``, ``viscous_friction_ns_per_m``, ``backend``,
        ``normalized_action``, ``terminate_at_end_stop``, ``reward``, ``pressure_rate_weight``,
        ``rig``, ``gains_file``.
    environment_kwargs : dict, optional
        Keyword arguments of ``control.Environment`` (e.g. ``flat_observation``).

    Returns
    -------
    dm_control.rl.control.Environment

    Raises
    ------
    ValueError
        Unknown task (the message lists the valid ones) or an invalid task argument.
    """
    name = task_name
    if isinstance(name, str) and name.startswith(DOMAIN_NAME + "/"):
        name = name[len(DOMAIN_NAME) + 1 :]
    if name not in SUITE:
        raise ParameterError("task_name", f"unknown task {task_name!r}; valid tasks: {', '.join(TASK_NAMES)}")
    kwargs = dict(task_kwargs or {})
    if environment_kwargs is not None:
        kwargs["environment_kwargs"] = environment_kwargs
    return SUITE[name](**kwargs)
