"""Robustness sweep: every controller against a family of plants, batched.

The plants (:func:`build_cases`), all built on ``SweepConfig.base_plant`` (default
``PlantConfig()``: set C, Coulomb 2 N, viscous 5 N*s/m):

``corner``
    The 64 corners of the box where each of the six Table 1 coefficients is independently
    ``1 +- spread`` (default 10 %) times its set C value (:func:`~pm_mujoco.core.params.corner_params`),
    labelled e.g. ``"F0+ F1- K0+ K1+ B0- B1-"``.
``monte-carlo``
    ``n_monte_carlo`` points drawn uniformly from the same box with
    ``numpy.random.default_rng(seed)``: the scales of sample ``i`` are row ``i`` of
    ``rng.uniform(1 - spread, 1 + spread, size=(n_monte_carlo, 6))``, in the order
    F0, F1, K0, K1, B0, B1. Labelled ``"mc 000"``, ...
``friction``
    Set C with every pair of Coulomb level (``coulomb_grid_n``) and viscous coefficient
    (``viscous_grid_ns_per_m``).

Every controller of ``SweepConfig.controllers`` (built by :func:`controllers.make_controller`
when the sweep starts, so the current presets are used) runs against every plant on each
reference (the seed's step and sine by default) in the batched closed loop
(:func:`pm_mujoco.sim.batch.run_closed_loop_batch`), ``duration_s`` long.

Metrics and statistics
----------------------
Per run: RMS and max absolute error [mm] over ``t >= t_start_s``, as defined in
:mod:`pm_mujoco.core.metrics`. A run that fails (divergence, end stop) counts as ``+inf`` in
both. Per controller and reference: the worst case (the largest value), the median and the
95th percentile, where the ``q``-th percentile is the smallest run value ``v`` such that at
least ``q`` % of the runs are ``<= v`` (:func:`pm_mujoco.core.metrics.run_percentile`, numpy's
``method="inverted_cdf"``; always one run's value, and well defined with failed runs). The
worst case is the run with the largest RMS (ties between failed runs: the earliest failure);
the worst corner is the same among the 64 corners.

The sweep is cut into tasks (one controller, one reference, up to ``chunk_size`` plants);
:func:`run_sweep` runs them in-process or on any :class:`concurrent.futures.Executor`
(a process pool, or Dask's ``Client.get_executor()``, see :mod:`pm_mujoco.jobs.distributed`),
and puts the results back in task order. A lane of the batched loop does not depend on
which other lanes share its batch, so every executor returns the same numbers, to the bit.

Checkpoints
-----------
With ``run_sweep(..., checkpoint=DIR)`` every finished task is written to ``DIR`` at once
(``manifest.json`` with :func:`checkpoint_config`, and ``chunks/<task index>.npz``; see
:mod:`pm_mujoco.jobs.checkpoint`). ``resume=True`` loads the finished tasks of an interrupted
sweep of the same configuration and runs only the others, on any executor: the result is
the uninterrupted run's, to the bit. ``stop=`` (a :class:`~pm_mujoco.jobs.checkpoint.StopOnSignals`)
stops the sweep between two control periods of the task in progress, which is abandoned,
and raises :class:`~pm_mujoco.jobs.checkpoint.Interrupted`.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.friction import FrictionModel
from pm_mujoco.core.metrics import run_percentile
from pm_mujoco.core.params import COEFFICIENT_NAMES, MuscleParams, PlantConfig, check_range, corner_params
from pm_mujoco.core.physics import PHYSICS_PROFILES
from pm_mujoco.core.references import make_reference
from pm_mujoco.core.rig_profile import Rig, check_rig
from pm_mujoco.jobs.checkpoint import Checkpoint, StopOnSignals, atomic_write_bytes, run_chunks
from pm_mujoco.sim.batch import run_closed_loop_batch
from pm_mujoco.sim.rollout import control_substeps

__all__ = [
    "FAMILIES",
    "SweepCase",
    "SweepConfig",
    "SweepResult",
    "build_cases",
    "build_tasks",
    "checkpoint_config",
    "plot_distributions",
    "plot_worst_trajectories",
    "run_sweep",
    "run_task",
    "task_size",
]

#: Plant families, in the order of :func:`build_cases`.
FAMILIES = ("corner", "monte-carlo", "friction")


@dataclass(frozen=True)
class SweepConfig:
    """What a sweep runs; every field is validated.

    Attributes
    ----------
    controllers : tuple of str, optional
        Kinds for :func:`controllers.make_controller`; ``None`` (default) means all of
        ``controllers.CONTROLLER_KINDS``.
    preset : str
        NDOBC gain preset (default ``"100hz"``).
    references : tuple of str
        Reference names for :func:`~pm_mujoco.core.references.make_reference`, with their
        defaults (the seed's ``"step"`` and ``"sine"``).
    spread : float
        Half-width of the coefficient box (default 0.1 = +-10 %), in (0, 1).
    n_monte_carlo : int
        Monte Carlo samples of the box, >= 0 (default 100).
    seed : int
        Seed of ``numpy.random.default_rng`` for them (default 0).
    coulomb_grid_n : tuple of float
        Coulomb friction levels of the friction grid [N] (default 0, 1, 2, 5, 10).
    viscous_grid_ns_per_m : tuple of float
        Viscous friction coefficients of the friction grid [N*s/m] (default 0, 5, 20).
    base_plant : PlantConfig
        The plant the families vary (default ``PlantConfig()``).
    duration_s : float
        Length of each run [s] (default 10).
    control_rate_hz : float
        Controller rate [Hz] (default 100).
    t_start_s : float
        Start of the metrics window [s] (default 1).
    chunk_size : int
        Most plants per task (one batched loop, one checkpoint chunk), >= 1 (default 64: the
        default sweep's 179 plants make 3 tasks per controller and reference, so an
        interrupt loses at most 64 runs in progress; measured on 2 shared cores, best of 3,
        NDOBC on both references: 17.2 s against 16.3 s with one task of 179 plants).
    nthread : int, optional
        Threads of each batched loop; default ``min(2, os.cpu_count())`` where it runs.
    gains : dict, optional
        Gains by controller kind, e.g. ``{"pid": {"kp": ..., "ki": ..., "kd": ...}}`` (from
        gains files, :mod:`pm_mujoco.design.gains_file`), overriding the preset of those kinds.
    rig : Rig, optional
        Run on this rig profile (:mod:`pm_mujoco.core.rig_profile`); ``None``: the ideal loop.
    physics : {"seed", "realistic"}
        The physics profile of every plant (:mod:`pm_mujoco.core.physics`); default the seed's.
    model : MuscleParams, optional
        The controllers' model of the muscle; ``None``: set C. The plants are varied about
        ``base_plant.muscle`` (e.g. a muscle file's), whatever the model.
    friction : FrictionModel, optional
        Friction in the controllers' model (:mod:`pm_mujoco.core.friction`), for the kinds that
        have a model along the reference (``controllers.presets.FRICTION_KINDS``); ``None``
        (default): none. The plants' friction is unchanged.
    """

    controllers: tuple[str, ...] | None = None
    preset: str = "100hz"
    references: tuple[str, ...] = ("step", "sine")
    spread: float = 0.1
    n_monte_carlo: int = 100
    seed: int = 0
    coulomb_grid_n: tuple[float, ...] = (0.0, 1.0, 2.0, 5.0, 10.0)
    viscous_grid_ns_per_m: tuple[float, ...] = (0.0, 5.0, 20.0)
    base_plant: PlantConfig = field(default_factory=PlantConfig)
    duration_s: float = 10.0
    control_rate_hz: float = 100.0
    t_start_s: float = 1.0
    chunk_size: int = 64
    nthread: int | None = None
    gains: dict[str, dict[str, float]] | None = None
    rig: Rig | None = None
    model: MuscleParams | None = None
    friction: FrictionModel | None = None
    physics: str = "seed"

    def __post_init__(self) -> None:
        from controllers import CONTROLLER_KINDS, check_controller

        check_rig(self.rig)
        if self.friction is not None and not isinstance(self.friction, FrictionModel):
            raise ParameterError("friction", f"must be a FrictionModel or None, got {self.friction!r}")
        if self.physics not in PHYSICS_PROFILES:
            raise ParameterError("physics", f"must be one of {', '.join(PHYSICS_PROFILES)}, got {self.physics!r}")
        if self.model is not None and not isinstance(self.model, MuscleParams):
            raise ParameterError("model", f"must be a MuscleParams or None, got {self.model!r}")
        if self.gains is not None:
            if not isinstance(self.gains, dict):
                raise ParameterError("gains", f"must be a dict of controller kind to gains, got {self.gains!r}")
            for kind, values in self.gains.items():
                if kind not in CONTROLLER_KINDS or kind == "constant" or not isinstance(values, dict):
                    raise ParameterError("gains", f"must map ndobc, ndobc-no-observer or pid to a dict, got {kind!r}")
            object.__setattr__(self, "gains", {k: {n: float(v) for n, v in g.items()} for k, g in self.gains.items()})

        if self.controllers is not None:
            kinds = tuple(self.controllers)
            if not kinds:
                raise ParameterError("controllers", "must not be empty")
            for kind in kinds:
                check_controller(kind, "controllers")  # a built-in kind or a loadable plug-in
            object.__setattr__(self, "controllers", kinds)
        refs = tuple(self.references)
        if not refs:
            raise ParameterError("references", "must not be empty")
        for name in refs:
            make_reference(name)  # raises naming the valid ones
        object.__setattr__(self, "references", refs)
        check_range("spread", self.spread, 0.0, 1.0, low_open=True, high_open=True)
        for name in ("n_monte_carlo", "seed", "chunk_size"):
            value = getattr(self, name)
            low = 1 if name == "chunk_size" else 0
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ParameterError(name, f"must be an integer >= {low}, got {value!r}")
        for name, high in (("coulomb_grid_n", 100.0), ("viscous_grid_ns_per_m", 1000.0)):
            values = tuple(float(check_range(name, v, 0.0, high)) for v in getattr(self, name))
            object.__setattr__(self, name, values)
        if not isinstance(self.base_plant, PlantConfig):
            raise ParameterError("base_plant", f"must be a PlantConfig, got {self.base_plant!r}")
        check_range("duration_s", self.duration_s, 0.0, 1.0e5, low_open=True, unit="s")
        check_range("control_rate_hz", self.control_rate_hz, 0.0, 1.0e4, low_open=True, unit="Hz")
        check_range("t_start_s", self.t_start_s, 0.0, self.duration_s, unit="s")
        if self.nthread is not None:
            check_range("nthread", self.nthread, 1, 1024)

    @property
    def controller_kinds(self) -> tuple[str, ...]:
        """The controller kinds swept (all known kinds if ``controllers`` is ``None``)."""
        from controllers import CONTROLLER_KINDS

        return tuple(CONTROLLER_KINDS) if self.controllers is None else self.controllers


@dataclass(frozen=True)
class SweepCase:
    """One plant of the sweep: its family, a label and the plant."""

    family: str
    label: str
    plant: PlantConfig


def build_cases(config: SweepConfig) -> list[SweepCase]:
    """The sweep's plants: the 64 corners, the Monte Carlo sample, the friction grid."""
    base = config.base_plant
    cases = [
        SweepCase("corner", label, base.replace(muscle=muscle))
        for label, muscle in corner_params(base.muscle, config.spread)
    ]
    rng = np.random.default_rng(config.seed)
    scales = rng.uniform(1.0 - config.spread, 1.0 + config.spread, size=(config.n_monte_carlo, 6))
    for i, row in enumerate(scales):
        muscle = base.muscle.scaled(**{name: float(s) for name, s in zip(COEFFICIENT_NAMES, row, strict=True)})
        cases.append(SweepCase("monte-carlo", f"mc {i:03d}", base.replace(muscle=muscle)))
    for coulomb in config.coulomb_grid_n:
        for viscous in config.viscous_grid_ns_per_m:
            plant = base.replace(coulomb_friction_n=coulomb, viscous_friction_ns_per_m=viscous)
            cases.append(SweepCase("friction", f"friction {coulomb:g} N, {viscous:g} N*s/m", plant))
    return cases


# -- tasks ------------------------------------------------------------------------------------
def _worst_index(rms: np.ndarray, t_div: np.ndarray) -> int:
    """Index of the largest RMS; among failed runs (inf) the earliest failure; then the first."""
    top = np.flatnonzero(rms == np.max(rms))
    if np.isinf(rms[top[0]]) and top.size > 1:
        return int(top[np.argmin(t_div[top])])
    return int(top[0])


def build_tasks(config: SweepConfig, cases: Sequence[SweepCase] | None = None) -> list[dict]:
    """The sweep cut into picklable tasks for :func:`run_task`.

    Controllers are built here, once, with :func:`controllers.make_controller`, and shipped
    as objects: a remote worker runs exactly the controller the caller configured.
    """
    from controllers import make_controller
    from controllers.presets import FRICTION_KINDS

    cases = build_cases(config) if cases is None else list(cases)
    tasks = []
    for ci, kind in enumerate(config.controller_kinds):
        controller = make_controller(
            kind,
            preset=config.preset,
            control_rate_hz=config.control_rate_hz,
            gains=(config.gains or {}).get(kind),
            rig=config.rig,
            model=config.model,
            friction=config.friction if kind in FRICTION_KINDS else None,
        )
        for ri, ref_name in enumerate(config.references):
            reference = make_reference(ref_name)
            for start in range(0, len(cases), config.chunk_size):
                idx = list(range(start, min(start + config.chunk_size, len(cases))))
                tasks.append(
                    {
                        "controller_index": ci,
                        "reference_index": ri,
                        "case_indices": idx,
                        "controller": controller,
                        "reference": reference,
                        "plants": [cases[i].plant for i in idx],
                        "duration_s": config.duration_s,
                        "control_rate_hz": config.control_rate_hz,
                        "t_start_s": config.t_start_s,
                        "nthread": config.nthread,
                        "rig": config.rig,
                        "physics": config.physics,
                    }
                )
    return tasks


def task_size(task: dict) -> int:
    """Physics steps of a task, summed over its trajectories (the progress unit)."""
    nsub = control_substeps(task["control_rate_hz"], task["plants"][0].timestep_s)
    nperiods = round(task["duration_s"] * task["control_rate_hz"])
    return len(task["plants"]) * nperiods * nsub


def run_task(task: dict, progress: Callable[[float], object] | None = None) -> dict:
    """Run one task (a batched loop) and reduce it to metrics and its worst trajectory.

    Returns
    -------
    dict
        ``rms_mm``, ``max_abs_mm``, ``diverged``, ``divergence_time_s`` (arrays over the
        task's plants), ``worst`` (local index and ``t_s``, ``x_m``, ``xr_m``,
        ``pressure_pa`` of the worst run) and the task's indices.
    """
    per_period = len(task["plants"]) * control_substeps(task["control_rate_hz"], task["plants"][0].timestep_s)
    step_progress = None if progress is None else (lambda k: progress(k * per_period))
    n = len(task["plants"])
    result = run_closed_loop_batch(
        task["controller"],
        task["reference"],
        task["plants"],
        control_rate_hz=task["control_rate_hz"],
        duration_s=task["duration_s"],
        nthread=task["nthread"],
        progress=step_progress,
        rig=task.get("rig"),
        physics=task.get("physics", "seed"),
    )
    rms = np.full(n, math.inf)
    max_abs = np.full(n, math.inf)
    for i in range(n):
        if not result.diverged[i]:
            m = result.metrics(i, t_start_s=task["t_start_s"])
            rms[i] = m.rms_mm
            max_abs[i] = m.max_abs_mm
    worst = _worst_index(rms, result.divergence_time_s)
    k = int(result.n_samples[worst])
    return {
        "controller_index": task["controller_index"],
        "reference_index": task["reference_index"],
        "case_indices": list(task["case_indices"]),
        "controller_name": result.meta[0]["controller"],
        "rms_mm": rms,
        "max_abs_mm": max_abs,
        "diverged": result.diverged.copy(),
        "divergence_time_s": result.divergence_time_s.copy(),
        "worst": {
            "index": worst,
            "t_s": result.t_s[:k].copy(),
            "x_m": result.x_m[worst, :k].copy(),
            "xr_m": result.xr_m[worst, :k].copy(),
            "pressure_pa": result.pressure_pa[worst, :k].copy(),
        },
    }


# -- the result -----------------------------------------------------------------------------
@dataclass
class SweepResult:
    """All runs of a sweep.

    Attributes
    ----------
    config : SweepConfig
    cases : list of SweepCase
    controller_names : list of str
        Display names of the controllers, in the order of ``config.controller_kinds``.
    rms_mm, max_abs_mm : numpy.ndarray
        ``(n_controllers, n_references, n_cases)`` [mm]; ``inf`` for failed runs.
    diverged : numpy.ndarray
        Same shape, bool.
    divergence_time_s : numpy.ndarray
        Same shape [s], NaN where the run did not fail.
    worst : dict
        ``(controller_index, reference_index)`` -> the worst run: ``index`` (case index),
        ``t_s``, ``x_m``, ``xr_m``, ``pressure_pa``.
    """

    config: SweepConfig
    cases: list
    controller_names: list
    rms_mm: np.ndarray
    max_abs_mm: np.ndarray
    diverged: np.ndarray
    divergence_time_s: np.ndarray
    worst: dict

    @property
    def references(self) -> tuple[str, ...]:
        """Reference names, in index order."""
        return self.config.references

    def family_indices(self, family: str) -> np.ndarray:
        """Case indices of one family (``"corner"``, ``"monte-carlo"``, ``"friction"``)."""
        return np.array([i for i, c in enumerate(self.cases) if c.family == family], dtype=int)

    def summary(self) -> list[dict]:
        """One row per controller and reference; see the module docstring for the definitions."""
        rows = []
        corners = self.family_indices("corner")
        for ci, kind in enumerate(self.config.controller_kinds):
            for ri, ref in enumerate(self.references):
                rms, mx = self.rms_mm[ci, ri], self.max_abs_mm[ci, ri]
                t_div = self.divergence_time_s[ci, ri]
                worst = _worst_index(rms, t_div)
                row = {
                    "controller": kind,
                    "controller_name": self.controller_names[ci],
                    "reference": ref,
                    "n_runs": int(rms.size),
                    "n_failed": int(self.diverged[ci, ri].sum()),
                    "rms_worst_mm": float(rms[worst]),
                    "rms_median_mm": run_percentile(rms, 50),
                    "rms_p95_mm": run_percentile(rms, 95),
                    "max_worst_mm": float(np.max(mx)),
                    "max_median_mm": run_percentile(mx, 50),
                    "max_p95_mm": run_percentile(mx, 95),
                    "worst_case": self.cases[worst].label,
                    "worst_family": self.cases[worst].family,
                }
                if corners.size:
                    wc = corners[_worst_index(rms[corners], t_div[corners])]
                    row["worst_corner"] = self.cases[wc].label
                    row["worst_corner_rms_mm"] = float(rms[wc])
                    row["worst_corner_max_mm"] = float(mx[wc])
                rows.append(row)
        return rows

    def format_table(self) -> str:
        """The summary as a fixed-width text table (mm)."""
        head = (
            f"{'controller':<34} {'ref':<5} {'fail':>6} | {'RMS worst':>9} {'median':>8} {'p95':>8} | "
            f"{'max worst':>9} {'median':>8} {'p95':>8} | worst corner (RMS mm)"
        )
        lines = [head, "-" * len(head)]
        for r in self.summary():
            lines.append(
                f"{r['controller_name']:<34.34} {r['reference']:<5} {r['n_failed']:>2}/{r['n_runs']:<3} | "
                f"{_fmt(r['rms_worst_mm']):>9} {_fmt(r['rms_median_mm']):>8} {_fmt(r['rms_p95_mm']):>8} | "
                f"{_fmt(r['max_worst_mm']):>9} {_fmt(r['max_median_mm']):>8} {_fmt(r['max_p95_mm']):>8} | "
                f"{r.get('worst_corner', '-')} ({_fmt(r.get('worst_corner_rms_mm', math.nan))})"
                + ("" if r["worst_family"] == "corner" else f"; worst overall: {r['worst_case']}")
            )
        return "\n".join(lines)

    def to_json(self, path: str | Path) -> Path:
        """Write the summary, the configuration and every run's metrics as JSON (inf -> null)."""
        path = Path(path)
        runs = []
        for ci, kind in enumerate(self.config.controller_kinds):
            for ri, ref in enumerate(self.references):
                for i, case in enumerate(self.cases):
                    runs.append(
                        {
                            "controller": kind,
                            "reference": ref,
                            "family": case.family,
                            "case": case.label,
                            "rms_mm": _json_float(self.rms_mm[ci, ri, i]),
                            "max_abs_mm": _json_float(self.max_abs_mm[ci, ri, i]),
                            "failed": bool(self.diverged[ci, ri, i]),
                            "failure_time_s": _json_float(self.divergence_time_s[ci, ri, i]),
                        }
                    )
        cfg = self.config
        doc = {
            "config": {
                "controllers": list(cfg.controller_kinds),
                "preset": cfg.preset,
                **({} if cfg.rig is None else {"rig": cfg.rig.as_dict()}),
                **({} if cfg.physics == "seed" else {"physics": cfg.physics}),
                **({} if cfg.model is None else {"model": dataclasses.asdict(cfg.model)}),
                **(
                    {}
                    if cfg.base_plant.muscle == PlantConfig().muscle
                    else {"plant_muscle": dataclasses.asdict(cfg.base_plant.muscle)}
                ),
                "references": list(cfg.references),
                "spread": cfg.spread,
                "n_monte_carlo": cfg.n_monte_carlo,
                "seed": cfg.seed,
                "coulomb_grid_n": list(cfg.coulomb_grid_n),
                "viscous_grid_ns_per_m": list(cfg.viscous_grid_ns_per_m),
                "duration_s": cfg.duration_s,
                "control_rate_hz": cfg.control_rate_hz,
                "t_start_s": cfg.t_start_s,
                **({} if cfg.gains is None else {"gains": cfg.gains}),
                **({} if cfg.friction is None else {"friction": cfg.friction.to_dict()}),
            },
            "summary": [{k: _json_float(v) for k, v in row.items()} for row in self.summary()],
            "runs": runs,
        }
        return atomic_write_bytes(path, (json.dumps(doc, indent=1) + "\n").encode())

    def to_csv(self, path: str | Path) -> Path:
        """Write one row per run (controller, reference, family, case, metrics)."""
        path = Path(path)
        with io.StringIO(newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(
                [
                    "controller",
                    "reference",
                    "family",
                    "case",
                    "rms_mm",
                    "max_abs_mm",
                    "failed",
                    "failure_time_s",
                ]
            )
            for ci, kind in enumerate(self.config.controller_kinds):
                for ri, ref in enumerate(self.references):
                    for i, case in enumerate(self.cases):
                        writer.writerow(
                            [
                                kind,
                                ref,
                                case.family,
                                case.label,
                                repr(float(self.rms_mm[ci, ri, i])),
                                repr(float(self.max_abs_mm[ci, ri, i])),
                                int(self.diverged[ci, ri, i]),
                                repr(float(self.divergence_time_s[ci, ri, i])),
                            ]
                        )
            return atomic_write_bytes(path, fh.getvalue().encode())


def _fmt(v: float) -> str:
    if math.isinf(v):
        return "FAIL"
    if math.isnan(v):
        return "-"
    return f"{v:.4g}"


def _json_float(v):
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


# -- the sweep --------------------------------------------------------------------------------
def checkpoint_config(config: SweepConfig, tasks: Sequence[dict] | None = None) -> dict:
    """Everything a sweep's numbers depend on, as JSON: what a checkpoint must match to resume.

    ``sweep`` holds the fields of ``config`` except ``nthread`` (threads do not change the
    numbers), with ``controllers`` spelled out; ``controllers`` the type, display name,
    parameters and pressure limits of each built controller (so a resume after a change of
    the presets is refused); ``references`` each reference's ``repr``; ``versions`` those of
    pm-mujoco and MuJoCo. Executors and thread counts are not part of it: a sweep started on
    Dask can be resumed locally, and the other way round.
    """
    import mujoco

    from pm_mujoco import __version__

    tasks = build_tasks(config) if tasks is None else tasks
    fields = {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.name != "nthread"}
    if fields["gains"] is None:  # the manifest of a sweep with presets only is as it was
        del fields["gains"]
    if fields["rig"] is None:  # likewise for the ideal loop
        del fields["rig"]
    else:
        fields["rig"] = config.rig.as_dict()
    if fields["physics"] == "seed":  # and for the seed's physics
        del fields["physics"]
    if fields["model"] is None:  # and for the controllers' default model, set C
        del fields["model"]
    else:
        fields["model"] = dataclasses.asdict(config.model)
    if fields["friction"] is None:  # and without friction in the model
        del fields["friction"]
    else:
        fields["friction"] = config.friction.to_dict()
    fields["controllers"] = list(config.controller_kinds)
    fields["base_plant"] = dataclasses.asdict(config.base_plant)
    controllers: dict[int, dict] = {}
    references: dict[int, str] = {}
    for task in tasks:
        c = task["controller"]
        controllers.setdefault(
            task["controller_index"],
            {
                "type": type(c).__name__,
                "name": c.name,
                # a plug-in without a law function has no named-tuple params: its repr stands for them
                "params": dict(c.params._asdict()) if hasattr(c.params, "_asdict") else {"repr": repr(c)},
                "pressure_limits_pa": list(c.pressure_limits_pa),
            },
        )
        references.setdefault(task["reference_index"], repr(task["reference"]))
    return {
        "sweep": fields,
        "controllers": [controllers[i] for i in sorted(controllers)],
        "references": [references[i] for i in sorted(references)],
        "versions": {"pm_mujoco": __version__, "mujoco": mujoco.__version__},
    }


def run_sweep(
    config: SweepConfig | None = None,
    *,
    executor: Executor | None = None,
    progress: bool = False,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    stop: StopOnSignals | None = None,
    broadcast: Callable[..., object] | None = None,
) -> SweepResult:
    """Run the sweep of ``config`` (default ``SweepConfig()``).

    Parameters
    ----------
    config : SweepConfig, optional
    executor : concurrent.futures.Executor, optional
        Where the tasks run (:func:`run_task` is submitted once per task): e.g. a
        ``ProcessPoolExecutor`` or Dask's ``Client.get_executor()``. Default: one after the
        other in this process. Results are put back in task order, so the numbers do not
        depend on the executor or on the order in which tasks finish. A task lost with a
        Dask worker is re-run by Dask.
    progress : bool
        Show a tqdm progress bar on stderr, counting the physics steps of all trajectories
        (in-process: as they run; on an executor: as tasks finish).
    checkpoint : str or Path, optional
        A folder where each finished task is saved at once (:mod:`pm_mujoco.jobs.checkpoint`).
        Without ``resume``, chunks of an earlier sweep there are deleted first.
    resume : bool
        Load the finished tasks in ``checkpoint`` and run only the others. The checkpoint
        must be of the same :func:`checkpoint_config`.
    stop : StopOnSignals, optional
        Polled after every control period (in-process) or every 0.1 s (executor); once it
        is set, the sweep stops and raises :class:`~pm_mujoco.jobs.checkpoint.Interrupted`.
    broadcast : callable, optional
        On Dask, ``client.run``: on a stop, the tasks running on the workers end within a
        control period too, instead of running to their end (see
        :func:`~pm_mujoco.jobs.checkpoint.run_chunks`).

    Returns
    -------
    SweepResult

    Raises
    ------
    CheckpointError
        ``resume=True`` and no checkpoint in the folder, or one of another configuration
        (the message names the first differing setting).
    Interrupted
        On a stop request; the finished tasks are on disk.
    """
    config = SweepConfig() if config is None else config
    if not isinstance(resume, bool):
        raise ValueError(f"Parameter `resume`: must be a bool, got {resume!r}")
    if resume and checkpoint is None:
        raise ValueError("Parameter `resume`: needs a `checkpoint` folder to resume from, got checkpoint=None")
    cases = build_cases(config)
    tasks = build_tasks(config, cases)
    ckpt = None
    if checkpoint is not None:
        ckpt = Checkpoint.open(
            checkpoint, kind="sweep", config=checkpoint_config(config, tasks), n_chunks=len(tasks), resume=resume
        )
    total = sum(task_size(t) for t in tasks)
    with tqdm(total=total, desc="sweep", unit="step", unit_scale=True, file=sys.stderr, disable=not progress) as bar:
        outputs = run_chunks(
            run_task,
            tasks,
            checkpoint=ckpt,
            executor=executor,
            stop=stop,
            progress=bar.update,
            task_size=task_size,
            broadcast=broadcast,
        )
    return _assemble(config, cases, outputs)


def _assemble(config: SweepConfig, cases: list[SweepCase], outputs: Iterable[dict]) -> SweepResult:
    shape = (len(config.controller_kinds), len(config.references), len(cases))
    rms = np.full(shape, np.nan)
    mx = np.full(shape, np.nan)
    div = np.zeros(shape, dtype=bool)
    t_div = np.full(shape, np.nan)
    names = [""] * shape[0]
    worst: dict = {}
    for out in outputs:
        ci, ri, idx = out["controller_index"], out["reference_index"], np.asarray(out["case_indices"])
        names[ci] = out["controller_name"]
        rms[ci, ri, idx] = out["rms_mm"]
        mx[ci, ri, idx] = out["max_abs_mm"]
        div[ci, ri, idx] = out["diverged"]
        t_div[ci, ri, idx] = out["divergence_time_s"]
        cand = dict(out["worst"])
        cand["index"] = int(idx[cand["index"]])
        key = (ci, ri)
        if key not in worst:
            worst[key] = cand
        else:
            a, b = worst[key]["index"], cand["index"]
            pair = np.array([a, b])
            pick = pair[_worst_index(rms[ci, ri, pair], t_div[ci, ri, pair])]
            if pick == b:
                worst[key] = cand
    if np.isnan(rms).any():
        raise RuntimeError("the executor did not return every task of the sweep")
    return SweepResult(config, list(cases), names, rms, mx, div, t_div, worst)


# -- plots (drawn by pm_mujoco.views.sweep_figures; matplotlib is imported only when a figure is asked for) --
def plot_distributions(result: SweepResult, path: str | Path) -> Path:
    """Strips of every run's RMS and max error [mm]: :func:`pm_mujoco.views.sweep_figures.plot_sweep_distributions`."""
    from pm_mujoco.views.sweep_figures import plot_sweep_distributions

    return plot_sweep_distributions(result, path, families=FAMILIES)


def plot_worst_trajectories(result: SweepResult, path: str | Path) -> Path:
    """The worst run of every controller and reference (:mod:`pm_mujoco.views.sweep_figures`)."""
    from pm_mujoco.views.sweep_figures import plot_sweep_worst_trajectories

    return plot_sweep_worst_trajectories(result, path)
