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

:class:`PneumaticMuscleEnv` is a ``gymnasium.Env`` around one
``dm_control.rl.control.Environment`` of the suite, made for learning agents: ``step()``
calls the dm_control environment's ``step()`` with the pressure the action stands for and
returns its reward and end of episode unchanged; the observation is the dm_control one scaled
to about unit range (the SI values are in ``info``). ``tests/test_gymnasium_env.py`` checks
the two interfaces step by step.

Spaces
------
* **Action**, by default normalised: ``a`` in [-1, 1] (float64, shape ``(1,)``), 0 at the
  *holding pressure of the reference*: ``P_hold`` = the static pressure that holds the plant's
  mass at the reference position of the current decision (the plant's own coefficients,
  :func:`pm_mujoco.core.force_law.inverse_model_pressure` at rest, clamped to the supply), so
  that ``a = 0`` neither lifts nor drops the mass off the reference. Piecewise linear onto
  the whole supply ``(P_min, P_max)`` (the actuator's ``ctrlrange``, default 0..600 kPa)::

      P = P_hold + a * (P_hold - P_min)   for a <= 0        (-1: P_min)
      P = P_hold + a * (P_max - P_hold)   for a >  0        (+1: P_max)

  (:meth:`PneumaticMuscleEnv.pressure_for_action`, inverse
  :meth:`~PneumaticMuscleEnv.action_for_pressure`). ``normalized_action=False`` takes pascals.
* **Observation**: a ``Dict`` (float64 arrays of shape ``(1,)``; use
  ``gymnasium.wrappers.FlattenObservation`` for a flat vector) of the dm_control task's keys
  and ``tracking_error``, each scaled as ``(value - offset) / scale``
  (:data:`OBSERVATION_SCALES`; ``scale_observations=False`` gives the SI values):

  ========================== ================================ =========== ==========
  key                        value                            offset      scale
  ========================== ================================ =========== ==========
  ``position``               observed ``x`` [m]               0.02 m      0.03 m
  ``velocity``               observed ``xd`` [m/s]            0           0.1 m/s
  ``reference_position``     ``xr`` [m]                       0.02 m      0.03 m
  ``reference_velocity``     ``xrd`` [m/s]                    0           0.1 m/s
  ``reference_acceleration`` ``xrdd`` [m/s^2]                 0           1 m/s^2
  ``pressure``               applied pressure [Pa]            mid-supply  half-supply
  ``tracking_error``         observed ``x - xr`` [m]          0           1 mm
  ``tracking_rms``           running RMS of ``x - xr`` [m]    0           0.1 mm
  ========================== ================================ =========== ==========

  So the slider range (-10, +50) mm and the supply map onto [-1, 1], the seed's sine speeds
  (at most 45 mm/s) onto [-0.45, 0.45], and the tracking error is in millimetres (the reward's
  precision is at 0.02-0.05 mm, :mod:`pm_mujoco.envs.suite.reward`). Each key is a
  ``Box`` with finite bounds, the scaled image of these SI bounds:

  - ``position``: the slider range (-10 mm, +50 mm) widened by :data:`END_STOP_GIVE_M` on
    each side, because the end stops are soft constraints (measured: 8.2 mm past the upper
    stop at 10 m/s under random pressures with the stops left unchecked);
  - ``velocity``: +-:func:`velocity_bound_m_per_s`, an energy bound over the widened range
    (for set C with the default friction 20.6 m/s; measured at most 10.5 m/s);
  - ``reference_position``: the reference band (-8 mm, +48 mm) of :mod:`pm_mujoco.core.references`;
  - ``reference_velocity``, ``reference_acceleration``: the task reference's largest
    magnitude at the control instants of the time limit (times 1 + 1e-9), or 1 m/s and
    1 m/s^2 for a piecewise-constant reference;
  - ``pressure``: the supply range;
  - ``tracking_error``: the position box less the reference band;
  - ``tracking_rms``: 0 to the clip of the running mean square (times 1 + 1e-9),
    :data:`~pm_mujoco.envs.suite.reward.REWARD_RMS_CLIP_M` (0.2 mm).

  An observation outside its box (only possible when the end stops are hit hard, e.g. with
  ``terminate_at_end_stop=False``) is clipped to it and counted in
  ``info["observation_clipped"]``; inside, it is the scaled dm_control value.

``info``
--------
``time_s`` (the time of the observation [s]), ``observation_clipped``, ``observation_si``
(the dm_control observation, SI units, unscaled and unclipped), ``position_m`` (the *true*
position [m], not the rig sensor's), ``tracking_error_m`` (true ``x - xr`` [m], what the
reward is computed from, with its running RMS), ``pressure_command_pa`` (the pressure
commanded for the step just taken, after clamping; at reset the initial one) and
``holding_pressure_pa`` (``P_hold`` of the next decision: what action 0 now stands for).

Episodes and seeds
------------------
``reset(seed=s)`` restarts the dm_control task's random stream with ``random=s``
(:meth:`pm_mujoco.envs.suite.pneumatic_muscle.Tracking.reseed`) without rebuilding the model, so
a seeded Gymnasium episode is the dm_control episode of ``suite.load(task, {"random": s, ...})``
and the same seed gives a bit-identical episode; ``reset()`` without a seed starts the next
episode of the same random stream. An episode ends with ``terminated=True`` at the safety stop
(the mass within 0.5 mm of an end stop; dm_control discount 0) and with ``truncated=True`` at
the time limit.

Task options
------------
Every keyword argument other than ``render_mode``, ``render_size``, ``camera``,
``environment_kwargs``, ``normalized_action`` and ``scale_observations`` goes to the
dm_control task unchanged (``suite.load(task,
task_kwargs=...)``): ``gymnasium.make("pm_mujoco/Sine-v0", plant="C2", time_limit=5.0)``, and
any option a task gains later. ``friction_comp=True`` asks for friction in the controller's model
(:mod:`pm_mujoco.core.friction`): ``env.unwrapped.dm_env.task.controller_friction(kind)`` gives the
friction model to build controller ``kind`` with (``make_controller(kind, friction=...)``).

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
from pm_mujoco.core.force_law import Coefficients, inverse_model_pressure, muscle_curves, muscle_force
from pm_mujoco.core.params import SLIDER_RANGE_M
from pm_mujoco.core.references import REFERENCE_BAND_M
from pm_mujoco.envs import suite
from pm_mujoco.envs.gymnasium_ids import GYMNASIUM_IDS, register_envs
from pm_mujoco.envs.suite.pneumatic_muscle import DEFAULT_TIME_LIMIT_S, OBSERVATION_NAMES, PiecewiseConstant, Tracking
from pm_mujoco.envs.suite.reward import REWARD_RMS_CLIP_M

__all__ = [
    "END_STOP_GIVE_M",
    "GYMNASIUM_IDS",
    "OBSERVATION_KEYS",
    "OBSERVATION_SCALES",
    "PneumaticMuscleEnv",
    "register_envs",
    "velocity_bound_m_per_s",
]

#: How far the mass may be observed past an end stop [m] (the stops are soft constraints).
END_STOP_GIVE_M = 0.015
#: Keys of the observation Dict: the dm_control task's, then ``tracking_error``.
OBSERVATION_KEYS = (*OBSERVATION_NAMES, "tracking_error")
#: ``key -> (offset, scale)`` in SI units: the observation is ``(value - offset) / scale``.
#: ``pressure`` is not listed: it is scaled by the supply, (mid, half-range) of ``ctrlrange``.
OBSERVATION_SCALES = {
    "position": (0.02, 0.03),
    "velocity": (0.0, 0.1),
    "reference_position": (0.02, 0.03),
    "reference_velocity": (0.0, 0.1),
    "reference_acceleration": (0.0, 1.0),
    "tracking_error": (0.0, 1.0e-3),
    "tracking_rms": (0.0, 1.0e-4),
}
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
    normalized_action : bool
        Actions in [-1, 1], 0 at the holding pressure of the reference (default), or pascals.
    scale_observations : bool
        Observations scaled by :data:`OBSERVATION_SCALES` (default), or in SI units.
    **task_kwargs
        The dm_control task's keyword arguments (``plant``, ``time_limit``, ``random``,
        ``reward``, ``friction_comp``, ...).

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
        normalized_action: bool = True,
        scale_observations: bool = True,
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
        for name, value in (("normalized_action", normalized_action), ("scale_observations", scale_observations)):
            if not isinstance(value, bool):
                raise ParameterError(name, f"must be a bool, got {value!r}")
        self._task_name = task
        self._normalized = normalized_action
        self._task_kwargs = {**task_kwargs, "normalized_action": False}  # the task takes pascals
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
        lo, hi = physics.pressure_range()
        self._supply = (float(lo), float(hi))
        self._muscle = physics.config.muscle
        a_lo, a_hi = (-1.0, 1.0) if normalized_action else self._supply
        self.action_space = spaces.Box(low=np.array([a_lo]), high=np.array([a_hi]), dtype=np.float64)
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
            "tracking_rms": (0.0, REWARD_RMS_CLIP_M * (1.0 + _RELATIVE_SLACK)),  # (the sqrt may round up)
        }
        bounds["tracking_error"] = (
            bounds["position"][0] - REFERENCE_BAND_M[1],
            bounds["position"][1] - REFERENCE_BAND_M[0],
        )
        scales = {**OBSERVATION_SCALES, "pressure": (0.5 * (lo + hi), 0.5 * (hi - lo))}
        self._scales = scales if scale_observations else {k: (0.0, 1.0) for k in OBSERVATION_KEYS}
        scaled = {k: tuple(self._scaled(k, b) for b in bounds[k]) for k in OBSERVATION_KEYS}
        self.observation_space = spaces.Dict(
            {
                key: spaces.Box(low=np.array([b[0]]), high=np.array([b[1]]), dtype=np.float64)
                for key, b in ((k, scaled[k]) for k in OBSERVATION_KEYS)
            }
        )
        self._low = {k: scaled[k][0] for k in OBSERVATION_KEYS}
        self._high = {k: scaled[k][1] for k in OBSERVATION_KEYS}

    # -- the dm_control environment --------------------------------------------------------
    def _load(self, random):
        kwargs = {**self._task_kwargs, "random": random}
        return suite.load(self._task_name, task_kwargs=kwargs, environment_kwargs=dict(self._environment_kwargs))

    @property
    def dm_env(self):
        """The wrapped ``dm_control.rl.control.Environment`` (the same one for the env's lifetime)."""
        return self._env

    @property
    def normalized_action(self) -> bool:
        """True if actions are in [-1, 1] about the holding pressure, False for pascals."""
        return self._normalized

    def _scaled(self, key: str, value):
        offset, scale = self._scales[key]
        return (value - offset) / scale

    def _observation(self, observation) -> dict:
        values = {key: np.array(observation[key], dtype=np.float64) for key in OBSERVATION_NAMES}
        values["tracking_error"] = values["position"] - values["reference_position"]
        out = {}
        for key in OBSERVATION_KEYS:
            value = self._scaled(key, values[key])
            lo, hi = self._low[key], self._high[key]
            if not (lo <= value[0] <= hi):
                value = np.clip(value, lo, hi)
                self._clipped += 1
            out[key] = value
        return out

    def _reference_position_m(self) -> float:
        return float(self._time_step.observation["reference_position"][0])

    def holding_pressure_pa(self) -> float:
        """``P_hold`` [Pa]: the pressure that holds the mass at the current decision's reference (clamped)."""
        lo, hi = self._supply
        p = float(inverse_model_pressure(self._muscle, self._reference_position_m(), 0.0, 0.0))
        return min(max(p, lo), hi)

    def pressure_for_action(self, action) -> float:
        """The pressure [Pa] a normalised ``action`` stands for at the current decision (module docstring).

        Raises
        ------
        ValueError
            Before the first reset, or if ``action`` is not one finite number.
        """
        a = self._action_value(action)
        lo, hi = self._supply
        hold = self.holding_pressure_pa()
        a = min(max(a, -1.0), 1.0)
        return hold + a * ((hold - lo) if a <= 0.0 else (hi - hold))

    def action_for_pressure(self, pressure_pa: float) -> float:
        """The normalised action in [-1, 1] that stands for ``pressure_pa`` [Pa] (clamped to the supply) now."""
        p = self._action_value(pressure_pa, name="pressure_pa")
        lo, hi = self._supply
        hold = self.holding_pressure_pa()
        p = min(max(p, lo), hi)
        if p == hold:
            return 0.0
        return (p - hold) / ((hold - lo) if p < hold else (hi - hold))

    def _action_value(self, value, name: str = "action") -> float:
        if self._time_step is None:
            raise ParameterError(name, "the environment has not been reset; call reset() first")
        values = np.asarray(value, dtype=np.float64).reshape(-1)
        if values.size != 1 or not math.isfinite(values[0]):
            raise ParameterError(name, f"must be one finite number, got {value!r}")
        return float(values[0])

    def _info(self) -> dict:
        physics = self._env.physics
        observation = self._time_step.observation
        x = float(physics.position())
        return {
            "time_s": float(self._env.task.time_s),
            "observation_clipped": self._clipped,
            "observation_si": {key: np.array(observation[key], dtype=np.float64) for key in OBSERVATION_NAMES},
            "position_m": x,
            "tracking_error_m": x - self._reference_position_m(),
            "pressure_command_pa": float(physics.data.ctrl[0]),
            "holding_pressure_pa": self.holding_pressure_pa(),
        }

    # -- gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; with ``seed``, the dm_control episode of ``random=seed`` (the model is kept)."""
        super().reset(seed=seed)
        if seed is not None:
            self._env.task.reseed(seed)
        self._clipped = 0
        self._time_step = self._env.reset()
        return self._observation(self._time_step.observation), self._info()

    def step(self, action):
        """Apply ``action`` for one control step (10 ms by default)."""
        if self._time_step is None or self._time_step.last():
            raise ParameterError("action", "the episode has ended (or not begun); call reset() first")
        pressure = self.pressure_for_action(action) if self._normalized else self._action_value(action)
        self._time_step = ts = self._env.step(np.array([pressure]))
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
