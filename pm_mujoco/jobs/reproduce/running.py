"""Run the scenarios of :mod:`pm_mujoco.jobs.reproduce.scenarios` and turn each run into a row.

:func:`run_scenarios` runs every scenario (no files written): one closed loop each,
recording the true lumped disturbance, plus the sampled-data spectral radius of every
(controller, preset, plant, rate), computed once (:class:`SpectralRadii`). Each run gives
a row (a dict, :func:`scenario_row`), the JSON row of ``metrics.json``.

JSON row fields
---------------
``scenario``
    Identifier ``controller/preset/plant/reference/rate``, e.g. ``ndobc/100hz/C1/sine/100Hz``.
``group``
    ``"seed"`` (the seed's scenarios), ``"rig"`` (the same on the rig profile),
    ``"100hz-finding"`` (the extra paper-gain runs), ``"realistic"`` (the rig presets on the
    realistic physics, at most :data:`~pm_mujoco.jobs.reproduce.scenarios.REALISTIC_DURATION_S`
    long, no spectral radius: see ``pm-mujoco margins --physics``) or ``"friction"`` (friction
    in the controller's model).
``controller``
    ``"ndobc"``, ``"ndobc-no-observer"``, ``"pid"``, ``"pid-plain"`` or ``"adrc"``
    (:func:`controllers.presets.make_controller`).
``physics``, ``friction_comp``
    The plant's physics profile (``"seed"``, or the realistic group's) and whether the
    controller's model has friction.
``preset``
    NDOBC gain preset (``"100hz"``, ``"paper"``); ``null`` for PID.
``gains``
    The gains used, read from ``NDOBC_PRESETS``/``PID_GAINS`` at run time.
``plant``
    Table 1 set of the simulated plant: ``"C"``, ``"C1"`` (0.9*C) or ``"C2"`` (1.1*C).
``controller_model``
    Table 1 set of the controller's model: always ``"C"``.
``reference``, ``reference_description``
    ``"step"`` or ``"sine"``, and its full description.
``rate_hz``
    Control rate [Hz].
``diverged``, ``divergence_time_s``, ``divergence_message``
    Whether the run hit the rollout's safety stop, when [s] (``null`` if not) and why.
``spectral_radius``
    Spectral radius of the sampled-data loop linearised at a constant 15 mm reference, on this
    row's plant (Coulomb friction left out) at this row's rate; < 1 is stable; ``null`` if the
    analysis found no unsaturated fixed point.
``saturated_samples``, ``samples``
    Control samples whose command hit the pressure limits; samples recorded.
``rms_mm`` ... ``t_start_s``
    Every field of :meth:`pm_mujoco.core.metrics.TrackingMetrics.to_dict` (definitions there);
    all ``null`` for a diverged run (a truncated run has no meaningful metrics).
``observer_error_rms_n``
    RMS over ``t >= t_start_s`` of ``w_hat - w`` [N], the observer's estimate minus the true
    lumped disturbance; ``null`` for controllers without observer and for diverged runs.

In memory a row also holds ``"_metrics"``, the :class:`~pm_mujoco.core.metrics.TrackingMetrics`
(``None`` if diverged), which keeps ``inf`` and NaN apart for the tables; keys starting
with ``_`` are dropped before writing.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TextIO

import numpy as np

from controllers.vectorized import MixedLanes
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.metrics import TrackingMetrics
from pm_mujoco.core.params import PlantConfig, check_range, muscle_set
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.design.stability import lane_spectral_radii, sampled_data_stability
from pm_mujoco.jobs.checkpoint import Checkpoint, StopOnSignals, run_chunks
from pm_mujoco.jobs.reproduce.scenarios import (
    CONTROLLER_MODEL,
    MIXED_GROUPS,
    REALISTIC_DURATION_S,
    REFERENCES,
    STABILITY_REFERENCE_M,
    T_START_S,
    Scenario,
    make_scenario_controller,
    scenario_gains,
    scenario_plant,
    scenario_rig,
    scenarios,
)
from pm_mujoco.sim.batch import _CHANNELS, run_closed_loop_batch
from pm_mujoco.sim.rollout import Trajectory

__all__ = [
    "METRIC_FIELDS",
    "ROW_FIELDS",
    "SpectralRadii",
    "check_base_config",
    "check_duration",
    "checkpoint_config",
    "find_row",
    "group_controller",
    "group_duration",
    "progress",
    "run_group",
    "run_scenarios",
    "scenario_groups",
    "scenario_row",
]

#: Metric fields, in TrackingMetrics order.
METRIC_FIELDS = tuple(f.name for f in dataclasses.fields(TrackingMetrics))

#: Every JSON row field and its meaning (also written into metrics.json as "fields").
ROW_FIELDS: dict[str, str] = {
    "scenario": "identifier controller/preset/plant/reference/rate",
    "group": "'seed' (the seed's scenarios, ideal loop), 'rig' (the same on the rig profile), "
    "'100hz-finding' (paper gains at 100 Hz and 1 kHz), 'realistic' (the rig presets on the realistic "
    "physics) or 'friction' (friction in the controller's model)",
    "profile": "'ideal' (exact state, instant pressure) or 'rig' (pm_mujoco.core.rig_profile.RIG)",
    "controller": "make_controller kind: ndobc, ndobc-no-observer, pid (inverse-model feedforward), pid-plain or adrc",
    "preset": "gain preset (100hz, paper, rig); null for the PIDs in the ideal loop",
    "gains": "gains used, read from controllers.presets at run time",
    "plant": "Table 1 set of the simulated plant (C, C1 = 0.9*C, C2 = 1.1*C)",
    "controller_model": "Table 1 set of the controller's model (always C)",
    "reference": "step or sine",
    "reference_description": "full description of the reference",
    "rate_hz": "control rate [Hz]",
    "physics": "the plant's physics profile (pm_mujoco.core.physics): seed, or the realistic group's",
    "friction_comp": "true if the controller's model has friction (controllers.presets.make_controller friction=True)",
    "diverged": "true if the run hit the safety stop (end stop, non-finite state, MuJoCo warning)",
    "divergence_time_s": "time of the safety stop [s]; null if none",
    "divergence_message": "why the run stopped; null if it did not",
    "spectral_radius": "sampled-data spectral radius at a 15 mm hold on this plant and rate "
    "(< 1 stable; Coulomb friction left out); null if no unsaturated fixed point, and off the seed's "
    "physics (the linearisation has no chamber or hysteresis state)",
    "saturated_samples": "control samples whose command hit the pressure limits",
    "samples": "samples recorded",
    "rms_mm": "RMS error over t >= t_start_s [mm] (null if diverged)",
    "max_abs_mm": "max |error| over the window [mm] (null if diverged)",
    "final_error_mm": "signed error at the last sample [mm] (null if diverged)",
    "overshoot_percent": "step overshoot [%] (null if not a step or diverged)",
    "settling_time_s": "2 % settling time [s] (null if not a step, never settled or diverged)",
    "pressure_min_kpa": "min applied pressure over the window [kPa] (null if diverged)",
    "pressure_max_kpa": "max applied pressure over the window [kPa] (null if diverged)",
    "pressure_rate_rms_kpa_per_s": "RMS pressure rate over the window [kPa/s] (null if diverged)",
    "t_start_s": "start of the metrics window [s] (null if diverged)",
    "observer_error_rms_n": "RMS of observer estimate minus true lumped disturbance over the window [N] "
    "(null without observer or if diverged)",
    "start_overshoot_percent": "start transient (t < 1 s): overshoot past the reference relative to the "
    "start's jump [%] (pm_mujoco.core.metrics.transient_metrics)",
    "start_pressure_peak_kpa": "start transient: highest applied pressure [kPa]",
    "start_pressure_low_kpa": "start transient: lowest applied pressure [kPa]",
    "start_time_at_limit_s": "start transient: time at a supply limit [s]",
    "start_bang_bang": "start transient: both supply limits reached",
}

#: The start-transient fields of a row and their TransientMetrics attributes.
START_FIELDS = {
    "start_overshoot_percent": "overshoot_percent",
    "start_pressure_peak_kpa": "pressure_peak_kpa",
    "start_pressure_low_kpa": "pressure_low_kpa",
    "start_time_at_limit_s": "time_at_limit_s",
    "start_bang_bang": "bang_bang",
}


def progress(stream: TextIO | None, text: str) -> None:
    """Write one progress line to ``stream`` (nothing if ``None``)."""
    if stream is not None:
        stream.write(text + "\n")
        stream.flush()


def check_duration(duration_s: float) -> float:
    """``duration_s`` [s] if in [1.1, 3600] (metrics use ``t >= 1 s``); else ValueError naming it."""
    return check_range("duration_s", duration_s, 1.1, 3600.0, unit="s")


def check_base_config(base_config: PlantConfig | None) -> PlantConfig:
    """``base_config``, default ``PlantConfig()``; ValueError naming it if it is no PlantConfig."""
    base = PlantConfig() if base_config is None else base_config
    if not isinstance(base, PlantConfig):
        raise ParameterError("base_config", f"must be a PlantConfig, got {type(base).__name__}")
    return base


def find_row(rows: Sequence[dict], **match) -> dict | None:
    """The first row whose fields equal ``match``, or ``None``."""
    for r in rows:
        if all(r[k] == v for k, v in match.items()):
            return r
    return None


class SpectralRadii:
    """The sampled-data spectral radius per :meth:`Scenario.stability_key`, each computed once.

    Attributes
    ----------
    elapsed_s : float
        Wall-clock time spent in the analysis so far [s].
    """

    def __init__(self) -> None:
        self._cache: dict[tuple, float | None] = {}
        self.elapsed_s = 0.0

    def __call__(self, sc: Scenario, config: PlantConfig) -> float | None:
        """The radius of ``sc`` on ``config`` at a constant 15 mm reference; ``None`` if no fixed point."""
        key = sc.stability_key()
        if key not in self._cache:
            t0 = time.perf_counter()
            self._cache[key] = self._compute(sc, config)
            self.elapsed_s += time.perf_counter() - t0
        return self._cache[key]

    @staticmethod
    def _compute(sc: Scenario, config: PlantConfig) -> float | None:
        if sc.physics != "seed":  # the period map has no chamber, regulator or hysteresis state
            return None
        rig = scenario_rig(sc)
        if rig is not None:  # the period map with the rig's sensor memory and valve
            radius = lane_spectral_radii(
                make_scenario_controller(sc, config),
                [rig.plant_config(config)],
                [STABILITY_REFERENCE_M],
                sensor=rig.sensor(),
            )[0]
            return float(radius) if math.isfinite(radius) else None
        try:
            res = sampled_data_stability(
                make_scenario_controller(sc, config),
                config,
                control_rate_hz=sc.rate_hz,
                reference_m=STABILITY_REFERENCE_M,
            )
        except RuntimeError:
            return None
        return res.spectral_radius if math.isfinite(res.spectral_radius) else None


def scenario_groups(scs: Sequence[Scenario]) -> list[list[Scenario]]:
    """The scenarios that share a batch, in run order: one group per controller, preset and rate,
    and one per group of :data:`~pm_mujoco.jobs.reproduce.scenarios.MIXED_GROUPS` (its controllers
    side by side, :class:`controllers.vectorized.MixedLanes`)."""
    groups: dict[tuple, list[Scenario]] = {}
    for sc in scs:
        key = (sc.group,) if sc.group in MIXED_GROUPS else (sc.controller, sc.preset, sc.rate_hz)
        groups.setdefault(key, []).append(sc)
    return list(groups.values())


def group_duration(members: Sequence[Scenario], duration_s: float) -> float:
    """The simulated time of a group [s]: ``duration_s``, at most
    :data:`~pm_mujoco.jobs.reproduce.scenarios.REALISTIC_DURATION_S` off the seed's physics."""
    if members[0].physics != "seed":
        return min(float(duration_s), REALISTIC_DURATION_S)
    return float(duration_s)


def group_controller(members: Sequence[Scenario], configs: Sequence[PlantConfig]):
    """The controller of a group's batch: the scenarios' one controller, or, when they differ,
    :class:`~controllers.vectorized.MixedLanes` with one controller per distinct
    :attr:`~pm_mujoco.jobs.reproduce.scenarios.Scenario.controller_key`."""
    keys = {sc.controller_key for sc in members}
    if len(keys) == 1:
        return make_scenario_controller(members[0], configs[0])
    made: dict[tuple, object] = {}
    for sc, config in zip(members, configs, strict=True):
        if sc.controller_key not in made:
            made[sc.controller_key] = make_scenario_controller(sc, config)
    return MixedLanes([made[sc.controller_key] for sc in members])


def run_group(task: dict, report: Callable[[int], object] | None = None) -> dict:
    """One group of :func:`scenario_groups`: its batch (the plants and references of its scenarios
    as lanes, each equal to the scalar run bit for bit) and the spectral radius of each scenario.

    ``task`` holds ``"scenarios"``, ``"base"`` (PlantConfig) and ``"duration_s"``; ``report`` is
    called after every control period. Returns a checkpoint chunk
    (:class:`~pm_mujoco.jobs.checkpoint.Checkpoint`): per lane ``i``, ``lanes/<i>/`` with every
    recorded channel, the divergence, the metadata and flags as JSON, and the radius; and the
    wall-clock times ``rollout_s`` (of the batch) and ``stability_s``, kept apart from the results.
    """
    members, base = task["scenarios"], task["base"]
    configs = [scenario_plant(sc, base) for sc in members]
    t0 = time.perf_counter()
    result = run_closed_loop_batch(
        group_controller(members, configs),
        [REFERENCES[sc.reference] for sc in members],
        configs,
        control_rate_hz=members[0].rate_hz,
        duration_s=group_duration(members, task["duration_s"]),
        record_true_disturbance=True,
        controller_model=muscle_set(CONTROLLER_MODEL),
        progress=report,
        rig=scenario_rig(members[0]),
        physics=members[0].physics,
        # a chamber is stepped one physics step at a time: one thread spares a sync per step (same results)
        nthread=1 if members[0].physics != "seed" else None,
    )
    rollout_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    radii = SpectralRadii()
    lanes = {}
    for i, (sc, config) in enumerate(zip(members, configs, strict=True)):
        traj = result.trajectory(i)
        rho = radii(sc, config)
        lane = {"t_s": traj.t_s, **{name: getattr(traj, name) for name in _CHANNELS}}
        for name in ("x_measured_m", "xd_measured_m_per_s", "chamber_pressure_pa"):  # empty without
            lane[name] = np.full(0, np.nan) if getattr(traj, name) is None else getattr(traj, name)
        lane.update(
            diverged=bool(traj.diverged),
            divergence="" if traj.divergence is None else str(traj.divergence),
            has_divergence=traj.divergence is not None,
            divergence_time_s=float(traj.divergence_time_s),
            meta=json.dumps(traj.meta, sort_keys=True),
            spectral_radius=math.nan if rho is None else float(rho),
            has_spectral_radius=rho is not None,
        )
        lanes[str(i)] = lane
    return {"lanes": lanes, "rollout_s": rollout_s, "stability_s": time.perf_counter() - t0}


def _channel(lane: dict, name: str) -> np.ndarray | None:
    """An optional channel of a lane: ``None`` when it was stored empty (or not at all)."""
    values = lane.get(name)
    return np.asarray(values) if values is not None and np.size(values) else None


def _lane_run(sc: Scenario, lane: dict) -> tuple[Trajectory, float | None, dict]:
    """The trajectory, radius and controller flags of one lane of a :func:`run_group` chunk."""
    meta = json.loads(lane["meta"])
    traj = Trajectory(
        t_s=np.asarray(lane["t_s"]),
        **{name: np.asarray(lane[name]) for name in _CHANNELS},
        x_measured_m=np.asarray(lane["x_measured_m"]) if np.size(lane["x_measured_m"]) else None,
        xd_measured_m_per_s=np.asarray(lane["xd_measured_m_per_s"]) if np.size(lane["xd_measured_m_per_s"]) else None,
        chamber_pressure_pa=_channel(lane, "chamber_pressure_pa"),
        reference=REFERENCES[sc.reference],
        diverged=bool(lane["diverged"]),
        divergence=str(lane["divergence"]) if lane["has_divergence"] else None,
        divergence_time_s=float(lane["divergence_time_s"]),
        meta=meta,
    )
    rho = float(lane["spectral_radius"]) if lane["has_spectral_radius"] else None
    return traj, rho, meta.get("flags", {})


def checkpoint_config(scs: Sequence[Scenario], duration_s: float, base: PlantConfig) -> dict:
    """What the runs depend on, as JSON: what a checkpoint must match to resume."""
    import mujoco

    import controllers.presets as presets

    return {
        "reproduce": {
            "duration_s": float(duration_s),
            "base_config": dataclasses.asdict(base),
            "scenarios": [sc.id for sc in scs],
            "ndobc_presets": {k: dict(v) for k, v in presets.NDOBC_PRESETS.items()},
            "pid_gains": dict(presets.PID_GAINS),
            "rig_presets": {k: dict(v) for k, v in presets.RIG_PRESETS.items()},
            "rig": RIG.as_dict(),
        },
        "versions": {"mujoco": mujoco.__version__, "numpy": np.__version__},
    }


def scenario_row(sc: Scenario, traj: Trajectory, rho: float | None, flags: dict) -> dict:
    """The row of one run (fields: the module docstring), with ``"_metrics"``."""
    row = {
        "scenario": sc.id,
        "group": sc.group,
        "profile": sc.profile,
        "controller": sc.controller,
        "preset": sc.preset,
        "gains": scenario_gains(sc),
        "plant": sc.plant,
        "controller_model": CONTROLLER_MODEL,
        "reference": sc.reference,
        "reference_description": REFERENCES[sc.reference].describe(),
        "rate_hz": float(sc.rate_hz),
        "physics": sc.physics,
        "friction_comp": bool(sc.friction),
        "diverged": bool(traj.diverged),
        "divergence_time_s": float(traj.divergence_time_s) if traj.diverged else None,
        "divergence_message": traj.divergence if traj.diverged else None,
        "spectral_radius": rho,
        "saturated_samples": int(flags.get("saturated", 0)),
        "samples": len(traj.t_s),
    }
    if traj.diverged:
        row.update({name: None for name in METRIC_FIELDS})
        row["_metrics"] = None
        row["observer_error_rms_n"] = None
    else:
        m = traj.metrics(T_START_S)
        row.update(m.to_dict())
        row["_metrics"] = m
        window = traj.t_s >= T_START_S
        d = (traj.disturbance_estimate_n - traj.disturbance_true_n)[window]
        row["observer_error_rms_n"] = float(np.sqrt(np.mean(d * d))) if np.all(np.isfinite(d)) else None
    try:
        start = traj.transient()
    except ValueError:  # fewer than two samples in the first second
        start = None
    for key, attr in START_FIELDS.items():
        value = None if start is None else getattr(start, attr)
        if not (isinstance(value, bool) or value is None):
            value = float(value) if math.isfinite(value) else None
        row[key] = value
    return row


def _progress_line(i: int, n: int, sc: Scenario, row: dict, wall_s: float) -> str:
    if row["diverged"]:
        result = f"DIVERGED at {row['divergence_time_s']:.3g} s"
    else:
        result = f"rms {row['rms_mm']:.4g} mm"
    rho = row["spectral_radius"]
    rho_txt = "n/a" if rho is None else f"{rho:.3g}"
    return (
        f"[{i:2d}/{n}] {sc.controller:<17} {sc.preset or '-':<5} {sc.plant:<2} {sc.reference:<4} "
        f"{sc.rate_hz:>4g} Hz  {result:<24} rho {rho_txt:<6} ({wall_s:.2f} s)"
    )


def run_scenarios(
    duration_s: float = 10.0,
    base_config: PlantConfig | None = None,
    stream: TextIO | None = None,
    *,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    stop: StopOnSignals | None = None,
    physics: str = "realistic",
    groups: Sequence[str] | None = None,
) -> tuple[list[dict], dict[str, Trajectory], dict]:
    """Run every scenario of :func:`~pm_mujoco.jobs.reproduce.scenarios.scenarios`, in order; write no result file.

    The scenarios run in groups (:func:`scenario_groups`, one batch each); each group is one
    task of :func:`~pm_mujoco.jobs.checkpoint.run_chunks`.

    Parameters
    ----------
    duration_s : float
        Simulated time of every run [s], in [1.1, 3600] (metrics use ``t >= 1 s``).
    base_config : PlantConfig, optional
        Plant settings other than the muscle set (friction, limits, physics step, ...);
        default ``PlantConfig()``. Its ``muscle`` is replaced by each scenario's set.
    stream : file-like or None
        Where the progress goes, one line per scenario (default: nowhere), e.g. ``sys.stderr``.
    checkpoint : str or Path, optional
        A folder where each finished group is saved at once (:mod:`pm_mujoco.jobs.checkpoint`,
        kind ``"reproduce"``).
    resume : bool
        Load the finished groups in ``checkpoint`` (of the same :func:`checkpoint_config`) and
        run only the others; the rows and trajectories equal an uninterrupted run's.
    stop : StopOnSignals, optional
        Polled after every control period; once set, the group in progress is abandoned and
        :class:`~pm_mujoco.jobs.checkpoint.Interrupted` is raised.
    physics : str
        The realistic group's physics profile (default ``"realistic"``; ``"chamber"`` without the
        hysteresis).
    groups : sequence of str, optional
        Only the scenarios of these groups (:attr:`Scenario.group`), e.g. for a test that needs
        the seed's and the rig's rows only; default all.

    Returns
    -------
    rows : list of dict
        One row per scenario, in run order (fields: the module docstring; with ``"_metrics"``).
    trajectories : dict of str to Trajectory
        Every run, keyed by :attr:`Scenario.id`.
    timing : dict
        Wall-clock times [s]: ``"rollouts"``, ``"stability"`` (sums over the groups) and
        ``"groups"``, per group ``{"scenarios": [ids], "rollout_s", "stability_s"}`` (a loaded
        group keeps the times it was run with).

    Raises
    ------
    ValueError
        Naming the parameter: duration out of range, bad base_config.
    CheckpointError
        ``resume`` without a checkpoint, or with one of another configuration.
    Interrupted
        On a stop request; the finished groups are on disk.
    """
    duration = check_duration(duration_s)
    base = check_base_config(base_config)
    scs = [sc for sc in scenarios(physics) if groups is None or sc.group in groups]
    if not scs:
        raise ParameterError("groups", f"selects no scenario, got {groups!r}")
    if resume and checkpoint is None:
        raise ValueError("Parameter `resume`: needs a `checkpoint` folder to resume from, got checkpoint=None")
    groups = scenario_groups(scs)
    tasks = [{"scenarios": g, "base": base, "duration_s": duration} for g in groups]
    ckpt = None
    if checkpoint is not None:
        config = checkpoint_config(scs, duration, base)
        ckpt = Checkpoint.open(checkpoint, kind="reproduce", config=config, n_chunks=len(tasks), resume=resume)
    payloads = run_chunks(run_group, tasks, checkpoint=ckpt, stop=stop)
    lanes: dict[str, tuple] = {}
    walls: dict[str, float] = {}
    timing: dict = {"rollouts": 0.0, "stability": 0.0, "groups": []}
    for group, payload in zip(groups, payloads, strict=True):
        for i, sc in enumerate(group):
            lanes[sc.id] = _lane_run(sc, payload["lanes"][str(i)])
            walls[sc.id] = float(payload["rollout_s"]) / len(group)  # the batch's time per lane
        timing["rollouts"] += float(payload["rollout_s"])
        timing["stability"] += float(payload["stability_s"])
        timing["groups"].append(
            {
                "scenarios": [sc.id for sc in group],
                "rollout_s": round(float(payload["rollout_s"]), 4),
                "stability_s": round(float(payload["stability_s"]), 4),
            }
        )
    rows: list[dict] = []
    trajectories: dict[str, Trajectory] = {}
    for i, sc in enumerate(scs, 1):
        traj, rho, flags = lanes[sc.id]
        row = scenario_row(sc, traj, rho, flags)
        rows.append(row)
        trajectories[sc.id] = traj
        progress(stream, _progress_line(i, len(scs), sc, row, walls[sc.id]))
    return rows, trajectories, timing
