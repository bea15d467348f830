"""A learning baseline: SAC (stable-baselines3) on ``pm_mujoco/Sine-v0``, plain or as a residual over the fair PID.

Needs the optional extra ``[rl]`` (``pip install ".[rl]"``: stable-baselines3 on the CPU build of
``torch==2.13.0``); this module imports them only when training. ``examples/train_sac.py`` is
the command line.

Two agents
----------
``"sac"``
    The agent's action is the Gymnasium env's normalised action ([-1, 1], 0 at the holding
    pressure of the reference; :class:`pm_mujoco.envs.gymnasium_env.PneumaticMuscleEnv`), or with
    a ``band_pa`` :class:`HoldingBand`'s: the same 0, and ``+-1`` at the holding pressure
    ``+- band_pa`` instead of the ends of the supply.
``"residual"``
    :class:`ResidualPID`: each step the fair PID (``controllers.make_controller("pid")``, PID
    with the model feedforward, as ``pm-mujoco compare`` builds it) computes its command from
    the SI observation, and the agent's action ``a`` in [-1, 1] adds ``a * correction_pa``
    (default 20 kPa) to it; the sum is clamped to the supply, and the PID is told that applied
    pressure (the protocol of :func:`pm_mujoco.sim.engine.control_sample`). The observation
    gains the key ``pid_pressure`` (the PID's command, scaled like ``pressure``). With ``a = 0``
    the episode is the PID's own, bit for bit.

Both train on a :func:`make_env` of the sine task (plant C by default) with the default reward
(``"running_rms"``, :mod:`pm_mujoco.envs.suite.reward`) unless ``reward`` names another, times
the pressure-rate factor when a ``pressure_rate_weight`` is given; evaluation is always on the
default reward, one deterministic episode of :data:`EVALUATION_SEED`, reported as
:class:`pm_mujoco.jobs.compare.Episode` so that :func:`pm_mujoco.jobs.compare.format_table`
prints it as ``pm-mujoco compare`` does (the RMS over ``t >= 1 s``). The pressure-rate RMS
[kPa/s] of :func:`pm_mujoco.core.metrics.tracking_metrics` over the same window is reported
beside it (:func:`pressure_rate_rms_kpa_per_s`).

Determinism: :func:`train` sets ``torch.manual_seed`` (through SB3's ``seed``), one torch thread,
and seeds the training env's resets and the action space; the same seed and options give the
same policy and the same evaluation numbers (on one machine and torch build).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium
import numpy as np
from gymnasium import spaces

import pm_mujoco  # noqa: F401  (registers the pm_mujoco/... ids)
from controllers import Controller, make_controller
from controllers.names import display_name
from pm_mujoco.core.metrics import tracking_metrics
from pm_mujoco.envs.suite.reward import REWARDS, check_reward
from pm_mujoco.jobs.compare import Episode, format_table, write_markdown

__all__ = [
    "AGENTS",
    "AGENT_LABELS",
    "DEFAULT_CORRECTION_PA",
    "EVALUATION_SEED",
    "Curve",
    "HoldingBand",
    "ResidualPID",
    "TrainResult",
    "evaluate",
    "evaluate_policy",
    "make_env",
    "plot_curve",
    "plot_curves",
    "pressure_rate_rms_kpa_per_s",
    "summary_table",
    "train",
]

#: Agent kinds of :func:`train`.
AGENTS = ("sac", "residual")
#: Default largest correction of the residual agent [Pa] (action +-1).
DEFAULT_CORRECTION_PA = 2.0e4
#: Seed of the evaluation episode (the sine is deterministic; the seed fixes the env anyway).
EVALUATION_SEED = 12345
#: Display names of the agents in the tables.
AGENT_LABELS = {"sac": "SAC", "residual": "SAC residual over PID (model feedforward)", "pid": "pid"}


class _OffsetAction(gymnasium.Wrapper):
    """An action ``a`` in [-1, 1] that applies ``base + a * reach_pa`` [Pa], clamped to the supply,
    over an env made with ``normalized_action=False``; ``reach_name`` names the reach in errors.
    Each subclass says what ``base`` is in its ``pressure_for_action(action)``."""

    def __init__(self, env: gymnasium.Env, reach_pa: float, reach_name: str) -> None:
        super().__init__(env)
        if getattr(env.unwrapped, "normalized_action", True):
            raise ValueError("Parameter `env`: must be made with normalized_action=False (actions in Pa)")
        reach = float(reach_pa)
        if not (math.isfinite(reach) and 0.0 < reach <= 3.0e5):
            raise ValueError(f"Parameter `{reach_name}`: must be in (0, 300e3] Pa, got {reach_pa!r}")
        self._reach = reach
        self._supply = tuple(float(v) for v in env.unwrapped.dm_env.physics.pressure_range())
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(1,), dtype=np.float64)

    def _offset(self, base_pa: float, action) -> float:
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        lo, hi = self._supply
        return min(max(base_pa + a * self._reach, lo), hi)


class ResidualPID(_OffsetAction, gymnasium.utils.RecordConstructorArgs):
    """The fair PID plus a learned correction: action ``a`` in [-1, 1] adds ``a * correction_pa`` [Pa].

    Parameters
    ----------
    env : gymnasium.Env
        A :class:`~pm_mujoco.envs.gymnasium_env.PneumaticMuscleEnv` (possibly wrapped) made with
        ``normalized_action=False`` (actions in pascals), on the ideal loop (no valve lag).
    correction_pa : float
        The correction at ``a = +-1`` [Pa], in (0, 300 kPa].
    controller : Controller, optional
        The base controller (default ``make_controller("pid")``, the fair PID); its ``dt_s``
        must equal the env's control step.

    Raises
    ------
    ValueError
        A normalised env, a valve lag, a bad ``correction_pa`` or a controller of another step.
    """

    def __init__(self, env: gymnasium.Env, correction_pa: float = DEFAULT_CORRECTION_PA, controller=None) -> None:
        gymnasium.utils.RecordConstructorArgs.__init__(self, correction_pa=correction_pa, controller=controller)
        super().__init__(env, correction_pa, "correction_pa")
        dm_env = env.unwrapped.dm_env
        if dm_env.physics.model.na > 0:
            raise ValueError("Parameter `env`: a valve lag (rig profile) is not supported by the residual agent")
        controller = make_controller("pid") if controller is None else controller
        if not isinstance(controller, Controller):
            raise ValueError(f"Parameter `controller`: must be a controllers.Controller, got {controller!r}")
        dt = float(dm_env.control_timestep())
        if abs(controller.dt_s - dt) > 1e-9 * dt:
            raise ValueError(f"Parameter `controller`: dt_s {controller.dt_s:g} s differs from the env's {dt:g} s")
        self.controller = controller
        self.correction_pa = self._reach
        self._dt = dt
        lo, hi = self._supply
        self._mid, self._half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        inner = env.observation_space
        pid_box = spaces.Box(low=np.array([-1.0]), high=np.array([1.0]), dtype=np.float64)
        self.observation_space = spaces.Dict({**dict(inner.spaces), "pid_pressure": pid_box})
        self._k = 0
        self._p_pid = math.nan

    def _with_pid(self, observation: dict, info: dict) -> dict:
        si = info["observation_si"]
        x, xd, xr, xrd, xrdd = (
            float(si[k][0])
            for k in ("position", "velocity", "reference_position", "reference_velocity", "reference_acceleration")
        )
        self._p_pid = float(self.controller.compute(self._k * self._dt, x, xd, xr, xrd, xrdd))
        scaled = min(max((self._p_pid - self._mid) / self._half, -1.0), 1.0)
        return {**observation, "pid_pressure": np.array([scaled], dtype=np.float64)}

    def pressure_for_action(self, action) -> float:
        """The pressure [Pa] ``action`` applies now: the PID's command plus the correction, clamped."""
        return self._offset(self._p_pid, action)

    @property
    def pid_command_pa(self) -> float:
        """The PID's command for the current decision [Pa] (before the correction and the clamp)."""
        return self._p_pid

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset the env and the PID; the observation holds the PID's first command."""
        observation, info = self.env.reset(seed=seed, options=options)
        self.controller.reset()
        self._k = 0
        return self._with_pid(observation, info), info

    def step(self, action):
        """Apply the PID's command plus ``action * correction_pa`` for one control step."""
        p = self.pressure_for_action(action)
        self.controller.notify_applied(p)
        self._k += 1
        observation, reward, terminated, truncated, info = self.env.step(np.array([p]))
        info = {**info, "pid_command_pa": self._p_pid}
        # also after the last step, as ControllerPolicy asks its controller for the final observation
        observation = self._with_pid(observation, info)
        return observation, reward, terminated, truncated, info


class HoldingBand(_OffsetAction, gymnasium.utils.RecordConstructorArgs):
    """Plain SAC's actions in a band about the holding pressure: action ``a`` in [-1, 1] applies
    ``P_hold + a * band_pa`` [Pa], clamped to the supply.

    ``P_hold`` is the env's holding pressure of the reference at the decision
    (``holding_pressure_pa()``; what the env's own normalised action 0 stands for), so the
    agent's action 0 is the env's, and only the reach of ``a = +-1`` differs: ``band_pa`` instead
    of the whole supply. The observation is the env's.

    Parameters
    ----------
    env : gymnasium.Env
        A :class:`~pm_mujoco.envs.gymnasium_env.PneumaticMuscleEnv` (possibly wrapped) made with
        ``normalized_action=False`` (actions in pascals).
    band_pa : float
        The pressure step from ``P_hold`` at ``a = +-1`` [Pa], in (0, 300 kPa].

    Raises
    ------
    ValueError
        A normalised env or a bad ``band_pa``.
    """

    def __init__(self, env: gymnasium.Env, band_pa: float) -> None:
        gymnasium.utils.RecordConstructorArgs.__init__(self, band_pa=band_pa)
        super().__init__(env, band_pa, "band_pa")
        self.band_pa = self._reach

    def pressure_for_action(self, action) -> float:
        """The pressure [Pa] ``action`` applies now: the holding pressure plus ``action * band_pa``, clamped."""
        return self._offset(self.env.unwrapped.holding_pressure_pa(), action)

    def step(self, action):
        """Apply ``P_hold + action * band_pa`` for one control step."""
        return self.env.step(np.array([self.pressure_for_action(action)]))


def make_env(
    agent: str = "sac",
    *,
    plant: str = "C",
    correction_pa: float = DEFAULT_CORRECTION_PA,
    band_pa: float | None = None,
    **task_kwargs,
):
    """The (unflattened) env an agent of ``agent`` acts in: ``pm_mujoco/Sine-v0``, :class:`HoldingBand`
    over it (``"sac"`` with a ``band_pa``) or :class:`ResidualPID` over it (``"residual"``).

    Raises
    ------
    ValueError
        An unknown agent.
    """
    if agent not in AGENTS:
        raise ValueError(f"Parameter `agent`: must be one of {', '.join(AGENTS)}, got {agent!r}")
    if agent == "sac" and band_pa is None:
        return gymnasium.make("pm_mujoco/Sine-v0", plant=plant, **task_kwargs)
    env = gymnasium.make("pm_mujoco/Sine-v0", plant=plant, normalized_action=False, **task_kwargs)
    return HoldingBand(env, band_pa) if agent == "sac" else ResidualPID(env, correction_pa)


def _applied_pressure(env, action) -> float:
    """The pressure [Pa] ``action`` will apply in ``env`` (a make_env env) now."""
    if isinstance(env, _OffsetAction):
        return env.pressure_for_action(action)
    return env.unwrapped.pressure_for_action(action)


def evaluate(env, act, label: str, plant: str = "C", seed: int = EVALUATION_SEED) -> Episode:
    """One episode of ``env`` (a :func:`make_env` env) with ``act(observation) -> action``, as a compare ``Episode``.

    The samples are those of :func:`pm_mujoco.jobs.compare.run_episode`: at each control instant the
    observed position and reference, and the pressure the action applies (also for the final
    observation, not applied).
    """
    flat = gymnasium.wrappers.FlattenObservation(env)
    dt = float(env.unwrapped.dm_env.control_timestep())
    observation, info = flat.reset(seed=seed)
    xs, xds, xrs, ps, rs = [], [], [], [], []
    status, terminated, done = "ok", False, False
    t0 = time.perf_counter()
    while True:
        si = info["observation_si"]
        xs.append(float(si["position"][0]))
        xds.append(float(si["velocity"][0]))
        xrs.append(float(si["reference_position"][0]))
        action = act(observation)
        ps.append(_applied_pressure(env, action))
        if done:
            break
        observation, reward, terminated, truncated, info = flat.step(action)
        rs.append(float(reward))
        if terminated:
            status = f"end stop at t={len(rs) * dt:.2f} s"
        done = terminated or truncated
    wall = time.perf_counter() - t0
    n = len(xs)
    return Episode(
        controller=label,
        task="sine",
        plant=plant,
        t_s=np.arange(n) * dt,
        x_m=np.array(xs),
        xd_m_per_s=np.array(xds),
        xr_m=np.array(xrs),
        pressure_pa=np.array(ps),
        reward=np.array(rs),
        terminated=terminated,
        status=status,
        wall_time_s=wall,
    )


def pressure_rate_rms_kpa_per_s(episode: Episode) -> float:
    """RMS of the applied pressure's rate [kPa/s] over the RMS window of ``episode`` (``t >= 1 s``)."""
    t_start = 1.0 if episode.t_s.size and episode.t_s[-1] >= 1.5 else 0.0
    try:
        m = tracking_metrics(episode.t_s, episode.x_m, episode.xr_m, episode.pressure_pa, t_start_s=t_start)
    except ValueError:
        return math.nan
    return m.pressure_rate_rms_kpa_per_s


@dataclass
class Curve:
    """The learning curve: evaluations at environment step counts."""

    steps: list[int] = field(default_factory=list)
    rms_mm: list[float] = field(default_factory=list)
    episode_return: list[float] = field(default_factory=list)
    rate_kpa_per_s: list[float] = field(default_factory=list)
    wall_s: list[float] = field(default_factory=list)

    def add(self, steps: int, episode: Episode, wall_s: float) -> None:
        """Record the evaluation ``episode`` after ``steps`` environment steps, at ``wall_s`` [s] of training."""
        rms, _ = episode.error_stats_mm()
        self.steps.append(int(steps))
        self.rms_mm.append(float(rms))
        self.episode_return.append(episode.episode_return)
        self.rate_kpa_per_s.append(pressure_rate_rms_kpa_per_s(episode))
        self.wall_s.append(float(wall_s))

    @classmethod
    def from_dict(cls, data: dict) -> Curve:
        """The curve of :meth:`to_dict`'s lists (a run's ``curve.json``)."""
        try:
            return cls(
                steps=[int(v) for v in data["steps"]],
                rms_mm=[float(v) for v in data["rms_mm"]],
                episode_return=[float(v) for v in data["return"]],
                rate_kpa_per_s=[float(v) for v in data["pressure_rate_rms_kpa_per_s"]],
                wall_s=[float(v) for v in data["wall_s"]],
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"Parameter `data`: not a learning curve ({exc!r})") from None

    def to_dict(self) -> dict:
        """JSON-ready lists."""
        return {
            "steps": self.steps,
            "rms_mm": self.rms_mm,
            "return": self.episode_return,
            "pressure_rate_rms_kpa_per_s": self.rate_kpa_per_s,
            "wall_s": self.wall_s,
        }


def plot_curve(curve: Curve, path: str | Path, *, title: str, baseline: Episode | None = None) -> Path:
    """The learning curve as a PNG: evaluation sine RMS [mm] (log scale) and return against environment steps."""
    return plot_curves({"agent (deterministic)": curve}, path, title=title, baseline=baseline)


def plot_curves(curves: Mapping[str, Curve], path: str | Path, *, title: str, baseline: Episode | None = None) -> Path:
    """Several learning curves (e.g. seeds) in one PNG, labelled by the keys of ``curves``.

    The evaluation sine RMS [mm] (log scale) above, the return below, against environment steps,
    with the ``baseline`` episode's (the fair PID's) as dashed lines and the acceptance's 0.1 mm.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, (ax_rms, ax_ret) = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True)
    for label, curve in curves.items():
        finite = [(s, r) for s, r in zip(curve.steps, curve.rms_mm, strict=True) if math.isfinite(r)]
        (line,) = ax_ret.plot(curve.steps, curve.episode_return, "o-", ms=3, label=label)
        if finite:
            ax_rms.plot(*zip(*finite, strict=True), "o-", ms=3, color=line.get_color(), label=label)
    if baseline is not None:
        rms, _ = baseline.error_stats_mm()
        ax_rms.axhline(rms, color="k", ls="--", label=f"{display_name('pid')}: {rms:.3f} mm")
        ax_ret.axhline(baseline.episode_return, color="k", ls="--", label=display_name("pid"))
    ax_rms.axhline(0.1, color="tab:red", ls=":", label="acceptance 0.1 mm")
    ax_rms.set_yscale("log")
    ax_rms.set_ylabel("evaluation sine RMS [mm] (t >= 1 s)")
    ax_ret.set_ylabel("evaluation return [-] (max 1000)")
    ax_ret.set_xlabel("environment steps [-] (10 ms each)")
    ax_rms.set_title(title)
    for ax in (ax_rms, ax_ret):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize=8, ncol=2 if len(curves) > 2 else 1)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@dataclass
class TrainResult:
    """What :func:`train` wrote and measured."""

    agent: str
    seed: int
    steps: int
    wall_s: float
    policy_path: Path
    figure_path: Path
    table_path: Path
    curve_path: Path
    final: Episode
    best: Episode | None
    baseline: Episode
    curve: Curve

    @property
    def steps_per_s(self) -> float:
        """Environment (and gradient) steps per wall second of training."""
        return self.steps / self.wall_s if self.wall_s > 0 else math.nan


def _check_rate(name: str, value) -> float:
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (number and math.isfinite(value) and value > 0.0):
        raise ValueError(f"Parameter `{name}`: must be a finite number > 0, got {value!r}")
    return float(value)


def _schedule(initial: float, final: float | None):
    """SAC's ``learning_rate``: ``initial``, or a linear fall from ``initial`` to ``final`` over training
    (stable-baselines3 calls it with the progress remaining, 1 at the start and 0 at the end)."""
    if final is None:
        return initial
    return lambda remaining: final + (initial - final) * remaining


def _check_int(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"Parameter `{name}`: must be an integer >= {low}, got {value!r}")
    return int(value)


def train(
    agent: str = "sac",
    *,
    steps: int = 100_000,
    seed: int = 0,
    out_dir: str | Path = "results/sac",
    plant: str = "C",
    eval_every: int = 5_000,
    learning_starts: int = 1_000,
    net_arch: Sequence[int] = (256, 256),
    batch_size: int = 256,
    learning_rate: float = 3e-4,
    final_learning_rate: float | None = None,
    correction_pa: float = DEFAULT_CORRECTION_PA,
    band_pa: float | None = None,
    pressure_rate_weight: float = 0.0,
    reward: str = REWARDS[0],
    target_entropy: float | None = None,
    progress: bool = True,
    max_wall_s: float | None = None,
    stop_on_signals: bool = False,
    zero_initial_action: bool | None = None,
) -> TrainResult:
    """Train SAC (``agent="sac"``) or the residual agent on the sine, evaluate, and write the results.

    Parameters
    ----------
    agent : {"sac", "residual"}
    steps : int
        Environment steps of training (>= 1).
    seed : int
        Seed of torch, the env's resets and the action space (>= 0).
    out_dir : str or Path
        Folder of the outputs (created): ``policy.zip``, ``curve.png``, ``curve.json``,
        ``evaluation.md`` and ``evaluation.json``.
    plant : str
        The plant set (default ``"C"``).
    eval_every : int
        Environment steps between evaluations of the learning curve (>= 1).
    learning_starts : int
        Random steps before the first gradient step (>= 0).
    net_arch : sequence of int
        Hidden layers of the actor and the critics.
    batch_size : int
        SAC batch size (>= 1).
    learning_rate : float
        Adam step size (> 0), at the start of training.
    final_learning_rate : float, optional
        The step size at the end (> 0): it falls linearly from ``learning_rate`` over the
        training's steps. Default ``None``: constant.
    correction_pa : float
        The residual agent's largest correction [Pa].
    band_pa : float, optional
        Plain SAC only: its action ``+-1`` reaches ``P_hold +- band_pa`` [Pa] (:class:`HoldingBand`)
        instead of the whole supply (``None``, the env's own normalised action).
    pressure_rate_weight : float
        Weight of the task's pressure-rate penalty in the *training* reward (evaluation uses the default).
    reward : {"running_rms", "two_scale", "legacy"}
        The *training* reward (:mod:`pm_mujoco.envs.suite.reward`; evaluation uses the default).
    target_entropy : float, optional
        SAC's entropy target (stable-baselines3's ``target_entropy``; default ``None``: its
        ``-1`` for the one action). Lower (e.g. ``-4``) keeps the exploration noise smaller,
        which the sub-millimetre task needs (docs/envs.md).
    progress : bool
        Show a tqdm progress bar of the environment steps on stderr.
    max_wall_s : float, optional
        Stop training after this much wall time [s] (evaluations excluded) and write the
        results of the steps reached (``TrainResult.steps``); the step count then depends on
        the machine's speed.
    zero_initial_action : bool, optional
        Zero the actor's output layer, so that the initial deterministic policy acts 0 (for the
        residual agent: the fair PID exactly, the usual start of residual learning). Default:
        True for ``"residual"``, False for ``"sac"``.
    stop_on_signals : bool
        On SIGINT or SIGTERM stop training at the next step and write the results of the steps
        reached (a second signal stops at once).

    Returns
    -------
    TrainResult

    Raises
    ------
    ValueError
        Naming the bad parameter.
    ImportError
        If stable-baselines3 or torch is missing (install the ``[rl]`` extra).
    """
    if agent not in AGENTS:
        raise ValueError(f"Parameter `agent`: must be one of {', '.join(AGENTS)}, got {agent!r}")
    steps = _check_int("steps", steps, 1)
    seed = _check_int("seed", seed, 0)
    eval_every = _check_int("eval_every", eval_every, 1)
    learning_starts = _check_int("learning_starts", learning_starts, 0)
    if max_wall_s is not None and not (isinstance(max_wall_s, (int, float)) and max_wall_s > 0):
        raise ValueError(f"Parameter `max_wall_s`: must be > 0 s or None, got {max_wall_s!r}")
    batch_size = _check_int("batch_size", batch_size, 1)
    learning_rate = _check_rate("learning_rate", learning_rate)
    if final_learning_rate is not None:
        final_learning_rate = _check_rate("final_learning_rate", final_learning_rate)
    check_reward(reward)
    if band_pa is not None and agent != "sac":
        raise ValueError(f"Parameter `band_pa`: only the plain SAC agent takes a band, not {agent!r}")
    number = isinstance(target_entropy, (int, float)) and not isinstance(target_entropy, bool)
    if target_entropy is not None and not (number and math.isfinite(target_entropy)):
        raise ValueError(f"Parameter `target_entropy`: must be a finite number or None, got {target_entropy!r}")
    arch = [_check_int("net_arch", n, 1) for n in net_arch]
    try:
        import torch
        from stable_baselines3 import SAC
        from stable_baselines3.common.callbacks import BaseCallback
    except ImportError as exc:
        raise ImportError(f'{exc}; install the learning extra: pip install ".[rl]"') from None
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    kw = {"plant": plant, "correction_pa": correction_pa, "band_pa": band_pa}
    training = make_env(agent, pressure_rate_weight=pressure_rate_weight, reward=reward, **kw)
    train_env = gymnasium.wrappers.FlattenObservation(training)
    train_env.reset(seed=seed)
    train_env.action_space.seed(seed)
    eval_env = make_env(agent, **kw)
    label = AGENT_LABELS[agent]
    baseline_env = make_env("residual", plant=plant)
    baseline = evaluate(baseline_env, lambda _obs: np.zeros(1), AGENT_LABELS["pid"], plant)

    model = SAC(
        "MlpPolicy",
        train_env,
        learning_rate=_schedule(learning_rate, final_learning_rate),
        batch_size=batch_size,
        learning_starts=learning_starts,
        policy_kwargs={"net_arch": arch},
        target_entropy="auto" if target_entropy is None else float(target_entropy),
        seed=seed,
        device="cpu",
        verbose=0,
    )

    if zero_initial_action is None:
        zero_initial_action = agent == "residual"
    if zero_initial_action:
        with torch.no_grad():
            model.actor.mu.weight.zero_()
            model.actor.mu.bias.zero_()

    def act(observation):
        action, _ = model.predict(observation, deterministic=True)
        return action

    curve = Curve()
    curve_path = out / "curve.json"
    best: dict = {"rms": math.inf, "episode": None}
    clock = {"train": 0.0, "start": time.perf_counter(), "eval": 0.0}

    def evaluation_point(n_steps: int) -> Episode:
        t0 = time.perf_counter()
        episode = evaluate(eval_env, act, label, plant)
        clock["eval"] += time.perf_counter() - t0
        curve.add(n_steps, episode, time.perf_counter() - clock["start"] - clock["eval"])
        curve_path.write_text(json.dumps(curve.to_dict(), indent=1))  # after every point: a killed run keeps it
        rms = curve.rms_mm[-1]
        if episode.status == "ok" and rms < best["rms"]:
            best.update(rms=rms, episode=episode)
            model.save(out / "policy_best.zip")
        return episode

    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.bar = None

        def _on_training_start(self):
            interval = 0.5 if sys.stderr.isatty() else 30.0  # a log file gets a line every 30 s
            self.bar = tqdm(
                total=steps,
                desc=f"{agent} seed {seed}",
                unit="step",
                file=sys.stderr,
                disable=not progress,
                mininterval=interval,
            )

        def _on_step(self) -> bool:
            self.bar.update(1)
            # the gradient step of this env step comes after the callback: the last point is taken after learn()
            if self.num_timesteps % eval_every == 0 and self.num_timesteps < steps:
                evaluation_point(self.num_timesteps)
                self.bar.set_postfix_str(
                    f"RMS {curve.rms_mm[-1]:.3f} mm, return {curve.episode_return[-1]:.1f}", refresh=False
                )
            if max_wall_s is not None and time.perf_counter() - clock["start"] - clock["eval"] > max_wall_s:
                stopped["why"] = f"wall limit {max_wall_s:g} s"
            return not stopped["why"]

        def _on_training_end(self):
            self.bar.close()

    stopped = {"why": ""}
    previous = {}
    if stop_on_signals:
        import signal

        def on_signal(signum, _frame):
            if stopped["why"]:
                raise KeyboardInterrupt
            stopped["why"] = f"signal {signal.Signals(signum).name}"

        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    try:
        evaluation_point(0)
        model.learn(total_timesteps=steps, callback=Progress(), progress_bar=False)
    finally:
        if previous:
            import signal

            for sig, handler in previous.items():
                signal.signal(sig, handler)
    requested, steps = steps, int(model.num_timesteps)
    wall = time.perf_counter() - clock["start"] - clock["eval"]
    policy_path = out / "policy.zip"
    model.save(policy_path)
    final = evaluation_point(steps)
    best_episode = best["episode"]
    if best_episode is not None:
        best_episode = Episode(**{**best_episode.__dict__, "controller": f"{label} (best of curve)"})

    figure_path = plot_curve(
        curve, out / "curve.png", title=f"{label}, sine, plant {plant}, seed {seed}", baseline=baseline
    )
    rows = [final] + ([best_episode] if best_episode is not None else []) + [baseline]
    table_path = write_markdown(rows, out / "evaluation.md", title=f"{label}: {steps} steps, seed {seed}")
    summary = {
        "agent": agent,
        "seed": seed,
        "steps": steps,
        "requested_steps": requested,
        "stopped": stopped["why"] or None,
        "plant": plant,
        "wall_s": wall,
        "evaluation_wall_s": clock["eval"],
        "steps_per_s": steps / wall if wall > 0 else None,
        "options": {
            "eval_every": eval_every,
            "learning_starts": learning_starts,
            "net_arch": arch,
            "batch_size": batch_size,
            "learning_rate": learning_rate,
            "final_learning_rate": final_learning_rate,
            "correction_pa": correction_pa,
            "band_pa": band_pa,
            "pressure_rate_weight": pressure_rate_weight,
            "reward": reward,
            "target_entropy": target_entropy,
            "zero_initial_action": bool(zero_initial_action),
        },
        "rows": [
            {
                "controller": display_name(ep.controller),
                "return": ep.episode_return,
                "rms_mm": ep.error_stats_mm()[0],
                "pressure_rate_rms_kpa_per_s": pressure_rate_rms_kpa_per_s(ep),
                "status": ep.status,
            }
            for ep in rows
        ],
    }
    (out / "evaluation.json").write_text(json.dumps(summary, indent=1))
    with open(table_path, "a") as fh:
        fh.write("pressure-rate RMS [kPa/s] (t >= 1 s): ")
        fh.write(", ".join(f"{display_name(ep.controller)} {pressure_rate_rms_kpa_per_s(ep):.1f}" for ep in rows))
        fh.write("\n")
    return TrainResult(
        agent=agent,
        seed=seed,
        steps=steps,
        wall_s=wall,
        policy_path=policy_path,
        figure_path=figure_path,
        table_path=table_path,
        curve_path=curve_path,
        final=final,
        best=best_episode,
        baseline=baseline,
        curve=curve,
    )


def evaluate_policy(
    policy_path: str | Path,
    agent: str = "sac",
    *,
    plant: str = "C",
    correction_pa: float = DEFAULT_CORRECTION_PA,
    band_pa: float | None = None,
) -> Episode:
    """The evaluation episode of a saved SAC policy (``policy.zip`` of :func:`train`) on the sine.

    Raises
    ------
    ValueError
        An unknown agent or a missing file.
    ImportError
        If stable-baselines3 is missing.
    """
    if agent not in AGENTS:
        raise ValueError(f"Parameter `agent`: must be one of {', '.join(AGENTS)}, got {agent!r}")
    path = Path(policy_path)
    if not path.is_file():
        raise ValueError(f"Parameter `policy_path`: no such file {str(path)!r}")
    try:
        import torch
        from stable_baselines3 import SAC
    except ImportError as exc:
        raise ImportError(f'{exc}; install the learning extra: pip install ".[rl]"') from None
    torch.set_num_threads(1)
    model = SAC.load(path, device="cpu")
    env = make_env(agent, plant=plant, correction_pa=correction_pa, band_pa=band_pa)
    return evaluate(env, lambda obs: model.predict(obs, deterministic=True)[0], AGENT_LABELS[agent], plant)


def summary_table(result: TrainResult) -> str:
    """The evaluation rows of ``result`` as :func:`pm_mujoco.jobs.compare.format_table` prints them."""
    rows = [result.final] + ([result.best] if result.best is not None else []) + [result.baseline]
    return format_table(rows)
