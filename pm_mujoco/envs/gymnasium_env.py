"""Gymnasium environments over the dm_control tasks of :mod:`pm_mujoco.envs.suite`.

``import pm_mujoco`` registers (when gymnasium is installed; :mod:`pm_mujoco.envs.gymnasium_ids`):

============================ ================
id                           dm_control task
============================ ================
``pm_mujoco/Step-v0``        ``step``
``pm_mujoco/Sine-v0``        ``sine``
``pm_mujoco/RandomSteps-v0`` ``random_steps``
``pm_mujoco/Chirp-v0``       ``chirp``
============================ ================

:class:`PneumaticMuscleEnv` is a thin ``gymnasium.Env`` around one
``dm_control.rl.control.Environment`` of the suite: ``step()`` calls the dm_control
environment's ``step()`` and returns its observation, reward and end of episode unchanged, so
the two interfaces give the same numbers step by step (``tests/test_gymnasium_env.py``).

Spaces
------
* **Action**, by default normalised: ``a`` in [-1, 1] (float64, shape ``(1,)``) is the
  pressure ``P = P_min + (a + 1)/2 * (P_max - P_min)`` [Pa], with ``(P_min, P_max)`` the
  supply (the actuator's ``ctrlrange``, default 0..600 kPa): -1 is 0 kPa, 0 is 300 kPa,
  +1 is 600 kPa. ``normalized_action=False`` takes pascals instead.
* **Observation**: a ``Dict`` with the dm_control task's keys and arrays (float64, shape
  ``(1,)``; use ``gymnasium.wrappers.FlattenObservation`` for a flat vector), each a ``Box``
  with finite bounds:

  - ``position``: the slider range (-10 mm, +50 mm) widened by :data:`END_STOP_GIVE_M` on
    each side, because the end stops are soft constraints (measured: 8.2 mm past the upper
    stop at 10 m/s under random pressures with the stops left unchecked);
  - ``velocity``: +-:func:`velocity_bound_m_per_s`, an energy bound over the widened range
    (for set C with the default friction 20.6 m/s; measured at most 10.5 m/s);
  - ``reference_position``: the reference band (-8 mm, +48 mm) of :mod:`pm_mujoco.core.references`;
  - ``reference_velocity``, ``reference_acceleration``: the task reference's largest
    magnitude at the control instants of the time limit (times 1 + 1e-9), or 1 m/s and
    1 m/s^2 for a piecewise-constant reference;
  - ``pressure``: the supply range.

  An observation outside its box (only possible when the end stops are hit hard, e.g. with
  ``terminate_at_end_stop=False``) is clipped to it and counted in
  ``info["observation_clipped"]``; inside, it is the dm_control value bit for bit.

Episodes and seeds
------------------
``reset(seed=s)`` rebuilds the dm_control environment with ``random=s``, so a seeded
Gymnasium episode is the dm_control episode of ``suite.load(task, {"random": s, ...})``;
``reset()`` without a seed starts the next episode of the same random stream. An episode ends
with ``terminated=True`` at the safety stop (the mass within 0.5 mm of an end stop; dm_control
discount 0) and with ``truncated=True`` at the time limit. ``info`` holds ``time_s`` (the time
of the observation [s]) and ``observation_clipped``.

Task options
------------
Every keyword argument other than ``render_mode``, ``render_size``, ``camera`` and
``environment_kwargs`` goes to the dm_control task unchanged (``suite.load(task,
task_kwargs=...)``): ``gymnasium.make("pm_mujoco/Sine-v0", plant="C2", time_limit=5.0)``, and
any option a task gains later.

Rendering
---------
``render_mode="rgb_array"``: ``render()`` returns the rig at the current state
(:class:`pm_mujoco.views.scene.RigView`: the muscle widening with the pressure, the reference as
a ghost, the end stops), ``render_size`` = (width, height) pixels, default (480, 480).
``metadata["render_fps"]`` is the control rate (100 by default).
"""

from __future__ import annotations

import math
from typing import ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import Coefficients, muscle_curves, muscle_force
from pm_mujoco.core.params import SLIDER_RANGE_M
from pm_mujoco.core.references import REFERENCE_BAND_M
from pm_mujoco.envs import suite
from pm_mujoco.envs.gymnasium_ids import GYMNASIUM_IDS, register_envs
from pm_mujoco.envs.suite.pneumatic_muscle import DEFAULT_TIME_LIMIT_S, OBSERVATION_NAMES, PiecewiseConstant, Tracking

__all__ = [
    "END_STOP_GIVE_M",
    "GYMNASIUM_IDS",
    "PneumaticMuscleEnv",
    "register_envs",
    "velocity_bound_m_per_s",
]

#: How far the mass may be observed past an end stop [m] (the stops are soft constraints).
END_STOP_GIVE_M = 0.015
_RELATIVE_SLACK = 1.0e-9
_HORIZON_S = 3600.0  # reference derivatives are bounded over this long when the time limit is infinite


def velocity_bound_m_per_s(physics) -> float:
    """A bound on ``|xd|`` [m/s] over one traversal of the widened slider range, from rest.

    With ``L`` the widened range [m], ``F`` the largest force [N] of muscle, gravity and
    Coulomb friction over the range and the supply, and ``Bn`` [N*s/m] the largest negative
    damping (``-(B0 + B1*P) -`` viscous friction, where positive), ``M*v*dv/dx <= F + Bn*v``
    gives ``v <= Bn*L/M + sqrt((Bn*L/M)^2 + 2*F*L/M)``.
    """
    mass = float(physics.named.model.body_mass["load"])
    g = abs(float(physics.model.opt.gravity[2]))
    if physics.config is not None:  # the hook path zeroes the actuator's gain and bias
        muscle = physics.config.muscle
    else:
        muscle = Coefficients.from_affine(
            physics.named.model.actuator_gainprm["muscle"], physics.named.model.actuator_biasprm["muscle"]
        )
    lo, hi = physics.pressure_range()
    x_lo, x_hi = SLIDER_RANGE_M[0] - END_STOP_GIVE_M, SLIDER_RANGE_M[1] + END_STOP_GIVE_M
    coulomb = float(physics.model.dof_frictionloss[0])
    viscous = float(physics.model.dof_damping[0])
    force = max(abs(muscle_force(muscle, p, x, 0.0)) for x in (x_lo, x_hi) for p in (lo, hi))
    force += mass * g + coulomb
    # -B(P) - viscous: linear in P, extreme at a limit
    neg = max(0.0, *(-muscle_curves(muscle, p)[2] - viscous for p in (lo, hi)))
    span = x_hi - x_lo
    a = neg * span / mass
    return a + math.sqrt(a * a + 2.0 * force * span / mass)


def _reference_bounds(task: Tracking, time_limit_s: float, dt_s: float) -> tuple[float, float]:
    """Largest |xrd| [m/s] and |xrdd| [m/s^2] at the control instants (1 where identically 0)."""
    reference = task.reference
    if isinstance(reference, PiecewiseConstant):
        return 1.0, 1.0
    horizon = time_limit_s if math.isfinite(time_limit_s) else _HORIZON_S
    t = np.arange(math.floor(horizon / dt_s + 1e-9) + 1) * dt_s
    _xr, xrd, xrdd = reference.sample(t)
    out = []
    for values in (xrd, xrdd):
        peak = float(np.max(np.abs(values))) if values.size else 0.0
        out.append(peak * (1.0 + _RELATIVE_SLACK) if peak > 0.0 else 1.0)
    return out[0], out[1]


class PneumaticMuscleEnv(gymnasium.Env):
    """A :mod:`pm_mujoco.envs.suite` task as a ``gymnasium.Env``; see the module docstring.

    Parameters
    ----------
    task : str
        A task of :data:`pm_mujoco.envs.suite.TASK_NAMES`.
    render_mode : {None, "rgb_array"}
    render_size : (int, int)
        (width, height) of rendered frames [pixels].
    camera : str
        MJCF camera of the frames (default ``"rig"``).
    environment_kwargs : dict, optional
        Keyword arguments of ``control.Environment`` (``flat_observation`` is refused: the
        observation is the Dict of the task's keys).
    **task_kwargs
        The dm_control task's keyword arguments (``plant``, ``time_limit``, ``random``,
        ``normalized_action`` (default True here), ...).

    Raises
    ------
    ValueError
        Unknown task or render mode, ``flat_observation``, or an invalid task argument.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 100.0}

    def __init__(
        self,
        task: str = "sine",
        render_mode: str | None = None,
        render_size: tuple[int, int] = (480, 480),
        camera: str = "rig",
        environment_kwargs: dict | None = None,
        **task_kwargs,
    ) -> None:
        if task not in suite.TASK_NAMES:
            raise ParameterError("task", f"must be one of {', '.join(suite.TASK_NAMES)}, got {task!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ParameterError("render_mode", f"must be None or 'rgb_array', got {render_mode!r}")
        environment_kwargs = dict(environment_kwargs or {})
        if environment_kwargs.get("flat_observation"):
            raise ParameterError("environment_kwargs", "flat_observation is not supported (use FlattenObservation)")
        try:
            width, height = render_size
        except (TypeError, ValueError):
            width = height = None
        if not all(isinstance(v, int) and not isinstance(v, bool) and 16 <= v <= 4096 for v in (width, height)):
            raise ParameterError(
                "render_size", f"must be (width, height), integers in [16, 4096] px, got {render_size!r}"
            )
        self._task_name = task
        self._task_kwargs = {"normalized_action": True, **task_kwargs}
        self._environment_kwargs = environment_kwargs
        self.render_mode = render_mode
        self._render_size = (width, height)
        self._camera = camera
        self._view = None
        self._env = self._load(self._task_kwargs.get("random"))
        self._time_step = None
        self._clipped = 0
        physics, dm_task = self._env.physics, self._env.task
        cameras = [physics.model.id2name(i, "camera") for i in range(physics.model.ncam)]
        if camera not in cameras:
            raise ParameterError("camera", f"must be one of {', '.join(cameras)}, got {camera!r}")
        dt = float(self._env.control_timestep())
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / dt}
        spec = self._env.action_spec()
        self.action_space = spaces.Box(
            low=spec.minimum.astype(np.float64), high=spec.maximum.astype(np.float64), dtype=np.float64
        )
        lo, hi = physics.pressure_range()
        v = velocity_bound_m_per_s(physics)
        time_limit = float(self._task_kwargs.get("time_limit", DEFAULT_TIME_LIMIT_S))
        rv, ra = _reference_bounds(dm_task, time_limit, dt)
        bounds = {
            "position": (SLIDER_RANGE_M[0] - END_STOP_GIVE_M, SLIDER_RANGE_M[1] + END_STOP_GIVE_M),
            "velocity": (-v, v),
            "reference_position": REFERENCE_BAND_M,
            "reference_velocity": (-rv, rv),
            "reference_acceleration": (-ra, ra),
            "pressure": (lo, hi),
        }
        self.observation_space = spaces.Dict(
            {
                key: spaces.Box(low=np.array([b[0]]), high=np.array([b[1]]), dtype=np.float64)
                for key, b in ((k, bounds[k]) for k in OBSERVATION_NAMES)
            }
        )
        self._low = {k: bounds[k][0] for k in OBSERVATION_NAMES}
        self._high = {k: bounds[k][1] for k in OBSERVATION_NAMES}

    # -- the dm_control environment --------------------------------------------------------
    def _load(self, random):
        kwargs = {**self._task_kwargs, "random": random}
        return suite.load(self._task_name, task_kwargs=kwargs, environment_kwargs=dict(self._environment_kwargs))

    @property
    def dm_env(self):
        """The wrapped ``dm_control.rl.control.Environment`` (rebuilt by every seeded reset)."""
        return self._env

    def _observation(self, observation) -> dict:
        out = {}
        for key in OBSERVATION_NAMES:
            value = np.array(observation[key], dtype=np.float64)
            lo, hi = self._low[key], self._high[key]
            if not (lo <= value[0] <= hi):
                value = np.clip(value, lo, hi)
                self._clipped += 1
            out[key] = value
        return out

    def _info(self) -> dict:
        return {"time_s": float(self._env.task.time_s), "observation_clipped": self._clipped}

    # -- gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; with ``seed``, the dm_control episode of ``random=seed``."""
        super().reset(seed=seed)
        if seed is not None:
            self._env = self._load(int(seed))
            self._close_view()
        self._clipped = 0
        self._time_step = self._env.reset()
        return self._observation(self._time_step.observation), self._info()

    def step(self, action):
        """Apply ``action`` for one control step (10 ms by default)."""
        if self._time_step is None or self._time_step.last():
            raise ParameterError("action", "the episode has ended (or not begun); call reset() first")
        self._time_step = ts = self._env.step(np.asarray(action, dtype=np.float64))
        last = ts.last()
        terminated = bool(last and ts.discount == 0.0)
        truncated = bool(last and not terminated)
        return self._observation(ts.observation), float(ts.reward), terminated, truncated, self._info()

    def render(self):
        """The rig at the current state, an RGB array ``(height, width, 3)`` (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode (pass render_mode='rgb_array')")
            return None
        from pm_mujoco.views.scene import RigView

        physics = self._env.physics
        if self._view is None:
            width, height = self._render_size
            self._view = RigView(physics.model.ptr, width, height, camera=self._camera)
        xr = float(self._time_step.observation["reference_position"][0]) if self._time_step is not None else math.nan
        return self._view.frame(physics.position(), xr, physics.pressure())

    def _close_view(self) -> None:
        if self._view is not None:
            self._view.close()
            self._view = None

    def close(self) -> None:
        """Free the renderer (safe to call twice)."""
        self._close_view()
