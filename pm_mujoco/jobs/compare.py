"""Compare controllers on every task of :mod:`pm_mujoco.envs.suite` and every plant set.

Each (controller, task, plant) episode runs through dm_control's ``control.Environment``
with the controller wrapped as a policy (:class:`pm_mujoco.envs.policy.ControllerPolicy`). The
controllers are built on set C (:func:`controllers.make_controller` with its defaults); the
plant is C, C1 or C2. ``random_steps`` uses the same seed for every episode, so all
controllers see the same targets.

Reported per episode
--------------------
``return``
    Sum of the task's rewards (each in [0, 1]; at most the number of control steps).
``rms_mm``, ``max_mm``
    RMS and max ``|x - xr|`` [mm] over ``t >= 1 s`` (:mod:`pm_mujoco.core.metrics`; over the
    whole run if it lasts less than 1.5 s).
``status``
    ``ok``, ``end stop at t=... s`` (the task's safety stop: the loop is unstable or the
    target out of reach; the episode ends there) or ``physics error``.
``direct_max_dx_m``
    With ``verify=True``: max ``|x_env - x_direct|`` [m] against
    :func:`pm_mujoco.sim.rollout.run_closed_loop` on the same reference and plant.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from dm_control.rl import control
from tqdm import tqdm

from controllers import CONTROLLER_KINDS, check_controller, make_controller
from controllers.names import display_name
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.friction import as_friction_model
from pm_mujoco.core.metrics import tracking_metrics
from pm_mujoco.core.params import MuscleParams, PlantConfig, check_seed
from pm_mujoco.core.references import Reference
from pm_mujoco.core.rig_profile import task_rig
from pm_mujoco.envs import suite
from pm_mujoco.envs.policy import ControllerPolicy
from pm_mujoco.envs.suite.pneumatic_muscle import make_plant_config
from pm_mujoco.jobs.checkpoint import Checkpoint, StopOnSignals, atomic_write_bytes, run_chunks
from pm_mujoco.sim.rollout import run_closed_loop

__all__ = [
    "PLANTS",
    "TASKS",
    "VERIFY_TOLERANCE_M",
    "Episode",
    "checked_gains_files",
    "checkpoint_config",
    "format_table",
    "plot_episodes",
    "run_comparison",
    "run_episode",
    "summary_rows",
    "write_csv",
    "write_markdown",
]

#: Tasks compared by default (every registered task).
TASKS = suite.TASK_NAMES
#: Plant sets compared by default.
PLANTS = ("C", "C1", "C2")
#: Largest allowed env-vs-direct deviation with ``verify=True`` [m].
VERIFY_TOLERANCE_M = 1.0e-9

_COLUMNS = ("controller", "task", "plant", "return", "steps", "rms_mm", "max_mm", "status", "direct_max_dx_m")


@dataclass
class Episode:
    """One episode, sampled at the control instants ``t_k``.

    Attributes
    ----------
    controller, task, plant : str
        Controller kind, task name, plant set.
    t_s, x_m, xd_m_per_s, xr_m : ndarray
        Time [s], observed position [m] and velocity [m/s], reference [m].
    pressure_pa : ndarray
        Pressure applied from each instant [Pa] (the last one: the policy's answer to the
        final observation, not applied).
    reward : ndarray
        Reward of each step (one fewer than the samples).
    terminated : bool
        The episode ended at an end stop (discount 0) or on a physics error.
    status : str
        ``ok``, ``end stop at t=... s`` or ``physics error: ...``.
    reference : Reference
    direct_max_dx_m : float
        Max ``|x - x_direct|`` [m] (NaN unless verified).
    wall_time_s : float
        Wall-clock time of the episode [s].
    """

    controller: str
    task: str
    plant: str
    t_s: np.ndarray
    x_m: np.ndarray
    xd_m_per_s: np.ndarray
    xr_m: np.ndarray
    pressure_pa: np.ndarray
    reward: np.ndarray
    terminated: bool
    status: str
    reference: Reference | None = None
    direct_max_dx_m: float = math.nan
    wall_time_s: float = math.nan
    meta: dict = field(default_factory=dict)

    @property
    def episode_return(self) -> float:
        """Sum of the rewards."""
        return float(np.sum(self.reward))

    @property
    def n_steps(self) -> int:
        """Number of environment steps."""
        return int(self.reward.size)

    @property
    def error_m(self) -> np.ndarray:
        """``x - xr`` [m]."""
        return self.x_m - self.xr_m

    def error_stats_mm(self) -> tuple[float, float]:
        """(RMS, max) ``|x - xr|`` [mm] over ``t >= 1 s`` (all of a run under 1.5 s); NaN if too short."""
        t_start = 1.0 if self.t_s.size and self.t_s[-1] >= 1.5 else 0.0
        try:
            m = tracking_metrics(self.t_s, self.x_m, self.xr_m, self.pressure_pa, t_start_s=t_start)
        except ValueError:
            return math.nan, math.nan
        return m.rms_mm, m.max_abs_mm


def run_episode(
    env: control.Environment, policy, progress: Callable[[int], object] | None = None
) -> dict[str, np.ndarray | bool | str]:
    """Run one episode of ``env`` with ``policy`` (``TimeStep -> action``); record it.

    The policy is also asked for the final observation (as the direct rollout does), so that
    every sample has a pressure; that last action is not applied. ``progress(1)`` is called
    after every step (it may raise to abandon the episode).

    Returns
    -------
    dict
        ``t_s``, ``x_m``, ``xd_m_per_s``, ``xr_m``, ``pressure_pa``, ``reward`` (arrays),
        ``terminated`` (bool), ``status`` (str).
    """
    task, physics = env.task, env.physics
    dt = env.control_timestep()
    xs, xds, xrs, ps, rs = [], [], [], [], []
    status, terminated = "ok", False
    time_step = env.reset()
    while True:
        obs = time_step.observation
        xs.append(float(obs["position"][0]))
        xds.append(float(obs["velocity"][0]))
        xrs.append(float(obs["reference_position"][0]))
        action = policy(time_step)
        ps.append(task.applied_pressure(action, physics))
        if time_step.last():
            if time_step.discount == 0.0:
                terminated = True
                status = f"end stop at t={(len(xs) - 1) * dt:.2f} s"
            break
        try:
            time_step = env.step(action)
        except control.PhysicsError as exc:
            terminated, status = True, f"physics error: {exc}"
            break
        rs.append(float(time_step.reward))
        if progress is not None:
            progress(1)
    n = len(xs)
    return {
        "t_s": np.arange(n) * dt,
        "x_m": np.array(xs),
        "xd_m_per_s": np.array(xds),
        "xr_m": np.array(xrs),
        "pressure_pa": np.array(ps),
        "reward": np.array(rs),
        "terminated": terminated,
        "status": status,
    }


def _resolve(name: str, spec):
    from pm_mujoco.core.muscle_files import resolve_muscle

    try:
        return resolve_muscle(spec)
    except ValueError as exc:
        raise ParameterError(name, f"{exc}") from None


def _check_plants(values: Sequence[str]) -> tuple[str, ...]:
    """Plant names of :data:`PLANTS` or muscle file paths (each checked now)."""
    values = (values,) if isinstance(values, str) else tuple(values)
    if not values:
        raise ParameterError("plants", f"must name at least one of {', '.join(PLANTS)} or a muscle file")
    for v in values:
        if not isinstance(v, str):
            raise ParameterError("plants", f"each must be one of {', '.join(PLANTS)} or a file path, got {v!r}")
        _resolve("plants", v)
    return values


def _check_names(name: str, values: Sequence[str], allowed: Sequence[str]) -> tuple[str, ...]:
    if isinstance(values, str):
        values = (values,)
    values = tuple(values)
    if not values:
        raise ParameterError(name, f"must name at least one of {', '.join(allowed)}")
    for v in values:
        if v not in allowed:
            raise ParameterError(name, f"unknown {v!r}; valid: {', '.join(allowed)}")
    return values


def run_comparison(
    controllers: Sequence[str] = CONTROLLER_KINDS,
    tasks: Sequence[str] = TASKS,
    plants: Sequence[str] = PLANTS,
    *,
    duration_s: float = 10.0,
    seed: int = 0,
    backend: str = "native",
    verify: bool = False,
    task_kwargs: dict | None = None,
    progress: bool = False,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    stop: StopOnSignals | None = None,
    model: str | MuscleParams = "C",
) -> list[Episode]:
    """Run every controller on every task and plant through the dm_control environment.

    Parameters
    ----------
    controllers : sequence of str
        Kinds of :func:`controllers.make_controller` (default all of ``CONTROLLER_KINDS``).
    tasks : sequence of str
        Task names of :mod:`pm_mujoco.envs.suite` (default all).
    plants : sequence of {"C", "C1", "C2"} or muscle file paths
        Plant sets (default all three), or muscle JSON files (:mod:`pm_mujoco.core.muscle_files`).
    duration_s : float
        Episode length [s], in (0, 1000]; default 10.
    seed : int
        Seed of the task's ``random`` (the ``random_steps`` targets).
    backend : {"native", "hook"}
        Force path.
    verify : bool
        Also run :func:`pm_mujoco.sim.rollout.run_closed_loop` and record ``direct_max_dx_m``.
    task_kwargs : dict, optional
        Further task keyword arguments (e.g. friction).
    progress : bool
        Show a tqdm progress bar of the episodes on stderr.
    checkpoint : str or Path, optional
        A folder where each finished episode is saved at once (:mod:`pm_mujoco.jobs.checkpoint`);
        without ``resume``, the episodes of an earlier comparison there are deleted first.
    resume : bool
        Load the finished episodes in ``checkpoint`` (of the same :func:`checkpoint_config`)
        and run only the others; the result equals an uninterrupted run's (``wall_time_s``
        aside, a loaded episode keeps the one it was run with).
    stop : StopOnSignals, optional
        Polled after every environment step; once set, the episode in progress is abandoned
        and :class:`~pm_mujoco.jobs.checkpoint.Interrupted` is raised.
    model : {"C", "C1", "C2"}, a muscle file path, or MuscleParams
        The controllers' model of the muscle (default set C).

    Returns
    -------
    list of Episode
        In the order controller, task, plant (plant fastest).

    Raises
    ------
    CheckpointError
        ``resume=True`` and no checkpoint, or one of another configuration.
    Interrupted
        On a stop request; the finished episodes are on disk.
    """
    seed = check_seed("seed", seed, allow_none=False, allow_generator=False)
    controllers = tuple(
        check_controller(c, "controllers") for c in ((controllers,) if isinstance(controllers, str) else controllers)
    )
    if not controllers:
        raise ParameterError("controllers", f"must name at least one of {', '.join(CONTROLLER_KINDS)}")
    tasks = _check_names("tasks", tasks, suite.TASK_NAMES)
    plants = _check_plants(plants)
    model_muscle = _resolve("model", model).muscle
    duration = float(duration_s)
    if not 0.0 < duration <= 1000.0:
        raise ParameterError("duration_s", f"must be in (0, 1000] s, got {duration_s!r}")
    if not isinstance(verify, bool):
        raise ParameterError("verify", f"must be a bool, got {verify!r}")
    if not isinstance(resume, bool):
        raise ValueError(f"Parameter `resume`: must be a bool, got {resume!r}")
    if resume and checkpoint is None:
        raise ValueError("Parameter `resume`: needs a `checkpoint` folder to resume from, got checkpoint=None")
    extra = dict(task_kwargs or {})
    rig = task_rig(extra.get("rig"))
    friction = as_friction_model(extra.get("friction_comp"), "friction_comp")
    gains_files = checked_gains_files(
        extra.get("gains_file"), controllers, rig=rig, model=model_muscle, friction=friction
    )
    runs = list(itertools.product(controllers, tasks, plants))
    ckpt = None
    if checkpoint is not None:
        model_name = model if isinstance(model, str) else "custom"
        config = checkpoint_config(
            controllers, tasks, plants, duration, seed, backend, verify, extra, model_muscle, model_name
        )
        ckpt = Checkpoint.open(checkpoint, kind="compare", config=config, n_chunks=len(runs), resume=resume)

    def env_kwargs(plant: str) -> dict:
        return {**extra, "plant": plant, "time_limit": duration, "random": seed, "backend": backend}

    with tqdm(total=len(runs), desc="compare", unit="episode", file=sys.stderr, disable=not progress) as bar:

        def episode(run: tuple[str, str, str], report: Callable[[int], object]) -> dict:
            kind, task_name, plant = run
            bar.set_postfix_str(f"{kind} {task_name} {plant}", refresh=False)
            env = suite.load(task_name, env_kwargs(plant))
            controller = _controller(kind, env.task.gains_files, model_muscle, rig, env.task.controller_friction(kind))
            policy = ControllerPolicy.for_environment(controller, env)
            t0 = time.perf_counter()
            rec = run_episode(env, policy, report)
            wall = time.perf_counter() - t0
            ep = Episode(
                controller=kind,
                task=task_name,
                plant=plant,
                reference=env.task.reference,
                wall_time_s=wall,
                meta={"controller_repr": repr(policy.controller), "backend": backend, "seed": seed},
                **rec,
            )
            if verify:
                config = make_plant_config(
                    plant,
                    extra.get("scales"),
                    extra.get("coulomb_friction_n"),
                    extra.get("viscous_friction_ns_per_m"),
                )
                ep.direct_max_dx_m = _direct_deviation(
                    ep,
                    _controller(kind, gains_files, model_muscle, rig, friction),
                    config,
                    backend,
                    duration,
                    rig,
                    extra.get("physics", "seed"),
                )
            references[run] = ep.reference
            bar.update(1)
            return {f.name: getattr(ep, f.name) for f in dataclasses.fields(ep) if f.name != "reference"}

        references: dict[tuple[str, str, str], Reference] = {}
        if ckpt is not None:
            bar.update(len(ckpt.finished()))
        payloads = run_chunks(episode, runs, checkpoint=ckpt, stop=stop)
    episodes = []
    for run, payload in zip(runs, payloads, strict=True):
        reference = references.get(run)
        if reference is None:  # loaded from the checkpoint: the task's reference, as the episode saw it
            env = suite.load(run[1], env_kwargs(run[2]))
            env.reset()
            reference = env.task.reference
        episodes.append(Episode(reference=reference, **payload))
    return episodes


def checkpoint_config(
    controllers: Sequence[str],
    tasks: Sequence[str],
    plants: Sequence[str],
    duration_s: float,
    seed: int,
    backend: str,
    verify: bool,
    task_kwargs: dict,
    model: MuscleParams | None = None,
    model_name: str = "C",
) -> dict:
    """What a comparison's episodes depend on, as JSON: what a checkpoint must match to resume.

    The arguments of :func:`run_comparison` (``task_kwargs`` values that are not plain JSON by
    their ``repr``), the type, name, parameters and pressure limits of each controller, and
    the versions of pm-mujoco and MuJoCo.
    """
    import mujoco

    from pm_mujoco import __version__

    def plain(value):
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return dataclasses.asdict(value)
        if value is None or isinstance(value, (bool, int, float, str, list, tuple, dict)):
            return value
        return repr(value)

    built = []
    rig = task_rig(task_kwargs.get("rig"))
    friction = as_friction_model(task_kwargs.get("friction_comp"), "friction_comp")
    gains_files = checked_gains_files(
        task_kwargs.get("gains_file"), controllers, rig=rig, model=model, friction=friction
    )
    for kind in controllers:
        c = _controller(kind, gains_files, model, rig, friction)
        built.append(
            {
                "type": type(c).__name__,
                "name": c.name,
                "params": dict(c.params._asdict()),
                "pressure_limits_pa": list(c.pressure_limits_pa),
            }
        )
    return {
        "compare": {
            "controllers": list(controllers),
            "tasks": list(tasks),
            "plants": list(plants),
            "duration_s": float(duration_s),
            "seed": int(seed),
            "backend": backend,
            "verify": bool(verify),
            "task_kwargs": {str(k): plain(v) for k, v in sorted(task_kwargs.items())},
            "model": model_name,
        },
        "controllers": built,
        "versions": {"pm_mujoco": __version__, "mujoco": mujoco.__version__},
    }


def checked_gains_files(
    value, controllers: Sequence[str], flag: str = "task keyword `gains_file`", rig=None, model=None, friction=None
) -> tuple:
    """The gains files of the task keyword ``gains_file``, each serving a compared controller
    at the suite's 100 Hz with the model the comparison builds its controllers on (``model``,
    default set C), on the profile ``rig`` (``None``: the ideal loop), with the friction model
    ``friction`` (task keyword ``friction_comp``; ``None``: none):
    :func:`pm_mujoco.design.gains_file.check_gains_files`.

    Raises
    ------
    ValueError
        One line naming ``flag``: a bad file, or one that serves no compared controller.
    """
    from pm_mujoco.core.params import muscle_set
    from pm_mujoco.design.gains_file import check_gains_files

    files, _gains = check_gains_files(
        value,
        controllers,
        control_rate_hz=100.0,
        model=muscle_set("C") if model is None else model,
        flag=flag,
        rig=rig,
        job="compared",
        friction=friction,
        friction_flag="--friction-comp (task keyword `friction_comp`)",
    )
    return files


def _controller(kind: str, gains_files: Sequence = (), model: MuscleParams | None = None, rig=None, friction=None):
    """``make_controller(kind)`` on ``model`` with the gains of the gains file serving ``kind``, if
    any; on a rig profile (not the ideal loop) its ``rig`` preset; with ``friction`` (a
    :class:`~pm_mujoco.core.friction.FrictionModel`) in the model of the kinds that have one."""
    from controllers.presets import FRICTION_KINDS
    from pm_mujoco.design.gains_file import gains_for_kind

    options = {"model": model, "friction": friction if kind in FRICTION_KINDS else None}
    if rig is not None and not rig.is_ideal:
        options.update(preset="rig", rig=rig)
    gains = gains_for_kind(gains_files, kind)
    return make_controller(kind, gains=gains, gains_source=None if gains is None else "gains file", **options)


def _direct_deviation(
    ep: Episode, controller, config: PlantConfig, backend: str, duration: float, rig=None, physics="seed"
) -> float:
    """Max ``|x_env - x_direct|`` [m] over the common samples (inf if the lengths differ by > 1)."""
    traj = run_closed_loop(
        controller,
        ep.reference,
        config,
        backend=backend,
        duration_s=duration,
        on_divergence="return",
        rig=None if rig is None or rig.is_ideal else rig,
        physics=physics,
    )
    n = min(traj.x_m.size, ep.x_m.size)
    if abs(traj.x_m.size - ep.x_m.size) > 1 or n == 0:
        return math.inf
    return float(np.max(np.abs(traj.x_m[:n] - ep.x_m[:n])))


# -- reporting ---------------------------------------------------------------------------------
def summary_rows(episodes: Sequence[Episode]) -> list[dict]:
    """One dict per episode with the keys of the table (numbers as floats)."""
    rows = []
    for ep in episodes:
        rms, mx = ep.error_stats_mm()
        rows.append(
            {
                "controller": ep.controller,
                "task": ep.task,
                "plant": ep.plant,
                "return": ep.episode_return,
                "steps": ep.n_steps,
                "rms_mm": rms,
                "max_mm": mx,
                "status": ep.status,
                "direct_max_dx_m": ep.direct_max_dx_m,
            }
        )
    return rows


def _fmt(key: str, value) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        if key == "return":
            return f"{value:.1f}"
        if key == "direct_max_dx_m":
            return f"{value:.1e}"
        return f"{value:.3f}"
    return str(value)


def format_table(episodes: Sequence[Episode], *, markdown: bool = True) -> str:
    """The comparison as a Markdown (or plain, aligned) table."""
    rows = summary_rows(episodes)
    columns = [c for c in _COLUMNS if c != "direct_max_dx_m" or any(not math.isnan(r[c]) for r in rows)]
    header = {
        "controller": "controller",
        "task": "task",
        "plant": "plant",
        "return": "return",
        "steps": "steps",
        "rms_mm": "RMS [mm]",
        "max_mm": "max [mm]",
        "status": "status",
        "direct_max_dx_m": "env-direct max|dx| [m]",
    }
    cells = [[header[c] for c in columns]]
    for r in rows:
        cells.append([display_name(r[c]) if c == "controller" else _fmt(c, r[c]) for c in columns])
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    numeric = {"return", "steps", "rms_mm", "max_mm", "direct_max_dx_m"}

    def line(row):
        parts = [row[i].rjust(widths[i]) if columns[i] in numeric else row[i].ljust(widths[i]) for i in range(len(row))]
        return "| " + " | ".join(parts) + " |" if markdown else "  ".join(parts)

    out = [line(cells[0])]
    if markdown:
        out.append(
            "|"
            + "|".join(
                ("-" * (w + 1) + ":") if c in numeric else ("-" * (w + 2)) for c, w in zip(columns, widths, strict=True)
            )
            + "|"
        )
    out.extend(line(row) for row in cells[1:])
    return "\n".join(out)


def write_csv(episodes: Sequence[Episode], path: str | Path) -> Path:
    """Write :func:`summary_rows` as CSV (full precision)."""
    path = Path(path)
    with io.StringIO(newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(_COLUMNS))
        writer.writeheader()
        for row in summary_rows(episodes):
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
        return atomic_write_bytes(path, fh.getvalue().encode())


def write_markdown(episodes: Sequence[Episode], path: str | Path, *, title: str | None = None) -> Path:
    """Write :func:`format_table` with a short legend as Markdown."""
    path = Path(path)
    lines = [f"# {title}", ""] if title else []
    lines += [
        format_table(episodes),
        "",
        "return: sum of the rewards (each in [0, 1], one per 10 ms step); "
        "RMS/max: |x - xr| over t >= 1 s (pm_mujoco.core.metrics).",
        "",
    ]
    return atomic_write_bytes(path, "\n".join(lines).encode())


def plot_episodes(episodes: Sequence[Episode], path: str | Path) -> Path:
    """Tracking error [mm] of every episode (PNG): :func:`pm_mujoco.views.compare_figures.plot_compare_episodes`."""
    from pm_mujoco.views.compare_figures import plot_compare_episodes  # matplotlib only when a figure is asked for

    return plot_compare_episodes(episodes, path)
