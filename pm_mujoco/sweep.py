"""Robustness sweep: every controller against a family of plants, batched.

The plants (:func:`build_cases`), all built on ``SweepConfig.base_plant`` (default
``PlantConfig()``: set C, Coulomb 2 N, viscous 5 N*s/m):

``corner``
    The 64 corners of the box where each of the six Table 1 coefficients is independently
    ``1 +- spread`` (default 10 %) times its set C value (:func:`~pm_mujoco.params.corner_params`),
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
(:func:`pm_mujoco.batch.run_closed_loop_batch`), ``duration_s`` long.

Metrics and statistics
----------------------
Per run: RMS and max absolute error [mm] over ``t >= t_start_s``, as defined in
:mod:`pm_mujoco.metrics`. A run that fails (divergence, end stop) counts as ``+inf`` in
both. Per controller and reference: the worst case (the largest value), the median and the
95th percentile, where the ``q``-th percentile is the smallest run value ``v`` such that at
least ``q`` % of the runs are ``<= v`` (numpy's ``method="inverted_cdf"``; always one run's
value, and well defined with failed runs). The worst case is the run with the largest RMS
(ties between failed runs: the earliest failure); the worst corner is the same among the
64 corners.

The sweep is cut into tasks (one controller, one reference, up to ``chunk_size`` plants);
:func:`run_sweep` runs them in-process or on any executor with a ``map`` method such as
:class:`pm_mujoco.distributed.DaskExecutor`. A lane of the batched loop does not depend on
which other lanes share its batch, so every executor returns the same numbers, to the bit.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .batch import run_closed_loop_batch
from .params import COEFFICIENT_NAMES, PlantConfig, check_range, corner_params
from .references import make_reference
from .rollout import control_substeps

__all__ = [
    "FAMILIES",
    "LocalExecutor",
    "SweepCase",
    "SweepConfig",
    "SweepResult",
    "build_cases",
    "build_tasks",
    "plot_distributions",
    "plot_worst_trajectories",
    "progress_bar",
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
        Reference names for :func:`~pm_mujoco.references.make_reference`, with their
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
        Most plants per task (one batched loop), >= 1 (default 256).
    nthread : int, optional
        Threads of each batched loop; default ``min(2, os.cpu_count())`` where it runs.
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
    chunk_size: int = 256
    nthread: int | None = None

    def __post_init__(self) -> None:
        from controllers import CONTROLLER_KINDS

        if self.controllers is not None:
            kinds = tuple(self.controllers)
            if not kinds:
                raise ValueError("Parameter `controllers`: must not be empty")
            for kind in kinds:
                if kind not in CONTROLLER_KINDS:
                    raise ValueError(
                        f"Parameter `controllers`: unknown kind {kind!r}; expected some of "
                        f"{', '.join(CONTROLLER_KINDS)}"
                    )
            object.__setattr__(self, "controllers", kinds)
        refs = tuple(self.references)
        if not refs:
            raise ValueError("Parameter `references`: must not be empty")
        for name in refs:
            make_reference(name)  # raises naming the valid ones
        object.__setattr__(self, "references", refs)
        check_range("spread", self.spread, 0.0, 1.0, low_open=True, high_open=True)
        for name in ("n_monte_carlo", "seed", "chunk_size"):
            value = getattr(self, name)
            low = 1 if name == "chunk_size" else 0
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"Parameter `{name}`: must be an integer >= {low}, got {value!r}")
        for name, high in (("coulomb_grid_n", 100.0), ("viscous_grid_ns_per_m", 1000.0)):
            values = tuple(float(check_range(name, v, 0.0, high)) for v in getattr(self, name))
            object.__setattr__(self, name, values)
        if not isinstance(self.base_plant, PlantConfig):
            raise ValueError(f"Parameter `base_plant`: must be a PlantConfig, got {self.base_plant!r}")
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

    cases = build_cases(config) if cases is None else list(cases)
    tasks = []
    for ci, kind in enumerate(config.controller_kinds):
        controller = make_controller(kind, preset=config.preset, control_rate_hz=config.control_rate_hz)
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


class LocalExecutor:
    """Runs tasks one after the other in this process (each batched on its own threads)."""

    def map(self, fn: Callable[..., dict], tasks: Sequence[dict], progress=None) -> list[dict]:
        """``[fn(task, progress) for task in tasks]``; ``progress`` is called with step counts."""
        return [fn(task, progress) for task in tasks]


# -- progress ----------------------------------------------------------------------------------
class _StderrProgress:
    """A one-line progress display on stderr (used when tqdm is not installed)."""

    def __init__(self, total: int, desc: str) -> None:
        self.total, self.desc, self.n, self._shown = total, desc, 0, -1

    def update(self, amount: int) -> None:
        self.n += amount
        percent = int(100 * self.n / self.total) if self.total else 100
        if percent != self._shown:
            self._shown = percent
            sys.stderr.write(f"\r{self.desc}: {percent:3d} %")
            sys.stderr.flush()

    def close(self) -> None:
        sys.stderr.write("\n")
        sys.stderr.flush()


def progress_bar(total: int, desc: str = "sweep", enabled: bool = True):
    """A progress bar with ``update(amount)`` and ``close()``: tqdm if installed, else a stderr line.

    ``None`` when ``enabled`` is False.
    """
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm comes with dm_control
        return _StderrProgress(total, desc)
    return tqdm(total=total, desc=desc, unit="step", unit_scale=True, dynamic_ncols=True, file=sys.stderr)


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
                    "rms_median_mm": _percentile(rms, 50),
                    "rms_p95_mm": _percentile(rms, 95),
                    "max_worst_mm": float(np.max(mx)),
                    "max_median_mm": _percentile(mx, 50),
                    "max_p95_mm": _percentile(mx, 95),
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
                "references": list(cfg.references),
                "spread": cfg.spread,
                "n_monte_carlo": cfg.n_monte_carlo,
                "seed": cfg.seed,
                "coulomb_grid_n": list(cfg.coulomb_grid_n),
                "viscous_grid_ns_per_m": list(cfg.viscous_grid_ns_per_m),
                "duration_s": cfg.duration_s,
                "control_rate_hz": cfg.control_rate_hz,
                "t_start_s": cfg.t_start_s,
            },
            "summary": [{k: _json_float(v) for k, v in row.items()} for row in self.summary()],
            "runs": runs,
        }
        path.write_text(json.dumps(doc, indent=1) + "\n")
        return path

    def to_csv(self, path: str | Path) -> Path:
        """Write one row per run (controller, reference, family, case, metrics)."""
        path = Path(path)
        with path.open("w", newline="") as fh:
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
        return path


def _percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q, method="inverted_cdf"))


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
def run_sweep(
    config: SweepConfig | None = None,
    *,
    executor=None,
    progress: bool = False,
) -> SweepResult:
    """Run the sweep of ``config`` (default ``SweepConfig()``).

    Parameters
    ----------
    config : SweepConfig, optional
    executor : object with ``map(fn, tasks, progress)``, optional
        Where the tasks run: :class:`LocalExecutor` (default, this process) or
        :class:`pm_mujoco.distributed.DaskExecutor`. The numbers do not depend on it.
    progress : bool
        Show a progress bar on stderr (tqdm), counting physics steps of all trajectories.

    Returns
    -------
    SweepResult
    """
    config = SweepConfig() if config is None else config
    executor = LocalExecutor() if executor is None else executor
    cases = build_cases(config)
    tasks = build_tasks(config, cases)
    bar = progress_bar(sum(task_size(t) for t in tasks), enabled=progress)
    try:
        outputs = executor.map(run_task, tasks, None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()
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


# -- plots ----------------------------------------------------------------------------------
_FAMILY_COLOURS = {"corner": "tab:red", "monte-carlo": "tab:blue", "friction": "tab:green"}


def plot_distributions(result: SweepResult, path: str | Path) -> Path:
    """Per reference (columns) and metric (rows: RMS, max error): one strip per controller.

    Each dot is a run, coloured by family, on a log scale; failed runs are drawn as
    crosses at the top. Box: median and the 5th-95th percentile range (inverted CDF).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    nref = len(result.references)
    nctrl = len(result.controller_names)
    fig = Figure(figsize=(4.0 + 1.6 * nctrl * nref, 8.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, nref, squeeze=False)
    rng = np.random.default_rng(0)  # jitter only
    families = np.array([c.family for c in result.cases])
    for ri, ref in enumerate(result.references):
        for row, (metric, label) in enumerate(
            ((result.rms_mm, "RMS error [mm]"), (result.max_abs_mm, "max |error| [mm]"))
        ):
            ax = axes[row, ri]
            finite_all = metric[:, ri][np.isfinite(metric[:, ri])]
            top = float(finite_all.max()) * 3.0 if finite_all.size else 1.0
            for ci in range(nctrl):
                values = metric[ci, ri]
                jitter = ci + rng.uniform(-0.25, 0.25, values.size)
                for fam in FAMILIES:
                    sel = (families == fam) & np.isfinite(values)
                    ax.scatter(
                        jitter[sel],
                        values[sel],
                        s=6,
                        alpha=0.6,
                        color=_FAMILY_COLOURS[fam],
                        label=fam if ci == 0 else None,
                    )
                failed = ~np.isfinite(values)
                if failed.any():
                    ax.scatter(
                        jitter[failed],
                        np.full(failed.sum(), top),
                        marker="x",
                        s=14,
                        color="k",
                        label="failed" if ci == 0 else None,
                    )
                p5, p50, p95 = (_percentile(values, q) for q in (5, 50, 95))
                for v, style in ((p50, "-"), (p95, "--"), (p5, "--")):
                    if math.isfinite(v):
                        ax.hlines(v, ci - 0.35, ci + 0.35, colors="k", linestyles=style, linewidth=1.0)
            ax.set_yscale("log")
            ax.set_xticks(range(nctrl))
            ax.set_xticklabels([_short(n) for n in result.controller_names], rotation=20, fontsize=8)
            ax.set_ylabel(label)
            ax.set_title(f"{ref}: {label.split(' [')[0]}")
            ax.grid(True, axis="y", which="both", alpha=0.3)
            if row == 0 and ri == 0:
                ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(
        f"Robustness sweep: {len(result.cases)} plants (64 corners +-{result.config.spread:.0%}, "
        f"{result.config.n_monte_carlo} Monte Carlo, friction grid); lines: median, 5/95th pct."
    )
    fig.savefig(path, dpi=120)
    return path


def plot_worst_trajectories(result: SweepResult, path: str | Path) -> Path:
    """The worst run of every controller (row pairs) and reference (columns).

    Upper panel: ``x`` and ``xr`` [mm]; lower panel: the error ``x - xr`` [mm], its axis scaled
    to the metrics window (``t >= t_start_s``, unshaded).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    nref = len(result.references)
    nctrl = len(result.controller_names)
    t0 = result.config.t_start_s
    fig = Figure(figsize=(6.0 * nref, 3.2 * nctrl), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2 * nctrl, nref, height_ratios=[2, 1] * nctrl)
    for ci, name in enumerate(result.controller_names):
        for ri, ref in enumerate(result.references):
            w = result.worst[(ci, ri)]
            i = w["index"]
            case = result.cases[i]
            t, x, xr = w["t_s"], 1e3 * w["x_m"], 1e3 * w["xr_m"]
            ax = fig.add_subplot(grid[2 * ci, ri])
            ex = fig.add_subplot(grid[2 * ci + 1, ri], sharex=ax)
            ax.plot(t, xr, "k--", linewidth=1.0, label="reference")
            ax.plot(t, x, color="tab:red", linewidth=1.2, label="x")
            ax.set_ylabel("x [mm]")
            ex.plot(t, x - xr, color="tab:blue", linewidth=0.9)
            ex.set_ylabel("error [mm]")
            window = t >= t0
            if window.any():
                lim = 1.2 * float(np.max(np.abs(x - xr)[window])) or 1e-6
                ex.set_ylim(-lim, lim)
            for a in (ax, ex):
                a.axvspan(t[0], min(t0, t[-1]), color="0.9", zorder=0)
                a.grid(True, alpha=0.3)
            if result.diverged[ci, ri, i]:
                status = f"FAILED at {result.divergence_time_s[ci, ri, i]:.2f} s"
            else:
                status = f"RMS {result.rms_mm[ci, ri, i]:.3g} mm, max {result.max_abs_mm[ci, ri, i]:.3g} mm"
            ax.set_title(f"{_short(name)}, {ref}: worst = {case.label}\n({status})", fontsize=9)
            if ci == 0 and ri == 0:
                ax.legend(fontsize=7, loc="lower right")
            if ci == nctrl - 1:
                ex.set_xlabel("t [s]")
    fig.suptitle("Worst-case runs of the sweep (shaded: before the metrics window)")
    fig.savefig(path, dpi=110)
    return path


def _short(name: str) -> str:
    return name.replace("without observer", "w/o obs.")
