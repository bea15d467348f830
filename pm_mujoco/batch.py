"""The batched closed loop: ``N`` trajectories stepped together on the native force path.

:func:`run_closed_loop_batch` is :func:`pm_mujoco.rollout.run_closed_loop` for ``N`` plants
at once. Every control period it

1. reads ``x``, ``xd`` of every trajectory (the exact MuJoCo state),
2. evaluates the reference(s) at ``t_k`` (with the scalar ``Reference.__call__``, so the
   values are the scalar loop's to the bit),
3. asks a vectorised twin of the controller (:mod:`controllers.vectorized`) for the
   pressures, clamps them to each plant's supply limits and tells the controller,
4. records one sample, then holds the pressures for ``T`` while ``mujoco.batch.Batch``
   takes ``T/dt`` physics steps of every live trajectory on a thread pool.

Each trajectory has its own compiled model (``Batch.set_models``), so plants may differ in
every :class:`~pm_mujoco.params.PlantConfig` field except those that fix the model's layout
or the loop's timing: the physics step and whether there is a valve lag.

Failure is per trajectory, with the scalar loop's rules (MuJoCo divergence warnings, a
non-finite state, or the mass within 0.5 mm of an end stop after a period): the trajectory
is flagged ``diverged`` with its time and message, stops being stepped and is truncated
after the sample recorded before the failing period; the others run on.

Lane ``i`` of the result equals ``run_closed_loop`` on plant ``i`` bit for bit (MuJoCo's
batch is bit-identical to a loop over one ``MjData`` per simulation at any thread count, and
the controller twins repeat the scalar arithmetic); ``tests/test_batch.py`` checks it.

Only the native path is supported: the hook path computes the force in a process-global
Python callback, which is not thread-safe and which ``mujoco.batch`` refuses. Like
``Plant.step``, every batch call holds :data:`pm_mujoco.hook.hook_lock`, so a hook-path plant
stepping in another Python thread never has its callback installed during a batch call.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from controllers import Controller
from controllers.vectorized import VectorController, vectorize

from .errors import DivergenceError
from .hook import hook_lock
from .metrics import TrackingMetrics, step_spec, tracking_metrics
from .model import build_model
from .params import SLIDER_RANGE_M, PlantConfig, check_range
from .references import Reference
from .rollout import _FIELDS, END_STOP_MARGIN_M, Trajectory, control_substeps

__all__ = ["BatchResult", "default_nthread", "run_closed_loop_batch"]

_DIVERGENCE_WARNINGS = [
    int(mujoco.mjtWarning.mjWARN_BADQACC),
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
]
_MSG_WARNING = "MuJoCo detected a diverging simulation (bad qacc/qpos/qvel)"
_MSG_NONFINITE = "non-finite state"
_MSG_END_STOP = "the mass reached an end stop (safety stop: the loop is unstable or the reference is out of reach)"
#: Channels recorded per trajectory, in :class:`~pm_mujoco.rollout.Trajectory` order (no time).
_CHANNELS = tuple(name for name, _ in _FIELDS if name != "t_s")


def default_nthread() -> int:
    """Threads used by default: ``min(2, os.cpu_count())``."""
    return max(1, min(2, os.cpu_count() or 1))


def _batch_module():
    try:
        from mujoco import batch as mj_batch
    except ImportError as exc:  # pragma: no cover - mujoco < 4.0
        raise ImportError(
            f"the batched closed loop needs mujoco >= 4.0 (mujoco.batch); found mujoco {mujoco.__version__}"
        ) from exc
    return mj_batch


@dataclass
class BatchResult:
    """``N`` closed-loop runs sampled at the control instants.

    Attributes
    ----------
    t_s : numpy.ndarray
        Sample times ``k*T`` [s], shape ``(nsamples,)``.
    x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2, pressure_cmd_pa, pressure_pa, \
muscle_force_n, disturbance_estimate_n, disturbance_true_n : numpy.ndarray
        The channels of :class:`~pm_mujoco.rollout.Trajectory`, shape ``(N, nsamples)``;
        NaN after a trajectory's last sample (``disturbance_true_n`` is always NaN: the
        batched loop does not record it).
    n_samples : numpy.ndarray
        Samples recorded per trajectory (int, ``(N,)``); ``nsamples`` unless it diverged.
    diverged : numpy.ndarray
        Per-trajectory failure flag (bool, ``(N,)``).
    divergence_time_s : numpy.ndarray
        Time of the failure [s] (NaN if none), ``(N,)``.
    divergence : list of (str or None)
        The failure messages (those of :class:`~pm_mujoco.errors.DivergenceError`).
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
        """Trajectory ``i`` as the scalar loop's :class:`~pm_mujoco.rollout.Trajectory`."""
        if not -self.n <= i < self.n:
            raise ValueError(f"Parameter `i`: must be in [0, {self.n}), got {i!r}")
        i = i % self.n
        k = int(self.n_samples[i])
        cols = {"t_s": self.t_s[:k].copy()}
        for name in _CHANNELS:
            cols[name] = getattr(self, name)[i, :k].copy()
        return Trajectory(
            **cols,
            reference=self.references[i],
            diverged=bool(self.diverged[i]),
            divergence=self.divergence[i],
            divergence_time_s=float(self.divergence_time_s[i]),
            meta=dict(self.meta[i]),
        )

    def metrics(self, i: int, t_start_s: float = 1.0) -> TrackingMetrics:
        """Metrics of :mod:`pm_mujoco.metrics` of trajectory ``i`` over ``t >= t_start_s``."""
        k = int(self.n_samples[i])
        return tracking_metrics(
            self.t_s[:k],
            self.x_m[i, :k],
            self.xr_m[i, :k],
            self.pressure_pa[i, :k],
            t_start_s=t_start_s,
            step=step_spec(self.references[i]),
        )


def _as_configs(plant_configs, n) -> list[PlantConfig]:
    if plant_configs is None or isinstance(plant_configs, PlantConfig):
        config = plant_configs or PlantConfig()
        if n is None:
            raise ValueError("Parameter `n`: required when `plant_configs` is a single PlantConfig or None")
        count = int(check_range("n", n, 1, 1e7))
        if count != n:
            raise ValueError(f"Parameter `n`: must be an integer >= 1, got {n!r}")
        return [config] * count
    configs = list(plant_configs)
    if not configs:
        raise ValueError("Parameter `plant_configs`: must not be empty")
    for i, c in enumerate(configs):
        if not isinstance(c, PlantConfig):
            raise ValueError(f"Parameter `plant_configs`: item {i} must be a PlantConfig, got {type(c).__name__}")
    if n is not None and n != len(configs):
        raise ValueError(f"Parameter `n`: {n!r} differs from len(plant_configs) = {len(configs)}")
    first = configs[0]
    for i, c in enumerate(configs):
        if c.timestep_s != first.timestep_s:
            raise ValueError(
                f"Parameter `plant_configs`: all plants must share timestep_s (one control period for all); "
                f"item {i} has {c.timestep_s!r} s, item 0 {first.timestep_s!r} s"
            )
        if (c.valve_time_constant_s > 0.0) != (first.valve_time_constant_s > 0.0):
            raise ValueError(
                "Parameter `plant_configs`: either every plant has a valve lag or none (it changes the "
                f"model's layout); item {i} differs from item 0"
            )
    return configs


def _as_references(reference, n: int) -> list[Reference]:
    if isinstance(reference, Reference):
        return [reference] * n
    if isinstance(reference, (str, bytes)) or not isinstance(reference, Sequence):
        raise ValueError(
            f"Parameter `reference`: must be a references.Reference or a sequence of {n}, got {reference!r}"
        )
    refs = list(reference)
    if len(refs) != n:
        raise ValueError(f"Parameter `reference`: {len(refs)} references for {n} trajectories")
    for i, r in enumerate(refs):
        if not isinstance(r, Reference):
            raise ValueError(f"Parameter `reference`: item {i} must be a references.Reference, got {r!r}")
    return refs


def _reference_table(refs: list[Reference], period: float, nsamples: int) -> np.ndarray:
    """``(N, nsamples, 3)`` values of each trajectory's reference at ``k*period``.

    Evaluated with the scalar ``Reference.__call__`` once per distinct reference, so the
    values equal the scalar loop's exactly.
    """
    index: list[int] = []
    tables: list[np.ndarray] = []
    seen: dict = {}
    for r in refs:
        try:
            key = (type(r), r)
            hash(key)
        except TypeError:  # pragma: no cover - every shipped reference is hashable
            key = id(r)
        if key not in seen:
            seen[key] = len(tables)
            tables.append(np.array([r(k * period) for k in range(nsamples)], dtype=float))
        index.append(seen[key])
    return np.stack(tables)[np.asarray(index)]


def run_closed_loop_batch(
    controller: Controller | VectorController,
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
) -> BatchResult:
    """Run ``N`` closed loops together; lane ``i`` equals ``run_closed_loop`` on plant ``i``.

    Parameters
    ----------
    controller : Controller or VectorController
        A scalar controller (its twin is built with :func:`controllers.vectorized.vectorize`)
        or a twin with ``n == N``. Its ``dt_s`` must equal ``1/control_rate_hz``. It is reset.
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

    Returns
    -------
    BatchResult

    Raises
    ------
    ValueError
        Bad arguments, the hook backend, plants that cannot share a batch.
    """
    if backend != "native":
        raise ValueError(
            f"Parameter `backend`: the batched loop runs on the native force path only, got {backend!r} "
            "(the hook path computes the force in a process-global Python callback, which is not "
            "thread-safe and which mujoco.batch refuses; use run_closed_loop for it)"
        )
    configs = _as_configs(plant_configs, n)
    count = len(configs)
    if isinstance(controller, VectorController):
        if controller.n != count:
            raise ValueError(f"Parameter `controller`: has {controller.n} lanes for {count} trajectories")
        vc = controller
    elif isinstance(controller, Controller):
        vc = vectorize(controller, count)
    else:
        raise ValueError(
            f"Parameter `controller`: must be a controllers.Controller or a VectorController, got {controller!r}"
        )
    refs = _as_references(reference, count)
    dt = configs[0].timestep_s
    nsub = control_substeps(control_rate_hz, dt)
    period = 1.0 / control_rate_hz
    if abs(vc.dt_s - period) > 1e-12 * period:
        raise ValueError(
            f"Parameter `controller`: its dt_s ({vc.dt_s:g} s) must equal the control period "
            f"1/control_rate_hz ({period:g} s)"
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

    # -- models: one per distinct plant, one simulation per trajectory ----------------------
    compiled: dict[PlantConfig, mujoco.MjModel] = {}
    models = []
    for c in configs:
        if c not in compiled:
            compiled[c] = build_model(c, "native")
        models.append(compiled[c])
    mj_batch = _batch_module()
    with hook_lock:  # a Python callback installed by another thread would make the batch raise
        batch = mj_batch.Batch(models[0], count, nthread=nthread)
        batch.set_models(models[0] if len(compiled) == 1 else models)
        batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
    qpos = batch.bind("qpos")[:, 0]
    qvel = batch.bind("qvel")[:, 0]
    ctrl = batch.bind("ctrl")[:, 0]
    time = batch.bind("time")
    has_lag = models[0].na > 0
    act = batch.bind("act")[:, 0] if has_lag else None

    # per-trajectory plant constants
    pmin = np.array([c.pressure_min_pa for c in configs])
    pmax = np.array([c.pressure_max_pa for c in configs])
    f0 = np.array([c.muscle.F0 for c in configs])
    f1 = np.array([c.muscle.F1 for c in configs])
    neg_k0 = np.array([-c.muscle.K0 for c in configs])
    neg_k1 = np.array([-c.muscle.K1 for c in configs])
    neg_b0 = np.array([-c.muscle.B0 for c in configs])
    neg_b1 = np.array([-c.muscle.B1 for c in configs])
    tension_only = np.array([c.tension_only for c in configs])
    any_tension_only = bool(tension_only.any())

    # Plant.reset(x0): rest at x0, command (and chamber pressure) at the lower supply limit.
    qpos[:] = x0
    qvel[:] = 0.0
    ctrl[:] = pmin
    if act is not None:
        act[:] = pmin
    with hook_lock:
        batch.forward()
    vc.reset()

    ref_table = _reference_table(refs, period, nsamples)
    rec = {name: np.full((count, nsamples), np.nan) for name in _CHANNELS}
    rec["xr_m"][:] = ref_table[:, :, 0]
    rec["xrd_m_per_s"][:] = ref_table[:, :, 1]
    rec["xrdd_m_per_s2"][:] = ref_table[:, :, 2]
    n_samples = np.zeros(count, dtype=np.int64)
    diverged = np.zeros(count, dtype=bool)
    t_div = np.full(count, math.nan)
    messages: list[str | None] = [None] * count
    alive = np.ones(count, dtype=bool)
    warning_number = batch.warning[:, :, 1]
    lo_stop, hi_stop = lo + END_STOP_MARGIN_M, hi - END_STOP_MARGIN_M

    def fail(ids: np.ndarray, reason: str, t: np.ndarray, x: np.ndarray, xd: np.ndarray) -> None:
        for i in ids:
            exc = DivergenceError(reason, t[i], x[i], xd[i])
            diverged[i] = True
            t_div[i] = exc.time_s
            messages[i] = str(exc)
        alive[ids] = False

    for k in range(nsamples):
        t = k * period
        mask = None if alive.all() else alive
        x = qpos.copy()
        xd = qvel.copy()
        xr, xrd, xrdd = ref_table[:, k, 0], ref_table[:, k, 1], ref_table[:, k, 2]
        p_cmd = vc.compute(t, x, xd, xr, xrd, xrdd, active=mask)
        # Plant.set_pressure: min(max(p, pmin), pmax), exactly as Python's min/max pick.
        p = np.where(pmin > p_cmd, pmin, p_cmd)
        p = np.where(pmax < p, pmax, p)
        vc.notify_applied(p, active=mask)
        if mask is None:
            ctrl[:] = p
        else:
            ctrl[mask] = p[mask]
        p_now = act.copy() if act is not None else p
        gain = f1 + neg_k1 * x + neg_b1 * xd
        bias = f0 + neg_k0 * x + neg_b0 * xd
        force = gain * p_now + bias
        if any_tension_only:
            force = np.where(tension_only & (force < 0.0), 0.0, force)
        sel = slice(None) if mask is None else mask
        rec["x_m"][sel, k] = x[sel]
        rec["xd_m_per_s"][sel, k] = xd[sel]
        rec["pressure_cmd_pa"][sel, k] = p_cmd[sel]
        rec["pressure_pa"][sel, k] = p[sel]
        rec["muscle_force_n"][sel, k] = force[sel]
        rec["disturbance_estimate_n"][sel, k] = vc.disturbance_estimate_n[sel]
        n_samples[alive] = k + 1
        if k == nsamples - 1:
            break
        ids = None if mask is None else np.flatnonzero(alive).astype(np.int32)
        t0 = time.copy()
        try:
            with hook_lock:  # as Plant.step: never step while another thread's hook is installed
                batch.step(ids, nstep=nsub)
        except mj_batch.SimulationError as exc:
            fail(exc.ids, f"MuJoCo raised an error: {batch.error(int(exc.ids[0]))}", t0, x, xd)
        warned = alive & (warning_number[:, _DIVERGENCE_WARNINGS].sum(axis=1) > 0)
        if warned.any():
            fail(np.flatnonzero(warned), _MSG_WARNING, t0, x, xd)
        nonfinite = alive & ~(np.isfinite(qpos) & np.isfinite(qvel))
        if nonfinite.any():
            fail(np.flatnonzero(nonfinite), _MSG_NONFINITE, t0, x, xd)
        stopped = alive & ((qpos <= lo_stop) | (qpos >= hi_stop))
        if stopped.any():
            fail(np.flatnonzero(stopped), _MSG_END_STOP, time, qpos, qvel)
        if progress is not None:
            progress(1)
        if not alive.any():
            if progress is not None and nsamples - 2 - k > 0:
                progress(nsamples - 2 - k)
            break

    beyond = np.arange(nsamples)[None, :] >= n_samples[:, None]
    for name in ("xr_m", "xrd_m_per_s", "xrdd_m_per_s2"):
        rec[name][beyond] = np.nan
    meta = []
    for i, c in enumerate(configs):
        meta.append(
            {
                "controller": vc.name,
                "controller_repr": vc.scalar_repr,
                "reference": refs[i].describe(),
                "backend": "native",
                "control_rate_hz": float(control_rate_hz),
                "timestep_s": c.timestep_s,
                "integrator": c.integrator,
                "duration_s": duration,
                "coulomb_friction_n": c.coulomb_friction_n,
                "viscous_friction_ns_per_m": c.viscous_friction_ns_per_m,
                "flags": vc.lane_flags(i),
            }
        )
    return BatchResult(
        t_s=np.arange(nsamples) * period,
        **rec,
        n_samples=n_samples,
        diverged=diverged,
        divergence_time_s=t_div,
        divergence=messages,
        flags={key: value.copy() for key, value in vc.flags.items()},
        references=refs,
        plant_configs=configs,
        meta=meta,
    )
