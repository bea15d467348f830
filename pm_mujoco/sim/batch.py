"""The batched closed loop: ``N`` trajectories stepped together on the native force path.

:func:`run_closed_loop_batch` is the N-lane view of the closed-loop engine
(:mod:`pm_mujoco.sim.engine`): the same loop as :func:`pm_mujoco.sim.rollout.run_closed_loop`, with
the controller's lanes (:class:`controllers.vectorized.ControllerLanes`, the same law on arrays) and
``mujoco.batch.Batch`` stepping every live trajectory on a thread pool.

Each trajectory has its own compiled model (``Batch.set_models``), so plants may differ in
every :class:`~pm_mujoco.core.params.PlantConfig` field except those that fix the model's layout
or the loop's timing: the physics step and whether there is a valve lag.

Failure is per trajectory, with the engine's rules (a non-finite state, MuJoCo's own error,
or the mass within 0.5 mm of an end stop after a period): the trajectory is flagged
``diverged`` with its time and message, stops being stepped and is truncated after the
sample recorded before the failing period; the others run on.

Lane ``i`` of the result equals ``run_closed_loop`` on plant ``i`` bit for bit (MuJoCo's
batch is bit-identical to a loop over one ``MjData`` per simulation at any thread count, and
the law runs the same arithmetic on arrays); ``tests/test_batch.py`` checks it.

Only the native path is supported: the hook path computes the force in a process-global
Python callback, which ``mujoco.batch`` refuses. Batch calls run inside
:func:`pm_mujoco.sim.hook.callback_free`: they are refused while a hook plant steps in another
thread, and never wait for each other.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from controllers import Controller
from controllers.vectorized import ControllerLanes, MixedLanes, SerialLanes, controller_lanes
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.metrics import (
    TRANSIENT_WINDOW_S,
    TrackingMetrics,
    TransientMetrics,
    step_spec,
    tracking_metrics,
    transient_metrics,
)
from pm_mujoco.core.params import SLIDER_RANGE_M, MuscleParams, PlantConfig, check_range
from pm_mujoco.core.physics import RealisticPhysics, physics_profile
from pm_mujoco.core.references import Reference
from pm_mujoco.core.rig_profile import IDEAL, Rig, check_rig
from pm_mujoco.core.sensing import Sensor
from pm_mujoco.sim.engine import BatchLanes, control_substeps, run_engine, run_meta
from pm_mujoco.sim.rollout import _FIELDS, Trajectory

__all__ = ["BatchResult", "default_nthread", "run_closed_loop_batch"]

#: Channels recorded per trajectory, in :class:`~pm_mujoco.sim.rollout.Trajectory` order (no time).
_CHANNELS = tuple(name for name, _ in _FIELDS if name != "t_s")


def default_nthread() -> int:
    """Threads used by default: ``min(2, os.cpu_count())``."""
    return max(1, min(2, os.cpu_count() or 1))


@dataclass
class BatchResult:
    """``N`` closed-loop runs sampled at the control instants.

    Attributes
    ----------
    t_s : numpy.ndarray
        Sample times ``k*T`` [s], shape ``(nsamples,)``.
    x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2, pressure_cmd_pa, pressure_pa, \
muscle_force_n, disturbance_estimate_n, disturbance_true_n : numpy.ndarray
        The channels of :class:`~pm_mujoco.sim.rollout.Trajectory`, shape ``(N, nsamples)``;
        NaN after a trajectory's last sample (``disturbance_true_n`` is NaN unless the run
        was made with ``record_true_disturbance=True``).
    n_samples : numpy.ndarray
        Samples recorded per trajectory (int, ``(N,)``); ``nsamples`` unless it diverged.
    diverged : numpy.ndarray
        Per-trajectory failure flag (bool, ``(N,)``).
    divergence_time_s : numpy.ndarray
        Time of the failure [s] (NaN if none), ``(N,)``.
    divergence : list of (str or None)
        The failure messages (those of :class:`~pm_mujoco.core.errors.DivergenceError`).
    flags : dict of str to numpy.ndarray
        The controller's per-trajectory event counters.
    references : list of Reference
        The reference of each trajectory.
    plant_configs : list of PlantConfig
        The plant of each trajectory.
    meta : list of dict
        Per-trajectory metadata, the keys of ``Trajectory.meta``.
    """

    t_s: np.ndarray
    x_m: np.ndarray
    xd_m_per_s: np.ndarray
    xr_m: np.ndarray
    xrd_m_per_s: np.ndarray
    xrdd_m_per_s2: np.ndarray
    pressure_cmd_pa: np.ndarray
    pressure_pa: np.ndarray
    muscle_force_n: np.ndarray
    disturbance_estimate_n: np.ndarray
    disturbance_true_n: np.ndarray
    n_samples: np.ndarray
    diverged: np.ndarray
    divergence_time_s: np.ndarray
    divergence: list
    flags: dict
    references: list
    plant_configs: list
    meta: list = field(default_factory=list)
    x_measured_m: np.ndarray | None = None
    xd_measured_m_per_s: np.ndarray | None = None
    chamber_pressure_pa: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of trajectories."""
        return int(self.x_m.shape[0])

    def __len__(self) -> int:
        return self.n

    @property
    def error_m(self) -> np.ndarray:
        """Tracking error ``x - xr`` [m], ``(N, nsamples)``."""
        return self.x_m - self.xr_m

    def trajectory(self, i: int) -> Trajectory:
        """Trajectory ``i`` as the scalar loop's :class:`~pm_mujoco.sim.rollout.Trajectory`."""
        if not -self.n <= i < self.n:
            raise ParameterError("i", f"must be in [0, {self.n}), got {i!r}")
        i = i % self.n
        k = int(self.n_samples[i])
        cols = {"t_s": self.t_s[:k].copy()}
        for name in (*_CHANNELS, "x_measured_m", "xd_measured_m_per_s", "chamber_pressure_pa"):
            values = getattr(self, name)
            cols[name] = None if values is None else values[i, :k].copy()
        return Trajectory(
            **cols,
            reference=self.references[i],
            diverged=bool(self.diverged[i]),
            divergence=self.divergence[i],
            divergence_time_s=float(self.divergence_time_s[i]),
            meta=dict(self.meta[i]),
        )

    def metrics(self, i: int, t_start_s: float = 1.0) -> TrackingMetrics:
        """Metrics of :mod:`pm_mujoco.core.metrics` of trajectory ``i`` over ``t >= t_start_s``."""
        k = int(self.n_samples[i])
        return tracking_metrics(
            self.t_s[:k],
            self.x_m[i, :k],
            self.xr_m[i, :k],
            self.pressure_pa[i, :k],
            t_start_s=t_start_s,
            step=step_spec(self.references[i]),
        )

    def transient(self, i: int, window_s: float = TRANSIENT_WINDOW_S) -> TransientMetrics:
        """The start transient of trajectory ``i`` (:func:`pm_mujoco.core.metrics.transient_metrics`)."""
        k = int(self.n_samples[i])
        c = self.plant_configs[i]
        return transient_metrics(
            self.t_s[:k],
            self.x_m[i, :k],
            self.xr_m[i, :k],
            self.pressure_pa[i, :k],
            supply_pa=(c.pressure_min_pa, c.pressure_max_pa),
            window_s=window_s,
        )


def _as_configs(plant_configs, n) -> list[PlantConfig]:
    if plant_configs is None or isinstance(plant_configs, PlantConfig):
        config = plant_configs or PlantConfig()
        if n is None:
            raise ParameterError("n", "required when `plant_configs` is a single PlantConfig or None")
        count = int(check_range("n", n, 1, 1e7))
        if count != n:
            raise ParameterError("n", f"must be an integer >= 1, got {n!r}")
        return [config] * count
    configs = list(plant_configs)
    if not configs:
        raise ParameterError("plant_configs", "must not be empty")
    for i, c in enumerate(configs):
        if not isinstance(c, PlantConfig):
            raise ParameterError("plant_configs", f"item {i} must be a PlantConfig, got {type(c).__name__}")
    if n is not None and n != len(configs):
        raise ParameterError("n", f"{n!r} differs from len(plant_configs) = {len(configs)}")
    first = configs[0]
    for i, c in enumerate(configs):
        if c.timestep_s != first.timestep_s:
            raise ParameterError(
                "plant_configs",
                f"all plants must share timestep_s (one control period for all); "
                f"item {i} has {c.timestep_s!r} s, item 0 {first.timestep_s!r} s",
            )
        if (c.valve_time_constant_s > 0.0) != (first.valve_time_constant_s > 0.0):
            raise ParameterError(
                "plant_configs",
                "either every plant has a valve lag or none (it changes the "
                f"model's layout); item {i} differs from item 0",
            )
    return configs


def _as_references(reference, n: int) -> list[Reference]:
    if isinstance(reference, Reference):
        return [reference] * n
    if isinstance(reference, (str, bytes)) or not isinstance(reference, Sequence):
        raise ParameterError("reference", f"must be a references.Reference or a sequence of {n}, got {reference!r}")
    refs = list(reference)
    if len(refs) != n:
        raise ParameterError("reference", f"{len(refs)} references for {n} trajectories")
    for i, r in enumerate(refs):
        if not isinstance(r, Reference):
            raise ParameterError("reference", f"item {i} must be a references.Reference, got {r!r}")
    return refs


def run_closed_loop_batch(
    controller: Controller | ControllerLanes,
    reference: Reference | Sequence[Reference],
    plant_configs: PlantConfig | Sequence[PlantConfig] | None = None,
    *,
    n: int | None = None,
    backend: str = "native",
    control_rate_hz: float = 100.0,
    duration_s: float = 10.0,
    x0_m: float | Sequence[float] = 0.0,
    nthread: int | None = None,
    progress: Callable[[int], object] | None = None,
    sensor: Sensor | None = None,
    record_true_disturbance: bool = False,
    controller_model: MuscleParams | None = None,
    stop_at_first_failure: bool = False,
    rig: Rig | None = None,
    model_cache: dict | None = None,
    physics: str | RealisticPhysics | None = "seed",
) -> BatchResult:
    """Run ``N`` closed loops together; lane ``i`` equals ``run_closed_loop`` on plant ``i``.

    Parameters
    ----------
    controller : Controller or ControllerLanes
        A scalar controller (wrapped in :class:`~controllers.vectorized.ControllerLanes`)
        or lanes with ``n == N``. Its ``dt_s`` must equal ``1/control_rate_hz``. It is reset.
    reference : Reference or sequence of Reference
        One reference for all trajectories, or one each.
    plant_configs : PlantConfig or sequence of PlantConfig, optional
        One plant per trajectory, or a single one (or ``None`` for ``PlantConfig()``)
        repeated ``n`` times. All must share ``timestep_s`` and the presence of a valve lag.
    n : int, optional
        Number of trajectories; required with a single (or no) plant config.
    backend : {"native"}
        Force path. ``"hook"`` is refused (its Python callback is process-global and not
        thread-safe).
    control_rate_hz : float
        Controller rate [Hz]; the period must be a whole number of physics steps.
    duration_s : float
        Simulated time [s], in (0, 1e5]; samples at ``0, T, ..., duration``.
    x0_m : float or sequence of float
        Initial contraction(s) [m], at rest.
    nthread : int, optional
        Threads of the batch (default :func:`default_nthread`).
    progress : callable, optional
        Called with ``1`` after every control period (e.g. ``tqdm.update``).
    sensor : Sensor, optional
        What the controller measures, as in :func:`pm_mujoco.sim.rollout.run_closed_loop`: each
        trajectory gets its own stream from the sensor's seed (so lane ``i`` equals the
        scalar run with that sensor).
    record_true_disturbance : bool
        Also record the true lumped disturbance, as in ``run_closed_loop``.
    controller_model : MuscleParams, optional
        Model for ``disturbance_true_n`` (default the controller's ``model`` or set C).
    stop_at_first_failure : bool
        End every trajectory as soon as one fails (a verification that only needs to know
        whether any run fails); the others are cut there, not flagged ``diverged``.
    rig : Rig, optional
        A rig profile, as in ``run_closed_loop``: its sensing, valve lag and start, per lane.
    model_cache : dict, optional
        Compiled models by plant config, shared between calls (filled as needed; a tuning
        reuses its corners' models instead of compiling them for every run).
    physics : {"seed", "realistic"} or RealisticPhysics
        The physics profile, as in ``run_closed_loop`` (the same for every lane).

    Returns
    -------
    BatchResult

    Raises
    ------
    ValueError
        Bad arguments, the hook backend, plants that cannot share a batch.
    """
    if backend != "native":
        raise ParameterError(
            "backend",
            f"the batched loop runs on the native force path only, got {backend!r} "
            "(the hook path computes the force in a process-global Python callback, which is not "
            "thread-safe and which mujoco.batch refuses; use run_closed_loop for it)",
        )
    if sensor is not None and not isinstance(sensor, Sensor):
        raise ParameterError("sensor", f"must be a pm_mujoco.core.sensing.Sensor or None, got {sensor!r}")
    if not isinstance(record_true_disturbance, bool):
        raise ParameterError("record_true_disturbance", f"must be a bool, got {record_true_disturbance!r}")
    if controller_model is not None and not isinstance(controller_model, MuscleParams):
        raise ParameterError("controller_model", f"must be a MuscleParams or None, got {controller_model!r}")
    rig = check_rig(rig, sensor)
    configs = _as_configs(plant_configs, n)
    profile = physics_profile(physics)
    if rig is not None:
        configs = [rig.plant_config(c) for c in configs]
        if not rig.senses_exactly:
            sensor = rig.sensor()
    if profile is not None and profile.replaces_valve_lag:
        configs = [c.replace(valve_time_constant_s=0.0) for c in configs]  # the chamber replaces the lag
    count = len(configs)
    if isinstance(controller, (ControllerLanes, SerialLanes, MixedLanes)):
        if controller.n != count:
            raise ParameterError("controller", f"has {controller.n} lanes for {count} trajectories")
        lanes_ctrl = controller
    elif isinstance(controller, Controller):
        lanes_ctrl = controller_lanes(controller, count)
    else:
        raise ParameterError("controller", f"must be a controllers.Controller or its lanes, got {controller!r}")
    refs = _as_references(reference, count)
    dt = configs[0].timestep_s
    nsub = control_substeps(control_rate_hz, dt)
    period = 1.0 / control_rate_hz
    if abs(lanes_ctrl.dt_s - period) > 1e-12 * period:
        raise ParameterError(
            "controller",
            f"its dt_s ({lanes_ctrl.dt_s:g} s) must equal the control period 1/control_rate_hz ({period:g} s)",
        )
    duration = check_range("duration_s", duration_s, 0.0, 1.0e5, low_open=True, unit="s")
    nsamples = round(duration / period) + 1
    lo, hi = SLIDER_RANGE_M
    x0 = np.broadcast_to(np.asarray(x0_m, dtype=float), (count,)).copy()
    for i, v in enumerate(x0):
        check_range(f"x0_m[{i}]" if np.ndim(x0_m) else "x0_m", v, lo, hi, unit="m")
    if nthread is None:
        nthread = default_nthread()
    nthread = int(check_range("nthread", nthread, 1, 1024))
    measure = None
    if sensor is not None:
        streams = [sensor.make_stream(period) for _ in range(count)]

        def measure(x, xd):
            readings = np.array([s.measure(float(a), float(b)) for s, a, b in zip(streams, x, xd, strict=True)])
            return readings[:, 0].copy(), readings[:, 1].copy()

    model_params = controller_model or getattr(lanes_ctrl.controller, "model", None) or MuscleParams()
    p0 = None
    if rig is not None and rig.equilibrium_start:
        ctrl_model = getattr(lanes_ctrl.controller, "model", None) or MuscleParams()
        starts = [rig.start(c, ctrl_model, v) for c, v in zip(configs, x0, strict=True)]
        x0 = np.array([s[0] for s in starts])
        p0 = np.array([s[1] for s in starts])
    run = run_engine(
        lanes_ctrl,
        BatchLanes(configs, nthread, model_cache, profile),
        refs,
        period_s=period,
        nsub=nsub,
        nsamples=nsamples,
        x0_m=x0,
        p0_pa=p0,
        measure=measure,
        disturbance_model=model_params if record_true_disturbance else None,
        progress=progress,
        stop_at_first_failure=stop_at_first_failure,
    )
    lanes = run.lanes
    n_samples = lanes.n_samples
    rec = dict(run.channels)
    beyond = np.arange(nsamples)[None, :] >= n_samples[:, None]
    for i, name in enumerate(("xr_m", "xrd_m_per_s", "xrdd_m_per_s2")):
        values = run.references[:, :, i].copy()
        values[beyond] = np.nan
        rec[name] = values
    meta = []
    for i, c in enumerate(configs):
        lane_meta = run_meta(
            lanes_ctrl.lane_name(i),
            lanes_ctrl.lane_repr(i),
            refs[i],
            c,
            backend="native",
            control_rate_hz=control_rate_hz,
            duration_s=duration,
            flags=lanes_ctrl.lane_flags(i),
        )
        if sensor is not None:
            lane_meta["sensor"] = sensor.describe()
        lane_meta["rig"] = (rig or IDEAL).describe()
        if profile is not None:
            lane_meta["physics"] = profile.describe()
        meta.append(lane_meta)
    return BatchResult(
        t_s=np.arange(nsamples) * period,
        **rec,
        n_samples=n_samples,
        diverged=~lanes.alive,
        divergence_time_s=lanes.failure_time_s,
        divergence=lanes.messages,
        flags={key: value.copy() for key, value in lanes_ctrl.flags.items()},
        references=refs,
        plant_configs=configs,
        meta=meta,
    )
