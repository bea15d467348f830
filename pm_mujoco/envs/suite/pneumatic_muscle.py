"""Pneumatic-muscle domain: a muscle lifts a mass on a vertical slider (seed paper, Fig. 1b).

dm_control suite style: constants, the :data:`SUITE` registry, one factory per task, a
:class:`Physics` subclass with named accessors and the :class:`Tracking` task. Load a task
with :func:`pm_mujoco.envs.suite.load` (dm_control's own ``suite.load`` only knows its built-in
domains)::

    from pm_mujoco.envs import suite
    env = suite.load("sine", task_kwargs={"plant": "C2", "random": 0})

Every episode starts at rest at ``x = 0`` with the pressure at its lower limit; the agent
commands the muscle pressure once per control step (10 ms, 10 physics steps of RK4 at
1 ms, a zero-order hold) for ``time_limit`` (default 10 s, 1000 steps).

Tasks
-----
``step``
    The seed's 15 mm step at ``t = 0``.
``sine``
    The seed's ``xr = 0.015*sin(3t) + 0.015`` m.
``random_steps``
    Targets drawn uniformly in [2 mm, 45 mm] but at most 15 mm from the previous one (the
    first from the start at 0 mm), each held 1 to 2.5 s (uniform), from the task's ``random``
    (a seed gives the same targets every time; each episode draws anew). Larger jumps
    saturate the pressure where the fitted K(P) < 0 (above 263 kPa) and overshoot into the
    end stops with every shipped controller: the bound keeps the task trackable.
``chirp``
    10 mm about 15 mm, the frequency sweeping linearly 0.1 -> 2 Hz over the time limit.

Task keyword arguments (all tasks)
----------------------------------
``time_limit`` : float, default 10 s
``random`` : int, ``numpy.random.RandomState`` or None
``plant`` : {"C", "C1", "C2"}, a muscle file path, MuscleParams or PlantConfig, default "C"
    The plant's coefficient set (seed Table 1; C1 = 0.9*C, C2 = 1.1*C), a muscle JSON file
    (:mod:`pm_mujoco.core.muscle_files`), or the full plant.
``scales`` : dict, optional
    Per-coefficient factors applied on top, e.g. ``{"K0": 1.1, "B1": 0.9}``
    (see :meth:`pm_mujoco.core.params.MuscleParams.scaled`).
``coulomb_friction_n``, ``viscous_friction_ns_per_m`` : float, optional
    Friction overrides [N], [N*s/m] (defaults of :class:`~pm_mujoco.core.params.PlantConfig`:
    2 N, 5 N*s/m).
``backend`` : {"native", "hook"}, default "native"
    Force path (:mod:`pm_mujoco.sim.model`): MuJoCo's affine actuator, or the Python force hook.
``normalized_action`` : bool, default False
    Action in [-1, 1] mapped linearly onto the pressure range (for learning agents).
``terminate_at_end_stop`` : bool, default True
    End the episode (discount 0) when the mass comes within 0.5 mm of an end stop, the
    safety stop of :func:`pm_mujoco.sim.rollout.run_closed_loop`.
``reward`` : {"running_rms", "two_scale", "legacy"}, default "running_rms"
    The per-step reward (see Reward below); ``"two_scale"`` pays on the error now only, and
    ``"legacy"`` is the single 0.5 mm tolerance of pm-mujoco 0.1.
``pressure_rate_weight`` : float in [0, 1], default 0
    Weight of the pressure-rate penalty (see Reward below).
``rig`` : :class:`pm_mujoco.core.rig_profile.Rig`, ``"rig"`` or ``"ideal"``, optional
    The rig profile (:mod:`pm_mujoco.core.rig_profile`; default the ideal loop). Its valve lag goes into
    the plant; with its equilibrium start every episode starts at rest where set C's holding
    pressure at 0 mm balances the plant, valve at that pressure; its sensor gives the
    observations ``position`` and ``velocity`` (one seeded stream per episode, read once per
    control step); the reward and the termination use the true position.
``physics`` : {"seed", "realistic"} or RealisticPhysics, default "seed"
    The physics profile (:mod:`pm_mujoco.core.physics`): ``"realistic"`` makes the action the
    set point of a pressure regulator filling and venting a chamber through an ISO 6358 valve,
    and adds the muscle force's hysteresis; it replaces the valve lag (a rig's included). The
    ``pressure`` observation is then the chamber pressure.
``gains_file`` : str, Path or sequence of them, optional
    Gains files of ``pm-mujoco tune`` (:mod:`pm_mujoco.design.gains_file`), validated when the task
    is built; ``env.task.controller_gains(kind)`` gives a controller kind's gains from them
    (``None`` for a kind no file serves), for the agent to build its controller with, as
    ``pm-mujoco compare --gains`` does.
``friction_comp`` : bool or :class:`pm_mujoco.core.friction.FrictionModel`, default False
    Friction in the controller's model (:mod:`pm_mujoco.core.friction`; ``True``: set C's plant
    friction, 2 N and 5 N*s/m). The plant does not change; ``env.task.controller_friction(kind)``
    gives the friction model for controller ``kind`` (``None`` when off or for a kind without a
    model along the reference), for the agent to build its controller with, as
    ``pm-mujoco compare --friction-comp`` does.

Reward
------
Per step, in [0, 1] (a 10 s episode returns at most 1000), of the true tracking error after
the step; :mod:`pm_mujoco.envs.suite.reward` states the three rewards and why. The default,
``reward="running_rms"``, adds a wide term of the error (it guides from far away), a narrow
term of the error (it pays at once for precision) and a narrow term of the error's running RMS
over ~0.3 s (it separates sub-millimetre controllers: on the sine, plant C, NDOBC's return is
8.5 % of the maximum above the fair PID's). The task observes that running RMS
(``tracking_rms``), so the reward is a function of what the agent sees.
"""

from __future__ import annotations

import bisect
import collections
import itertools
import math
from dataclasses import dataclass
from typing import ClassVar

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers
from dm_env import specs

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import Coefficients, muscle_force
from pm_mujoco.core.params import MuscleParams, PlantConfig, check_range, check_seed, muscle_set
from pm_mujoco.core.physics import ChamberLanes, RealisticPhysics, physics_profile
from pm_mujoco.core.references import Chirp, Reference, Sine, Step
from pm_mujoco.envs.suite.reward import (
    REWARDS,
    RunningMeanSquare,
    check_reward,
    pressure_rate_factor,
    tracking_reward,
)
from pm_mujoco.sim.hook import MuscleForceHook, callback_free
from pm_mujoco.sim.model import BACKENDS, build_model
from pm_mujoco.sim.rollout import END_STOP_MARGIN_M

__all__ = [
    "CONTROL_TIMESTEP_S",
    "DEFAULT_TIME_LIMIT_S",
    "DOMAIN_NAME",
    "OBSERVATION_NAMES",
    "RANDOM_STEP_DWELL_S",
    "RANDOM_STEP_MAX_JUMP_M",
    "RANDOM_STEP_RANGE_M",
    "SUITE",
    "Physics",
    "PiecewiseConstant",
    "RandomSteps",
    "Tracking",
    "action_from_pressure",
    "chirp",
    "make_plant_config",
    "pressure_from_action",
    "random_steps",
    "sine",
    "step",
]

DOMAIN_NAME = "pneumatic_muscle"
#: Episode length [s].
DEFAULT_TIME_LIMIT_S = 10.0
#: Interval between agent actions [s] (100 Hz; 10 physics steps of 1 ms).
CONTROL_TIMESTEP_S = 0.01
#: Range of the ``random_steps`` targets [m].
RANDOM_STEP_RANGE_M = (0.002, 0.045)
#: Largest jump between consecutive ``random_steps`` targets (and from the start at 0) [m].
RANDOM_STEP_MAX_JUMP_M = 0.015
#: Range of the time each ``random_steps`` target is held [s].
RANDOM_STEP_DWELL_S = (1.0, 2.5)
#: Horizon over which ``random_steps`` draws targets when the time limit is infinite [s].
_RANDOM_STEP_HORIZON_S = 3600.0

#: Observation keys, in order.
OBSERVATION_NAMES = (
    "position",
    "velocity",
    "reference_position",
    "reference_velocity",
    "reference_acceleration",
    "pressure",
    "tracking_rms",
)

SUITE = containers.TaggedTasks()


# -- plant ---------------------------------------------------------------------------------
def make_plant_config(
    plant: str | MuscleParams | PlantConfig = "C",
    scales: dict[str, float] | None = None,
    coulomb_friction_n: float | None = None,
    viscous_friction_ns_per_m: float | None = None,
) -> PlantConfig:
    """The :class:`~pm_mujoco.core.params.PlantConfig` chosen by the task keyword arguments.

    Parameters
    ----------
    plant : {"C", "C1", "C2"}, str, MuscleParams or PlantConfig
        A seed Table 1 set by name, the path of a muscle JSON file
        (:mod:`pm_mujoco.core.muscle_files`; its friction is used unless overridden), a
        coefficient set, or a full plant.
    scales : dict of str to float, optional
        Per-coefficient (or group ``F``/``K``/``B``) factors applied to the coefficients.
    coulomb_friction_n, viscous_friction_ns_per_m : float, optional
        Friction overrides [N], [N*s/m].

    Returns
    -------
    PlantConfig
    """
    if isinstance(plant, PlantConfig):
        config = plant
    elif isinstance(plant, MuscleParams):
        config = PlantConfig(muscle=plant)
    elif isinstance(plant, str):
        from pm_mujoco.core.muscle_files import resolve_muscle  # a set name or a muscle file (with its friction)

        try:
            config = resolve_muscle(plant).plant_config()
        except ValueError as exc:
            raise ParameterError("plant", f"{exc}") from None
    else:
        raise ParameterError("plant", f"must be 'C', 'C1', 'C2', a MuscleParams or a PlantConfig, got {plant!r}")
    changes: dict = {}
    if scales:
        if not isinstance(scales, dict):
            raise ParameterError("scales", f"must be a dict of coefficient factors, got {scales!r}")
        changes["muscle"] = config.muscle.scaled(**scales)
    if coulomb_friction_n is not None:
        changes["coulomb_friction_n"] = coulomb_friction_n
    if viscous_friction_ns_per_m is not None:
        changes["viscous_friction_ns_per_m"] = viscous_friction_ns_per_m
    return config.replace(**changes) if changes else config


class Physics(dm_mujoco.Physics):
    """Physics of the pneumatic-muscle rig, with named accessors in SI units.

    Build it with :meth:`from_config`. On the ``"hook"`` force path the muscle force comes
    from a :class:`~pm_mujoco.sim.hook.MuscleForceHook` bound to this physics' ``mujoco.MjData``:
    the process-global ``mjcb_control`` is installed only for the duration of each
    :meth:`step` and :meth:`forward` (under the hook's lock), so several physics in one
    process never see each other's force. The hook's pressure is always this physics'
    ``ctrl`` (clamped to the actuator's ``ctrlrange``), read at every :meth:`step`; the
    inflation/deflation damping mode follows the sign of each change of it.
    """

    _config: PlantConfig | None = None
    _backend: str = "native"
    _hook: MuscleForceHook | None = None
    _chamber: ChamberLanes | None = None

    @classmethod
    def from_config(cls, config: PlantConfig | None = None, backend: str = "native", physics=None) -> Physics:
        """Compile :func:`pm_mujoco.sim.model.build_model` for ``config`` and wrap it.

        Parameters
        ----------
        config : PlantConfig, optional
            The plant (default ``PlantConfig()``).
        backend : {"native", "hook"}
            Force path.
        physics : {"seed", "realistic"} or RealisticPhysics, optional
            The physics profile (:func:`pm_mujoco.core.physics.physics_profile`; default the
            seed's). With the realistic one the pressure command is the set point of the
            chamber's regulator, stepped once per physics step as in :mod:`pm_mujoco.sim.engine`;
            it replaces any valve lag of ``config``.
        """
        config = PlantConfig() if config is None else config
        if not isinstance(config, PlantConfig):
            raise ParameterError("config", f"must be a PlantConfig, got {type(config).__name__}")
        if backend not in BACKENDS:
            raise ParameterError("backend", f"must be one of {', '.join(BACKENDS)}, got {backend!r}")
        profile = physics_profile(physics)
        if profile is not None and profile.replaces_valve_lag:
            config = config.replace(valve_time_constant_s=0.0)  # the chamber replaces the lag
        model = cls.from_model(wrapper.MjModel(build_model(config, backend)))
        model._attach(config, backend, profile)
        return model

    def _attach(self, config: PlantConfig, backend: str, profile: RealisticPhysics | None = None) -> None:
        self._config = config
        self._backend = backend
        self._chamber = None if profile is None else ChamberLanes(profile, config.timestep_s)
        if self._chamber is not None:
            self._chamber.reset(self.commanded_pressure())
        if backend == "hook":
            # The callback receives the raw mujoco objects: bind the hook to those.
            self._hook = MuscleForceHook(self.model.ptr, self.data.ptr, config)
            self._hook.reset(self.commanded_pressure())
        else:
            self._hook = None

    @property
    def config(self) -> PlantConfig | None:
        """The plant this physics was built from (``None`` unless built by :meth:`from_config`)."""
        return self._config

    @property
    def backend(self) -> str:
        """Force path: ``"native"`` or ``"hook"``."""
        return self._backend

    @property
    def physics_profile(self) -> RealisticPhysics | None:
        """The realistic profile's parts, or ``None`` on the seed's physics."""
        return None if self._chamber is None else self._chamber.physics

    # -- stepping ----------------------------------------------------------------------
    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps holding the current ``ctrl`` (the pressure [Pa]).

        With a chamber the command is the regulator's set point, and ``ctrl`` carries the
        chamber pressure, held over each physics step (:mod:`pm_mujoco.core.physics`)."""
        chamber = self._chamber
        if chamber is None:
            self._step(nstep)
            return
        ctrl, qpos, qvel = self.data.ctrl, self.data.qpos, self.data.qvel
        xfrc = self.data.xfrc_applied
        load = self.model.body("load").id
        chamber.begin_hold()
        for _ in range(nstep):
            gauge, h = chamber.before_step()
            ctrl[0] = gauge
            xfrc[load, 2] = h
            x0, xd0 = float(qpos[0]), float(qvel[0])
            self._step(1)
            chamber.after_step(x0, xd0, float(qpos[0]), float(qvel[0]))
        ctrl[0] = chamber.gauge_pa

    def _step(self, nstep: int) -> None:
        hook = self._hook
        if hook is None:
            with callback_free():  # refused while a hook plant steps in another thread
                super().step(nstep)
            return
        hook.set_command(float(self.data.ctrl[0]))
        with hook.installed():
            if self.legacy_step and self.model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4:
                # dm_control's legacy step begins with mj_step2, reusing the force that the
                # previous step's closing mj_step1 computed with the *previous* pressure:
                # recompute it for the new one (docs/design.md, "Decisions").
                hook(self.model.ptr, self.data.ptr)
            super().step(nstep)

    def forward(self) -> None:
        """``mj_forward``, with the muscle-force hook installed on the hook path."""
        if self._hook is None:
            with callback_free():
                super().forward()
            return
        with self._hook.installed():
            super().forward()

    def reset(self, keyframe_id: int | None = None) -> None:
        """Reset the simulation; the hook forgets its damping mode."""
        super().reset(keyframe_id)
        if self._chamber is not None:
            self._chamber.reset(float(self.data.ctrl[0]))
        if self._hook is not None:
            self._hook.reset(self.commanded_pressure())

    def after_reset(self) -> None:
        """Called after an episode's initial state is set: the hook (and the chamber, at rest at
        the commanded pressure) starts from its ``ctrl``."""
        if self._chamber is not None:
            self._chamber.reset(float(self.data.ctrl[0]))
        if self._hook is not None:
            self._hook.reset(self.commanded_pressure())
        super().after_reset()

    def copy(self, share_model: bool = False) -> Physics:
        """A copy with its own data (and its own hook on the hook path)."""
        new = super().copy(share_model=share_model)
        if self._config is not None:
            new._attach(self._config, self._backend, self.physics_profile)
            if self._chamber is not None:
                new._chamber.__dict__.update(self._chamber.__dict__)  # floats and tuples: a copy
            if self._hook is not None:
                new._hook.mode = self._hook.mode
                new._hook.commanded_pa = self._hook.commanded_pa
        return new

    def __getstate__(self):
        return (self.data, self._config, self._backend, self._chamber)

    def __setstate__(self, state) -> None:
        data, config, backend, chamber = state
        super().__setstate__(data)
        if config is not None:
            self._attach(config, backend, None if chamber is None else chamber.physics)
            if chamber is not None:
                self._chamber.__dict__.update(chamber.__dict__)

    # -- commands --------------------------------------------------------------------------
    def pressure_range(self) -> tuple[float, float]:
        """(min, max) pressure the actuator accepts [Pa]: its ``ctrlrange``."""
        lo, hi = self.named.model.actuator_ctrlrange["muscle"]
        return float(lo), float(hi)

    def set_pressure(self, pressure_pa: float) -> float:
        """Command a gauge pressure [Pa], clamped to :meth:`pressure_range`; returns it clamped."""
        p = float(pressure_pa)
        if not math.isfinite(p):
            raise ParameterError("pressure_pa", f"must be finite, got {p!r}")
        lo, hi = self.pressure_range()
        p = min(max(p, lo), hi)
        if self._chamber is not None:
            self._chamber.command_pa = p
        else:
            self.named.data.ctrl["muscle"] = p
        return p

    # -- measurements -----------------------------------------------------------------------
    def position(self) -> float:
        """Muscle contraction ``x`` [m], positive up (the slider joint's position)."""
        return float(self.named.data.qpos["slider"][0])

    def velocity(self) -> float:
        """Contraction velocity ``xd`` [m/s]."""
        return float(self.named.data.qvel["slider"][0])

    def commanded_pressure(self) -> float:
        """The held pressure command [Pa], clamped to :meth:`pressure_range` (with a chamber: its set point)."""
        lo, hi = self.pressure_range()
        command = self._chamber.command_pa if self._chamber is not None else float(self.named.data.ctrl["muscle"])
        return min(max(float(command), lo), hi)

    def pressure(self) -> float:
        """The pressure acting on the muscle [Pa]: the command, or the chamber pressure with a
        valve lag or the realistic chamber."""
        if self._chamber is not None:
            return float(self.data.ctrl[0])
        if self.model.na > 0:
            return float(self.data.act[0])
        return self.commanded_pressure()

    def held_pressure(self) -> float | None:
        """With the realistic chamber, the mean gauge pressure [Pa] that acted over the last
        :meth:`step` call (a control hold); ``None`` on the seed's physics."""
        return None if self._chamber is None else float(self._chamber.hold_mean_gauge_pa)

    def muscle_force(self) -> float:
        """Muscle force on the mass for the current state and pressure [N], positive up."""
        h = 0.0 if self._chamber is None else float(self._chamber.hysteresis_n)
        if self._hook is not None:
            return float(self._hook.force_n()) + h
        coefficients = Coefficients.from_affine(
            self.named.model.actuator_gainprm["muscle"], self.named.model.actuator_biasprm["muscle"]
        )
        f = muscle_force(coefficients, self.pressure(), self.position(), self.velocity())
        if self.named.model.actuator_forcelimited["muscle"]:
            lo, hi = self.named.model.actuator_forcerange["muscle"]
            f = min(max(f, lo), hi)
        return float(f) + h

    def at_end_stop(self, margin_m: float = END_STOP_MARGIN_M) -> bool:
        """True if the mass is within ``margin_m`` [m] of (or beyond) an end stop."""
        lo, hi = self.named.model.jnt_range["slider"]
        x = self.position()
        return bool(x <= lo + margin_m or x >= hi - margin_m)


# -- actions -----------------------------------------------------------------------------------
def pressure_from_action(action: float, pressure_range_pa: tuple[float, float]) -> float:
    """Map a normalised action in [-1, 1] linearly onto the pressure range [Pa] (clamped)."""
    lo, hi = pressure_range_pa
    p = lo + (float(action) + 1.0) * 0.5 * (hi - lo)
    return min(max(p, lo), hi)


def action_from_pressure(pressure_pa: float, pressure_range_pa: tuple[float, float]) -> float:
    """Inverse of :func:`pressure_from_action`: a pressure [Pa] as an action in [-1, 1] (clamped)."""
    lo, hi = pressure_range_pa
    a = 2.0 * (float(pressure_pa) - lo) / (hi - lo) - 1.0
    return min(max(a, -1.0), 1.0)


# -- references ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class PiecewiseConstant(Reference):
    """Held targets: ``levels_m[i]`` from ``switch_times_s[i]`` until the next switch.

    Parameters
    ----------
    switch_times_s : tuple of float
        Strictly increasing switch times [s]; the first level also holds before the first.
    levels_m : tuple of float
        One level [m] per switch time, each inside the reference band. Derivatives are 0.
    """

    switch_times_s: tuple[float, ...]
    levels_m: tuple[float, ...]
    name: ClassVar[str] = "piecewise_constant"

    def __post_init__(self) -> None:
        times = tuple(check_range(f"switch_times_s[{i}]", t, 0.0) for i, t in enumerate(self.switch_times_s))
        levels = tuple(check_range(f"levels_m[{i}]", v) for i, v in enumerate(self.levels_m))
        if not times or len(times) != len(levels):
            raise ParameterError(
                "levels_m", f"need one level per switch time (>= 1), got {len(levels)} levels for {len(times)} times"
            )
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ParameterError("switch_times_s", "must be strictly increasing")
        object.__setattr__(self, "switch_times_s", times)
        object.__setattr__(self, "levels_m", levels)
        object.__setattr__(self, "_times", np.array(times))
        object.__setattr__(self, "_levels", np.array(levels))
        self._check_band("levels_m")

    def _at(self, t: float) -> tuple[float, float, float]:
        i = bisect.bisect_right(self.switch_times_s, t) - 1
        return self.levels_m[max(i, 0)], 0.0, 0.0

    def _sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        i = np.maximum(np.searchsorted(self._times, t, side="right") - 1, 0)  # type: ignore[attr-defined]
        return self._levels[i], np.zeros_like(t), np.zeros_like(t)  # type: ignore[attr-defined]

    def bounds_m(self) -> tuple[float, float]:
        return min(self.levels_m), max(self.levels_m)

    def describe(self) -> str:
        lo, hi = self.bounds_m()
        return f"{len(self.levels_m)} held targets in [{lo * 1e3:.3g}, {hi * 1e3:.3g}] mm"


# -- tasks ---------------------------------------------------------------------------------------
def _make_environment(
    task_cls,
    reference: Reference | None,
    time_limit: float,
    random,
    environment_kwargs: dict | None,
    *,
    plant: str | MuscleParams | PlantConfig = "C",
    scales: dict[str, float] | None = None,
    coulomb_friction_n: float | None = None,
    viscous_friction_ns_per_m: float | None = None,
    backend: str = "native",
    normalized_action: bool = False,
    terminate_at_end_stop: bool = True,
    gains_file=None,
    rig=None,
    reward: str = REWARDS[0],
    pressure_rate_weight: float = 0.0,
    friction_comp=False,
    physics="seed",
) -> control.Environment:
    from pm_mujoco.core.friction import as_friction_model
    from pm_mujoco.core.rig_profile import task_rig
    from pm_mujoco.design.gains_file import load_gains_files

    gains_files = load_gains_files(gains_file)
    friction = as_friction_model(friction_comp, "friction_comp")
    rig = task_rig(rig)
    if not float(time_limit) > 0.0:
        raise ParameterError("time_limit", f"must be > 0 s (inf allowed), got {time_limit!r}")
    config = rig.plant_config(make_plant_config(plant, scales, coulomb_friction_n, viscous_friction_ns_per_m))
    physics = Physics.from_config(config, backend, physics)
    environment_kwargs = dict(environment_kwargs or {})
    if "n_sub_steps" not in environment_kwargs:
        environment_kwargs.setdefault("control_timestep", CONTROL_TIMESTEP_S)
    if "n_sub_steps" in environment_kwargs:
        control_timestep = environment_kwargs["n_sub_steps"] * physics.timestep()
    else:
        control_timestep = environment_kwargs["control_timestep"]
    kwargs = {
        "normalized_action": normalized_action,
        "terminate_at_end_stop": terminate_at_end_stop,
        "control_timestep_s": control_timestep,
        "random": random,
        "reward": reward,
        "pressure_rate_weight": pressure_rate_weight,
    }
    task = task_cls(time_limit, **kwargs) if reference is None else task_cls(reference, **kwargs)
    task.gains_files = gains_files
    task.friction_model = friction
    task.set_rig(rig, config, control_timestep)
    return control.Environment(physics, task, time_limit=time_limit, **environment_kwargs)


@SUITE.add("seed", "tracking", "no_reward_visualization")
def step(time_limit=DEFAULT_TIME_LIMIT_S, random=None, environment_kwargs=None, **task_kwargs):
    """The seed's 15 mm step at ``t = 0``; ``task_kwargs`` as in the module docstring."""
    return _make_environment(Tracking, Step(), time_limit, random, environment_kwargs, **task_kwargs)


@SUITE.add("seed", "tracking", "no_reward_visualization")
def sine(time_limit=DEFAULT_TIME_LIMIT_S, random=None, environment_kwargs=None, **task_kwargs):
    """The seed's sine ``0.015*sin(3t) + 0.015`` m; ``task_kwargs`` as in the module docstring."""
    return _make_environment(Tracking, Sine(), time_limit, random, environment_kwargs, **task_kwargs)


@SUITE.add("tracking", "no_reward_visualization")
def random_steps(time_limit=DEFAULT_TIME_LIMIT_S, random=None, environment_kwargs=None, **task_kwargs):
    """Seeded random targets in [2, 45] mm held 1-2.5 s each; ``task_kwargs`` as in the module docstring."""
    return _make_environment(RandomSteps, None, time_limit, random, environment_kwargs, **task_kwargs)


@SUITE.add("tracking", "no_reward_visualization")
def chirp(time_limit=DEFAULT_TIME_LIMIT_S, random=None, environment_kwargs=None, **task_kwargs):
    """10 mm about 15 mm, 0.1 -> 2 Hz over the time limit; ``task_kwargs`` as in the module docstring."""
    sweep = time_limit if math.isfinite(time_limit) else DEFAULT_TIME_LIMIT_S
    reference = Chirp(amplitude_m=0.01, offset_m=0.015, f0_hz=0.1, f1_hz=2.0, duration_s=sweep)
    return _make_environment(Tracking, reference, time_limit, random, environment_kwargs, **task_kwargs)


class Tracking(base.Task):
    """Track a reference contraction ``xr(t)`` by commanding the muscle pressure.

    Observations (an ``OrderedDict`` of float64 arrays of shape ``(1,)``; references are
    those of the *next* control decision, i.e. at the time of the observed state):

    ========================== ====================================================== =======
    key                        meaning                                                unit
    ========================== ====================================================== =======
    ``position``               contraction ``x`` (slider position, positive up)       m
    ``velocity``               contraction velocity ``xd``                            m/s
    ``reference_position``     reference ``xr(t_k)``                                  m
    ``reference_velocity``     reference velocity ``xrd(t_k)``                        m/s
    ``reference_acceleration`` reference acceleration ``xrdd(t_k)``                   m/s^2
    ``pressure``               applied pressure: the last action after clamping       Pa
                               (the chamber pressure with a valve lag); the lower
                               limit at the first step
    ``tracking_rms``           running RMS of ``x - xr`` over the past control steps  m
                               (:class:`~pm_mujoco.envs.suite.reward.RunningMeanSquare`;
                               0 at the start): what the default reward's narrow term
                               pays on; with a rig's sensor, of the measured ``x``
    ========================== ====================================================== =======

    Action (shape ``(1,)``, float64):

    ============ ================================================================ ===========
    key          meaning                                                          unit
    ============ ================================================================ ===========
    ``pressure`` gauge pressure, held for the control step, bounded by the        Pa
                 actuator's ``ctrlrange`` (default 0..600 kPa) and clamped to it
    (normalised) with ``normalized_action=True``: ``-1`` = min, ``+1`` = max       1
    ============ ================================================================ ===========

    Reward: :func:`~pm_mujoco.envs.suite.reward.tracking_reward` of the true tracking error
    after the step (and its running RMS), in [0, 1], times the pressure-rate factor when
    ``pressure_rate_weight > 0`` (module docstring, Reward).

    Parameters
    ----------
    reference : Reference
        The trajectory to track.
    normalized_action : bool
        Accept actions in [-1, 1] instead of pascals.
    terminate_at_end_stop : bool
        End the episode with discount 0 when the mass reaches an end stop (within 0.5 mm).
    control_timestep_s : float
        The environment's control step [s]: the task's clock is ``k * control_timestep_s``
        at the ``k``-th decision (exact multiples, as in :func:`pm_mujoco.sim.rollout.run_closed_loop`).
    random : int, numpy.random.RandomState or None
        Source of the task's randomness.
    reward : {"running_rms", "two_scale", "legacy"}
        The per-step reward (:data:`pm_mujoco.envs.suite.reward.REWARDS`).
    pressure_rate_weight : float
        Weight in [0, 1] of the pressure-rate penalty (0: none).
    """

    def __init__(
        self,
        reference: Reference,
        *,
        normalized_action: bool = False,
        terminate_at_end_stop: bool = True,
        control_timestep_s: float = CONTROL_TIMESTEP_S,
        random=None,
        reward: str = REWARDS[0],
        pressure_rate_weight: float = 0.0,
    ) -> None:
        super().__init__(random=check_seed("random", random))
        if reference is not None and not isinstance(reference, Reference):
            raise ParameterError("reference", f"must be a references.Reference, got {reference!r}")
        if not isinstance(normalized_action, bool):
            raise ParameterError("normalized_action", f"must be a bool, got {normalized_action!r}")
        if not isinstance(terminate_at_end_stop, bool):
            raise ParameterError("terminate_at_end_stop", f"must be a bool, got {terminate_at_end_stop!r}")
        self._reference = reference
        self._initial_reference = reference
        self._normalized = normalized_action
        self._terminate = terminate_at_end_stop
        self._dt = check_range("control_timestep_s", control_timestep_s, 0.0, 1.0, low_open=True, unit="s")
        self._reward = check_reward(reward)
        self._rate_weight = check_range("pressure_rate_weight", pressure_rate_weight, 0.0, 1.0)
        self._last_command_pa = math.nan
        self._rate_pa_per_s = 0.0
        self._true_rms = RunningMeanSquare(self._dt)  # of the true error: the reward's
        self._observed_rms = RunningMeanSquare(self._dt)  # of the sensor's error: the observation's (rig)
        self._k = 0
        self._episodes = 0
        self._ref_k = -1
        self._ref_value = (math.nan, math.nan, math.nan)

    #: Gains files given as the task keyword ``gains_file`` (validated), or ``()``.
    gains_files: tuple = ()
    #: The friction in the controller's model (task keyword ``friction_comp``), or ``None``.
    friction_model = None
    #: The rig profile (task keyword ``rig``); the ideal loop by default.
    rig = None
    _start: tuple[float, float | None] = (0.0, None)
    _sensor_stream = None
    _reseeded_random = None  # the RandomState that reseed made (never one the caller passed)

    def set_rig(self, rig, config: PlantConfig, control_timestep_s: float) -> None:
        """Use the rig profile ``rig`` (see the module docstring) for the plant ``config``."""
        self.rig = rig
        self._start = rig.start(config, muscle_set("C"), 0.0)
        self._sensor_stream = None if rig.senses_exactly else rig.sensor().make_stream(control_timestep_s)

    def controller_gains(self, kind: str) -> dict[str, float] | None:
        """The gains of controller ``kind`` from :attr:`gains_files`, or ``None`` if no file gives them."""
        from pm_mujoco.design.gains_file import gains_for_kind

        return gains_for_kind(self.gains_files, kind, flag="task keyword `gains_file`")

    def controller_friction(self, kind: str):
        """The friction model for controller ``kind`` (task keyword ``friction_comp``), or ``None``.

        ``None`` when the keyword is off, and for the kinds without a model along the reference
        (not in :data:`controllers.presets.FRICTION_KINDS`).
        """
        from controllers.presets import FRICTION_KINDS

        return self.friction_model if kind in FRICTION_KINDS else None

    # -- properties ----------------------------------------------------------------------
    @property
    def reference(self) -> Reference:
        """The reference of the current episode."""
        return self._reference

    @property
    def normalized_action(self) -> bool:
        """True if actions are in [-1, 1] rather than pascals."""
        return self._normalized

    @property
    def reward(self) -> str:
        """The per-step reward, one of :data:`REWARDS`."""
        return self._reward

    @property
    def pressure_rate_weight(self) -> float:
        """Weight of the pressure-rate penalty (0: none)."""
        return self._rate_weight

    @property
    def control_timestep_s(self) -> float:
        """The task clock's step [s]."""
        return self._dt

    @property
    def time_s(self) -> float:
        """Time of the current control decision, ``k * control_timestep_s`` [s]."""
        return self._k * self._dt

    def reseed(self, random) -> None:
        """Restart the task's randomness as if it had been built with ``random``.

        The next episode is then the first episode of a task built with ``random`` (the same
        reference and draws), without rebuilding the environment (its model and physics).

        Parameters
        ----------
        random : int, numpy.random.RandomState or None
        """
        random = check_seed("random", random)
        if isinstance(random, np.random.RandomState):
            self._random = random
        elif random is not None and self._random is self._reseeded_random:
            self._random.seed(random)  # in place: the state of RandomState(random), ~100 times faster to make
        else:
            self._random = self._reseeded_random = np.random.RandomState(random)
        self._episodes = 0
        self._ref_k = -1
        self._reference = self._first_reference()

    def _first_reference(self) -> Reference:
        """The first episode's reference, from :attr:`random` (subclasses may draw it)."""
        return self._initial_reference

    def _new_reference(self) -> Reference:
        """The reference of every episode after the first (subclasses may draw it from :attr:`random`)."""
        return self._reference

    def _reference_now(self) -> tuple[float, float, float]:
        if self._ref_k != self._k:
            self._ref_value = self._reference(self._k * self._dt)
            self._ref_k = self._k
        return self._ref_value

    # -- dm_control Task API ----------------------------------------------------------------
    def initialize_episode(self, physics: Physics) -> None:
        """At rest at ``x = 0``, pressure at its lower limit, clock at 0."""
        if self._episodes:
            self._reference = self._new_reference()
        self._episodes += 1
        self._k = 0
        self._ref_k = -1
        lo, _ = physics.pressure_range()
        x0, p0 = self._start
        p0 = lo if p0 is None else p0
        physics.named.data.qpos["slider"] = x0
        physics.named.data.qvel["slider"] = 0.0
        physics.named.data.ctrl["muscle"] = p0
        self._last_command_pa = float(p0)
        self._rate_pa_per_s = 0.0
        self._true_rms.reset()
        self._observed_rms.reset()
        if physics.model.na > 0:
            physics.data.act[0] = p0
        if self._sensor_stream is not None:
            self._sensor_stream.reset()
        super().initialize_episode(physics)

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """Pressure [Pa] in the actuator's ``ctrlrange``, or [-1, 1] when normalised."""
        if self._normalized:
            lo, hi = -1.0, 1.0
        else:
            lo, hi = physics.pressure_range()
        return specs.BoundedArray(
            shape=(1,), dtype=np.float64, minimum=np.array([lo]), maximum=np.array([hi]), name="pressure"
        )

    def applied_pressure(self, action, physics: Physics) -> float:
        """The pressure [Pa] that ``action`` will apply (denormalised if needed, clamped)."""
        action = getattr(action, "continuous_actions", action)
        values = np.asarray(action, dtype=float).reshape(-1)
        if values.size != 1:
            raise ParameterError("action", f"must hold one pressure, got shape {np.shape(action)}")
        a = float(values[0])
        if not math.isfinite(a):
            raise ParameterError("action", f"must be finite, got {a!r}")
        lo, hi = physics.pressure_range()
        p = pressure_from_action(a, (lo, hi)) if self._normalized else a
        return min(max(p, lo), hi)

    def before_step(self, action, physics: Physics) -> None:
        """Set the (clamped) pressure and advance the task clock to the next decision."""
        pressure = self.applied_pressure(action, physics)
        self._rate_pa_per_s = (pressure - self._last_command_pa) / self._dt
        self._last_command_pa = pressure
        physics.set_pressure(pressure)
        self._k += 1

    def after_step(self, physics: Physics) -> None:
        """Count the true error after a step in the reward's running RMS (not at the episode's start)."""
        if self._k > 0:
            self._true_rms.update(physics.position() - self._reference_now()[0])

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        """State, reference at the current decision time and applied pressure (fresh arrays)."""
        xr, xrd, xrdd = self._reference_now()
        x, xd = physics.position(), physics.velocity()
        if self._sensor_stream is not None:  # the rig's sensor: delayed, noisy, quantised, differenced
            x, xd = self._sensor_stream.measure(x, xd)
            if self._k > 0:
                self._observed_rms.update(x - xr)
            running_rms = self._observed_rms.rms_m
        else:
            running_rms = self._true_rms.rms_m
        obs = collections.OrderedDict()
        obs["position"] = np.array([x])
        obs["velocity"] = np.array([xd])
        obs["reference_position"] = np.array([xr])
        obs["reference_velocity"] = np.array([xrd])
        obs["reference_acceleration"] = np.array([xrdd])
        obs["pressure"] = np.array([physics.pressure()])
        obs["tracking_rms"] = np.array([running_rms])
        return obs

    def get_reward(self, physics: Physics) -> float:
        """The reward (:mod:`~pm_mujoco.envs.suite.reward`) of the true error, times the pressure-rate factor."""
        error = physics.position() - self._reference_now()[0]
        value = float(tracking_reward(error, self._reward, self._true_rms.rms_m))
        return value * pressure_rate_factor(self._rate_pa_per_s, self._rate_weight)

    def get_termination(self, physics: Physics) -> float | None:
        """Discount 0 at an end stop (when enabled), else ``None`` (continue)."""
        if self._terminate and physics.at_end_stop():
            return 0.0
        return None


class RandomSteps(Tracking):
    """:class:`Tracking` of held random targets, drawn anew each episode from :attr:`random`.

    Targets are uniform in :data:`RANDOM_STEP_RANGE_M` within :data:`RANDOM_STEP_MAX_JUMP_M`
    of the previous target (the first of the start, 0 m), each held for a time uniform in
    :data:`RANDOM_STEP_DWELL_S`, the first from ``t = 0``; drawn over ``horizon_s`` (the
    last one is then held). The first episode's targets are drawn at construction (so that
    :attr:`reference` and the observation spec exist before the first reset), every later
    episode's at its start.
    """

    def __init__(self, horizon_s: float, **kwargs) -> None:
        super().__init__(None, **kwargs)
        horizon = float(horizon_s)
        self._horizon = horizon if math.isfinite(horizon) else _RANDOM_STEP_HORIZON_S
        self._reference = self._first_reference()  # the first episode's targets

    def _first_reference(self) -> Reference:
        return self._new_reference()

    def _new_reference(self) -> Reference:
        lo, hi = RANDOM_STEP_RANGE_M
        dmin, dmax = RANDOM_STEP_DWELL_S
        jump = RANDOM_STEP_MAX_JUMP_M

        def draw(previous: float) -> float:
            return self.random.uniform(max(lo, previous - jump), min(hi, previous + jump))

        times, levels = [0.0], [draw(0.0)]
        t = 0.0
        while True:
            t += self.random.uniform(dmin, dmax)
            if t >= self._horizon:
                break
            times.append(t)
            levels.append(draw(levels[-1]))
        return PiecewiseConstant(tuple(times), tuple(levels))
