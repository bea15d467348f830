"""Turn any :class:`controllers.Controller` into a dm_control policy (``TimeStep -> action``).

:class:`ControllerPolicy` runs the closed-loop engine's sample
(:func:`pm_mujoco.sim.engine.control_sample`, the same as :func:`pm_mujoco.sim.rollout.run_closed_loop`)
inside a ``control.Environment`` of :mod:`pm_mujoco.envs.suite`: at the ``k``-th decision (time
``t_k = k * dt_s``) the controller sees the observed ``x(t_k)``, ``xd(t_k)`` and the
reference ``xr, xrd, xrdd`` at ``t_k``;
its pressure is clamped to the plant's range exactly as the task will clamp it, the
controller is told that applied pressure (``notify_applied``), and the environment holds
it for the control step. A FIRST time step resets the controller and its clock.

Example
-------
>>> from pm_mujoco import suite
>>> from controllers import make_controller
>>> env = suite.load("sine", task_kwargs={"time_limit": 0.1})
>>> policy = ControllerPolicy.for_environment(make_controller("pid"), env)
>>> time_step = env.reset()
>>> while not time_step.last():
...     time_step = env.step(policy(time_step))
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from controllers import Controller
from pm_mujoco.core.arrays import clip
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import check_finite
from pm_mujoco.envs.suite.pneumatic_muscle import action_from_pressure, pressure_from_action
from pm_mujoco.sim.engine import control_sample, hold_mean_factor, hold_mean_pressure

__all__ = ["OBSERVATION_KEYS", "ControllerPolicy"]

#: Observation keys the policy reads: position [m], velocity [m/s], reference [m, m/s, m/s^2].
OBSERVATION_KEYS = (
    "position",
    "velocity",
    "reference_position",
    "reference_velocity",
    "reference_acceleration",
)


class ControllerPolicy:
    """A controller as a callable ``policy(time_step) -> action`` (shape ``(1,)`` float64).

    Parameters
    ----------
    controller : Controller
        Any of :mod:`controllers`; its ``dt_s`` should equal the environment's control step.
    pressure_range_pa : (float, float)
        The plant's (min, max) pressure [Pa] (the actuator's ``ctrlrange``); default 0..600 kPa.
    normalized_action : bool
        Return actions in [-1, 1] (for environments built with ``normalized_action=True``).
    chamber_pressure : callable, optional
        Reads the chamber pressure now [Pa] (a pressure sensor); needed with a valve lag.
    valve_time_constant_s : float
        The valve's first-order time constant [s] (0: no lag). With a lag the controller is told
        the mean chamber pressure over each hold (:func:`pm_mujoco.sim.engine.hold_mean_pressure`),
        as in :func:`pm_mujoco.sim.rollout.run_closed_loop`. :meth:`for_environment` sets both.
    held_pressure : callable, optional
        With the realistic chamber: reads the mean chamber pressure over the last hold [Pa]
        (:meth:`pm_mujoco.envs.suite.pneumatic_muscle.Physics.held_pressure`); the controller is
        told it before each sample after the first, as the engine does after each hold.
        :meth:`for_environment` sets it.

    Attributes
    ----------
    controller : Controller
    last_command_pa : float
        The controller's latest output [Pa] (before the plant's clamp).
    last_applied_pa : float
        The pressure the environment applies for the latest action [Pa].
    """

    def __init__(
        self,
        controller: Controller,
        *,
        pressure_range_pa: tuple[float, float] = (0.0, 6.0e5),
        normalized_action: bool = False,
        chamber_pressure: Callable[[], float] | None = None,
        valve_time_constant_s: float = 0.0,
        held_pressure: Callable[[], float] | None = None,
    ) -> None:
        if not isinstance(controller, Controller):
            raise ParameterError("controller", f"must be a controllers.Controller, got {controller!r}")
        try:
            lo, hi = pressure_range_pa
        except (TypeError, ValueError):
            raise ParameterError(
                "pressure_range_pa", f"must be a (min, max) pair in Pa, got {pressure_range_pa!r}"
            ) from None
        lo = check_finite("pressure_range_pa[0]", lo)
        hi = check_finite("pressure_range_pa[1]", hi)
        if not hi > lo:
            raise ParameterError("pressure_range_pa", f"max must be > min, got ({lo!r}, {hi!r}) Pa")
        if not isinstance(normalized_action, bool):
            raise ParameterError("normalized_action", f"must be a bool, got {normalized_action!r}")
        tau = check_finite("valve_time_constant_s", valve_time_constant_s)
        if tau < 0.0 or (tau > 0.0 and chamber_pressure is None):
            raise ParameterError(
                "valve_time_constant_s", f"must be >= 0 s, and a valve lag needs `chamber_pressure`, got {tau!r}"
            )
        self._observed = None
        if tau > 0.0:
            factor = hold_mean_factor(tau, controller.dt_s)
            self._observed = lambda p: hold_mean_pressure(chamber_pressure(), p, factor)
        if held_pressure is not None and not callable(held_pressure):
            raise ParameterError("held_pressure", f"must be a callable or None, got {held_pressure!r}")
        self._held = held_pressure
        self.controller = controller
        self._range = (lo, hi)
        self._normalized = normalized_action
        self._k: int | None = None
        self.last_command_pa = math.nan
        self.last_applied_pa = math.nan
        self._action = math.nan

    @classmethod
    def for_environment(cls, controller: Controller, environment) -> ControllerPolicy:
        """A policy matched to a :mod:`pm_mujoco.envs.suite` environment's pressure range and action scaling.

        Raises
        ------
        ValueError
            If the controller's ``dt_s`` differs from the environment's control step.
        """
        dt_env = float(environment.control_timestep())
        if abs(controller.dt_s - dt_env) > 1e-9 * dt_env:
            raise ParameterError(
                "controller",
                f"its dt_s ({controller.dt_s:g} s) must equal the environment's control step ({dt_env:g} s)",
            )
        physics = environment.physics
        lagged = physics.model.na > 0
        return cls(
            controller,
            pressure_range_pa=physics.pressure_range(),
            normalized_action=bool(getattr(environment.task, "normalized_action", False)),
            chamber_pressure=(lambda: float(physics.data.act[0])) if lagged else None,
            valve_time_constant_s=float(physics.model.actuator_dynprm[0, 0]) if lagged else 0.0,
            held_pressure=physics.held_pressure if getattr(physics, "physics_profile", None) is not None else None,
        )

    @property
    def pressure_range_pa(self) -> tuple[float, float]:
        """(min, max) pressure [Pa]."""
        return self._range

    @property
    def normalized_action(self) -> bool:
        """True if actions are in [-1, 1]."""
        return self._normalized

    def reset(self) -> None:
        """Reset the controller and the clock (done automatically at a FIRST time step)."""
        self.controller.reset()
        self._k = 0
        self.last_command_pa = math.nan
        self.last_applied_pa = math.nan

    def __call__(self, time_step) -> np.ndarray:
        """The action for ``time_step``: pressure [Pa] (or normalised), shape ``(1,)``.

        Raises
        ------
        ValueError
            If the observation lacks a key of :data:`OBSERVATION_KEYS` (e.g. with
            ``flat_observation=True``), or the first time step seen is not a FIRST one.
        """
        return self.action(time_step.observation, first=time_step.first())

    def action(self, observation, first: bool) -> np.ndarray:
        """The action for an observation dict (the task's keys), e.g. a Gymnasium env's; shape ``(1,)``.

        ``first`` marks the first observation of an episode (it resets the controller); this is
        what :meth:`__call__` does with a dm_env ``TimeStep``.

        Raises
        ------
        ValueError
            As :meth:`__call__`.
        """
        if first:
            self.reset()
        elif self._k is None:
            raise ParameterError("time_step", "the first time step given to a policy must be a FIRST one")
        obs = observation
        try:
            x, xd, xr, xrd, xrdd = (float(obs[key][0]) for key in OBSERVATION_KEYS)
        except (KeyError, TypeError, IndexError):
            raise ParameterError(
                "time_step",
                f"the observation must hold {', '.join(OBSERVATION_KEYS)} "
                "(a pm_mujoco.envs.suite environment without flat_observation)",
            ) from None
        controller = self.controller
        if not first and self._held is not None:  # the chamber: the pressure that acted over the hold
            controller.notify_applied(self._held())
        t = self._k * controller.dt_s
        p_cmd, p = control_sample(controller, t, x, xd, xr, xrd, xrdd, self._supply, observed=self._observed)
        self._k += 1
        self.last_command_pa = p_cmd
        self.last_applied_pa = p
        return np.array([self._action], dtype=np.float64)

    def _supply(self, p_cmd: float) -> float:
        """What the task will apply for ``p_cmd`` [Pa]: clamped to the range, through the action."""
        p = clip(p_cmd, *self._range)
        if self._normalized:
            self._action = action_from_pressure(p, self._range)
            return pressure_from_action(self._action, self._range)
        self._action = p
        return p
