"""The closed-loop engine: one digital controller loop for 1 or N plants, written once.

At every control instant ``t_k = k*T`` (``T = 1/control_rate_hz``) the engine

1. reads ``x``, ``xd`` of every live lane (the exact MuJoCo state; with a
   :class:`~pm_mujoco.core.sensing.Sensor`, the controller gets its reading instead),
2. takes the reference ``xr, xrd, xrdd`` at ``t_k`` from a table evaluated with the scalar
   ``Reference.__call__`` (so the values are the same for 1 lane and for N),
3. runs :func:`control_sample`: the controller's command, the plant's supply clamp, and
   ``notify_applied`` with the pressure the plant took,
4. records one sample, then holds the pressures for ``T`` (zero-order hold) while MuJoCo
   takes ``T/dt`` physics steps of every live lane,
5. stops a lane like a rig's safety stop (:class:`~pm_mujoco.core.errors.DivergenceError`, with
   its ``kind``): the mass within :data:`END_STOP_MARGIN_M` of an end stop at any physics
   step of the hold (the hold is stepped one physics step at a time and checked after each,
   so a stop reached and left inside one period is seen), a non-finite state, or a MuJoCo
   instability (a state beyond 1e10, or an error MuJoCo raised). The lane keeps the samples
   up to the one recorded before the failing period; the other lanes run on.

The loop body is arithmetic on "lanes": Python floats for one plant (:class:`PlantLane`,
either force path, used by :func:`pm_mujoco.sim.rollout.run_closed_loop`), numpy arrays for N
plants stepped by ``mujoco.batch.Batch`` (:class:`BatchLanes`, the native path, used by
:func:`pm_mujoco.sim.batch.run_closed_loop_batch`). The controller is the scalar
:class:`~controllers.Controller` for one lane and its :class:`~controllers.vectorized.ControllerLanes`
for N; both run the same law function. :func:`control_sample` is also the sample of the
dm_control policy (:mod:`pm_mujoco.envs.policy`) and of the period map of
:mod:`pm_mujoco.design.stability`: the protocol exists once.

With the realistic physics profile (``physics=`` a :class:`~pm_mujoco.core.physics.RealisticPhysics`)
the lanes also hold the chamber state (:class:`~pm_mujoco.core.physics.ChamberLanes`, floats
or arrays) and step it once per physics step beside MuJoCo: the command becomes the pressure
regulator's set point, the muscle gets the chamber pressure (``ctrl``) and the hysteretic
force (``xfrc_applied`` of the load) held over each physics step. The observers are told,
after each hold, the mean chamber pressure that acted over it
(:attr:`~pm_mujoco.core.physics.ChamberLanes.hold_mean_gauge_pa`, a pressure transducer at the
muscle averaged over the sample) in place of the command ``notify_applied`` had in step 3:
what the seed's valve lag tells them through :func:`hold_mean_pressure`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import mujoco
import numpy as np

from pm_mujoco.core.arrays import clip
from pm_mujoco.core.errors import DivergenceError, ParameterError
from pm_mujoco.core.force_law import muscle_force
from pm_mujoco.core.params import SLIDER_RANGE_M, MuscleParams, PlantConfig, check_range
from pm_mujoco.core.physics import ChamberLanes, RealisticPhysics
from pm_mujoco.core.references import Reference
from pm_mujoco.sim.hook import callback_free
from pm_mujoco.sim.model import build_model
from pm_mujoco.sim.plant import Plant, bad_state

__all__ = [
    "CHANNELS",
    "END_STOP_MARGIN_M",
    "BatchLanes",
    "EngineRun",
    "PlantLane",
    "control_sample",
    "control_substeps",
    "hold_mean_factor",
    "hold_mean_pressure",
    "reference_table",
    "run_engine",
    "run_meta",
]

#: Distance from an end stop that counts as reaching it [m].
END_STOP_MARGIN_M = 5.0e-4

#: Channels the engine records per lane and sample, in order.
CHANNELS = (
    "x_m",
    "xd_m_per_s",
    "pressure_cmd_pa",
    "pressure_pa",
    "muscle_force_n",
    "disturbance_estimate_n",
    "disturbance_true_n",
)

_UNSTABLE = "MuJoCo instability"
_TIME = mujoco.mjtState.mjSTATE_TIME
MSG_END_STOP = "the mass reached an end stop (safety stop: the loop is unstable or the reference is out of reach)"

_INF = math.inf


def control_substeps(control_rate_hz: float, timestep_s: float) -> int:
    """Physics steps per control period; the period must be a whole number of steps.

    Raises
    ------
    ValueError
        If ``1/control_rate_hz`` is not an integer multiple of ``timestep_s`` (to 1e-9).
    """
    rate = check_range("control_rate_hz", control_rate_hz, 0.0, 1.0e4, low_open=True, unit="Hz")
    dt = check_range("timestep_s", timestep_s, 0.0, 0.01, low_open=True, unit="s")
    ratio = 1.0 / (rate * dt)
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * ratio:
        raise ParameterError(
            "control_rate_hz",
            f"the control period 1/{rate:g} s must be a whole number of "
            f"physics steps of {dt:g} s (got {ratio:.6g} steps)",
        )
    return n


def hold_mean_factor(valve_time_constant_s, period_s: float):
    """``f`` of :func:`hold_mean_pressure` for a first-order valve: ``(tau/T)*(1 - exp(-T/tau))``; 0 without lag."""
    tau = np.asarray(valve_time_constant_s, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(tau > 0.0, tau / period_s * -np.expm1(-period_s / np.where(tau > 0.0, tau, 1.0)), 0.0)
    return float(f) if f.ndim == 0 else f


def hold_mean_pressure(chamber_pa, command_pa, factor):
    """The mean chamber pressure over the coming hold [Pa], one lane or N.

    A first-order valve (time constant ``tau``) starting at ``chamber_pa`` and driven by the
    held ``command_pa`` has the mean ``command + (chamber - command)*f`` over a period ``T``,
    with ``f = (tau/T)*(1 - exp(-T/tau))`` (:func:`hold_mean_factor`). With a valve lag this
    is the pressure the observers are told (``notify_applied``): the pressure the chamber
    actually had on average during the sample, from a pressure reading at the sample and
    the valve's time constant. Without a lag ``f = 0`` and it is the command.
    """
    return command_pa + (chamber_pa - command_pa) * factor


def control_sample(
    controller, t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2, supply, active=None, observed=None
):
    """One sample of the zero-order-hold protocol: compute, clamp by the plant, notify.

    Parameters
    ----------
    controller : Controller or ControllerLanes
        Scalar (one lane, floats) or lanes (arrays).
    t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2
        Time [s], measured state [m, m/s], reference [m, m/s, m/s^2].
    supply : callable
        ``supply(p_cmd) -> p_applied``: the plant takes the command (its supply limits clamp
        it) and returns the pressure it applies [Pa].
    active : ndarray of bool, optional
        Lanes to advance (N lanes only); ``None``: all.
    observed : callable, optional
        ``observed(p_applied) -> p`` [Pa], the pressure the controller is told it had, when
        it differs from the valve command: with a valve lag, the mean chamber pressure over
        the hold (:func:`hold_mean_pressure`).

    Returns
    -------
    (p_cmd, p_applied)
        The controller's command and the applied pressure [Pa].
    """
    if active is None:
        p_cmd = controller.compute(t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2)
        p = supply(p_cmd)
        controller.notify_applied(p if observed is None else observed(p))
    else:
        p_cmd = controller.compute(t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2, active=active)
        p = supply(p_cmd)
        controller.notify_applied(p if observed is None else observed(p), active=active)
    return p_cmd, p


def reference_table(refs: Sequence[Reference], period_s: float, nsamples: int) -> np.ndarray:
    """``(N, nsamples, 3)`` values ``(xr, xrd, xrdd)`` of each lane's reference at ``k*period_s``.

    Evaluated with the scalar ``Reference.__call__`` once per distinct reference.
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
            tables.append(np.array([r(k * period_s) for k in range(nsamples)], dtype=float))
        index.append(seen[key])
    return np.stack(tables)[np.asarray(index)]


class PlantLane:
    """One plant (:class:`~pm_mujoco.sim.plant.Plant`, native or hook path) as the engine's lane.

    Values are Python floats; a failure is kept in :attr:`failure`.
    """

    n = 1
    mask = None

    def __init__(self, plant: Plant, physics: RealisticPhysics | None = None) -> None:
        self.plant = plant
        self.alive = True
        self.failure: DivergenceError | None = None
        self.n_samples = 0
        self._data = plant.data
        self._chamber = _chamber_lanes(physics, [plant.config])
        self._load = plant.model.body("load").id

    def reset(self, x0_m: float, p0_pa: float | None = None) -> None:
        self.plant.reset(x0_m=x0_m, pressure0_pa=p0_pa)
        if self._chamber is not None:
            self._chamber.reset(self.plant.pressure_pa)

    def observer_pressure(self, period_s: float):
        """The ``observed`` callable of :func:`control_sample` (``None`` without a valve lag)."""
        tau = self.plant.config.valve_time_constant_s
        if tau <= 0.0:
            return None
        factor, plant = hold_mean_factor(tau, period_s), self.plant
        return lambda p: hold_mean_pressure(plant.pressure_pa, p, factor)

    def held_pressure(self) -> float | None:
        """With a chamber, the mean gauge pressure [Pa] that acted over the last hold; else ``None``."""
        return None if self._chamber is None else self._chamber.hold_mean_gauge_pa

    @property
    def has_chamber(self) -> bool:
        """Whether the plant runs on a physics profile with a chamber state (:mod:`pm_mujoco.core.physics`)."""
        return self._chamber is not None

    def read(self) -> tuple[float, float]:
        return self.plant.x_m, self.plant.xd_m_per_s

    def apply(self, p_cmd: float) -> float:
        if self._chamber is None:
            return self.plant.set_pressure(p_cmd)
        if not math.isfinite(p_cmd):
            raise ParameterError("pressure_pa", f"must be finite, got {p_cmd!r}")
        c = self.plant.config
        p = min(max(p_cmd, c.pressure_min_pa), c.pressure_max_pa)
        self._chamber.command_pa = p
        return p

    def muscle_force(self, x: float, xd: float) -> float:
        if self._chamber is None:
            return self.plant.muscle_force_n
        return self.plant.muscle_force_n + self._chamber.hysteresis_n

    def constraint_and_passive(self) -> tuple[float, float]:
        """Friction and end-stop forces at the current state and pressure [N] (one ``mj_forward``)."""
        self.plant.forward()
        return float(self._data.qfrc_passive[0]), float(self._data.qfrc_constraint[0])

    def chamber_pressure(self) -> float:
        return self.plant.pressure_pa

    def hold(self, nsub: int, x_low_m: float, x_high_m: float) -> None:
        try:
            if self._chamber is None:
                self.plant.hold(nsub, x_low_m, x_high_m)
            else:
                self._hold_chamber(nsub, x_low_m, x_high_m)
        except DivergenceError as exc:
            self.failure = exc
            self.alive = False

    def _hold_chamber(self, nsub: int, x_low_m: float, x_high_m: float) -> None:
        plant, chamber = self.plant, self._chamber
        xfrc = self._data.xfrc_applied
        chamber.begin_hold()
        for _ in range(nsub):
            gauge, h = chamber.before_step()
            plant.set_pressure(gauge)
            xfrc[self._load, 2] = h
            x0, xd0 = plant.x_m, plant.xd_m_per_s
            plant.step(1)
            x1 = plant.x_m
            chamber.after_step(x0, xd0, x1, plant.xd_m_per_s)
            if not x_low_m < x1 < x_high_m:
                break
        plant.set_pressure(chamber.gauge_pa)  # the pressure the muscle has now (what the next step starts with)

    def time(self) -> float:
        return self.plant.time_s

    def running(self) -> bool:
        return self.alive

    def fail(self, where, reason: str, t, x, xd, kind: str) -> None:
        if where and self.alive:
            self.failure = DivergenceError(reason, t, x, xd, kind)
            self.alive = False

    def start_records(self, nsamples: int, nchannels: int) -> None:
        self._rows = np.full((nsamples, nchannels), np.nan)

    def record(self, k: int, values: tuple) -> None:
        self._rows[k] = values
        self.n_samples = k + 1

    def columns(self) -> np.ndarray:
        """``(nchannels, 1, n_samples)`` records."""
        return self._rows[: self.n_samples].T[:, None, :]


def _chamber_lanes(physics: RealisticPhysics | None, configs: Sequence[PlantConfig]) -> ChamberLanes | None:
    """The chamber state for these plants, or ``None`` on the seed's physics."""
    if physics is None:
        return None
    if not isinstance(physics, RealisticPhysics):
        raise ParameterError("physics", f"must be a RealisticPhysics or None, got {physics!r}")
    if any(c.valve_time_constant_s > 0.0 for c in configs):
        if physics.replaces_valve_lag:
            raise ParameterError("physics", "the chamber replaces the valve lag; valve_time_constant_s must be 0")
        raise ParameterError(
            "physics",
            "'hysteresis' keeps the seed's instant pressure and takes no valve lag (valve_time_constant_s, the "
            "rig's included, must be 0); 'realistic' or 'chamber' replace the lag by a chamber",
        )
    return ChamberLanes(physics, configs[0].timestep_s)


class _LaneMuscle(NamedTuple):
    """Per-lane muscle coefficients (arrays), shaped like :class:`MuscleParams` for the force law."""

    F0: np.ndarray
    F1: np.ndarray
    K0: np.ndarray
    K1: np.ndarray
    B0: np.ndarray
    B1: np.ndarray


class BatchLanes:
    """N plants on the native force path stepped together by ``mujoco.batch.Batch``.

    Each lane has its own compiled model (one per distinct :class:`PlantConfig`), so plants
    may differ in every field except the physics step and the presence of a valve lag.

    Parameters
    ----------
    configs : sequence of PlantConfig
    nthread : int
        Threads of the batch.
    model_cache : dict, optional
        Compiled models by config, shared between batches (filled as needed).
    """

    def __init__(
        self,
        configs: Sequence[PlantConfig],
        nthread: int,
        model_cache: dict | None = None,
        physics: RealisticPhysics | None = None,
    ) -> None:
        with callback_free():  # importing mujoco.batch compiles a model
            from mujoco import batch as mj_batch

        self._mj_batch = mj_batch
        self.n = n = len(configs)
        compiled: dict[PlantConfig, mujoco.MjModel] = {} if model_cache is None else model_cache
        models = []
        for c in configs:
            if c not in compiled:
                compiled[c] = build_model(c, "native")
            models.append(compiled[c])
        with callback_free():  # a batch refuses to run under a Python callback
            self.batch = mj_batch.Batch(models[0], n, nthread=nthread)
            self.batch.set_models(models[0] if len(set(map(id, models))) == 1 else models)
            self.batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
        b = self.batch
        self._qpos = b.bind("qpos")[:, 0]
        self._qvel = b.bind("qvel")[:, 0]
        self._ctrl = b.bind("ctrl")[:, 0]
        self._time = b.bind("time")
        self._act = b.bind("act")[:, 0] if models[0].na > 0 else None
        self._qfrc_passive = b.bind("qfrc_passive")[:, 0]
        self._qfrc_constraint = b.bind("qfrc_constraint")[:, 0]
        self._pmin = np.array([c.pressure_min_pa for c in configs])
        self._pmax = np.array([c.pressure_max_pa for c in configs])
        self._muscle = _LaneMuscle(*(np.array([getattr(c.muscle, f) for c in configs]) for f in _LaneMuscle._fields))
        self._taus = np.array([c.valve_time_constant_s for c in configs])
        tension_only = np.array([c.tension_only for c in configs])
        self._tension_only = tension_only if tension_only.any() else False
        self._chamber = _chamber_lanes(physics, configs)
        self._xfrc = b.bind("xfrc_applied")[:, models[0].body("load").id, :] if self._chamber is not None else None
        self.alive = np.ones(n, dtype=bool)
        self.n_samples = np.zeros(n, dtype=np.int64)
        self.failure_time_s = np.full(n, math.nan)
        self.messages: list[str | None] = [None] * n

    @property
    def has_valve_lag(self) -> bool:
        """Whether the plants have a valve lag (a chamber-pressure state)."""
        return self._act is not None

    def observer_pressure(self, period_s: float):
        """The ``observed`` callable of :func:`control_sample` for these lanes (``None`` without a lag)."""
        if not self.has_valve_lag:
            return None
        factor = hold_mean_factor(self._taus, period_s)
        return lambda p: hold_mean_pressure(self._act.copy(), p, factor)

    def held_pressure(self) -> np.ndarray | None:
        """With a chamber, each lane's mean gauge pressure [Pa] over the last hold; else ``None``."""
        return None if self._chamber is None else self._chamber.hold_mean_gauge_pa

    @property
    def has_chamber(self) -> bool:
        """Whether the plants run on a physics profile with a chamber state (:mod:`pm_mujoco.core.physics`)."""
        return self._chamber is not None

    @property
    def chamber(self) -> ChamberLanes | None:
        """The lanes' chamber, regulator and hysteresis state (arrays), or ``None`` on the seed's physics.

        The period map of :mod:`pm_mujoco.design.stability` sets it after :meth:`reset`."""
        return self._chamber

    @property
    def mask(self) -> np.ndarray | None:
        """The live lanes, or ``None`` while all are live."""
        return None if self.alive.all() else self.alive

    def reset(self, x0_m, xd0_m_per_s=0.0, chamber_pa=None, p0_pa=None) -> None:
        """State ``x0_m`` [m], ``xd0_m_per_s`` [m/s] at time 0; command (and chamber pressure,
        unless ``chamber_pa`` [Pa] is given) at ``p0_pa`` [Pa] (default the lower supply
        limit); every lane live."""
        with callback_free():
            self.batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
        self._qpos[:] = x0_m
        self._qvel[:] = xd0_m_per_s
        p0 = self._pmin if p0_pa is None else p0_pa
        self._ctrl[:] = p0
        if self._act is not None:
            self._act[:] = p0 if chamber_pa is None else chamber_pa
        if self._chamber is not None:
            self._chamber.reset(self._ctrl.copy())
        self.alive[:] = True
        with callback_free():
            self.batch.forward()

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        return self._qpos.copy(), self._qvel.copy()

    def apply(self, p_cmd: np.ndarray) -> np.ndarray:
        p = clip(p_cmd, self._pmin, self._pmax)
        mask = self.mask
        if self._chamber is not None:
            self._chamber.command_pa = p.copy() if mask is None else np.where(mask, p, self._chamber.command_pa)
        elif mask is None:
            self._ctrl[:] = p
        else:
            self._ctrl[mask] = p[mask]
        return p

    def chamber_pressure(self) -> np.ndarray:
        return (self._act if self._act is not None else self._ctrl).copy()

    def muscle_force(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        f = muscle_force(self._muscle, self.chamber_pressure(), x, xd, tension_only=self._tension_only)
        return f if self._chamber is None else f + self._chamber.hysteresis_n

    def constraint_and_passive(self) -> tuple[np.ndarray, np.ndarray]:
        with callback_free():
            self.batch.forward()
        return self._qfrc_passive.copy(), self._qfrc_constraint.copy()

    def hold(self, nsub: int, x_low_m: float, x_high_m: float) -> None:
        """``nsub`` physics steps of every live lane; a lane whose position leaves the band
        ``(x_low_m, x_high_m)`` at any of them (an end stop) fails with that step's time and
        state. ``Batch.rollout`` records the position after every substep in the same call.
        With a chamber, one physics step at a time with the chamber stepped between."""
        if self._chamber is None:
            self._hold_native(nsub, x_low_m, x_high_m)
            return
        chamber = self._chamber
        chamber.begin_hold()
        for _ in range(nsub):
            if not self.alive.any():
                break
            gauge, h = chamber.before_step()
            live = self.alive
            self._ctrl[live] = gauge[live]
            self._xfrc[live, 2] = h[live] if np.ndim(h) else h
            x0, xd0 = self._qpos.copy(), self._qvel.copy()
            self._hold_native(1, -_INF, _INF)  # one plain step; the band is checked here
            x1, xd1 = self._qpos.copy(), self._qvel.copy()
            chamber.after_step(x0, xd0, x1, xd1)
            out = self.alive & ~((x_low_m < x1) & (x1 < x_high_m)) & np.isfinite(x1)
            if out.any():
                self.fail(out, MSG_END_STOP, self._time.copy(), x1, xd1, "end stop")
        live = self.alive
        self._ctrl[live] = chamber.gauge_pa[live]

    def _hold_native(self, nsub: int, x_low_m: float, x_high_m: float) -> None:
        ids = None if self.alive.all() else np.flatnonzero(self.alive).astype(np.int32)
        t0, x0, xd0 = self._time.copy(), self._qpos.copy(), self._qvel.copy()
        watch = x_low_m > -_INF or x_high_m < _INF
        try:
            with callback_free():
                if watch:
                    rec = self.batch.rollout(nsub, record=("qpos", "qvel", _TIME), ids=ids)
                else:
                    self.batch.step(ids, nstep=nsub)
        except self._mj_batch.SimulationError as exc:
            for i in exc.ids:
                one = np.zeros(self.n, dtype=bool)
                one[i] = True
                self.fail(one, f"MuJoCo raised an error: {self.batch.error(int(i))}", t0, x0, xd0, _UNSTABLE)
            watch = False
        if watch:
            lanes = np.arange(self.n) if ids is None else ids
            q = rec["qpos"][:, :, 0]
            out = ~((x_low_m < q) & (q < x_high_m))  # NaN counts as out, and is reported below
            out_rows = np.flatnonzero(out.any(axis=1) & np.all(np.isfinite(q), axis=1))
            if out_rows.size:
                k = out[out_rows].argmax(axis=1)
                where = np.zeros(self.n, dtype=bool)
                where[lanes[out_rows]] = True
                t = np.full(self.n, math.nan)
                x, xd = t.copy(), t.copy()
                t[lanes[out_rows]] = rec[_TIME][out_rows, k, 0]
                x[lanes[out_rows]] = q[out_rows, k]
                xd[lanes[out_rows]] = rec["qvel"][out_rows, k, 0]
                self.fail(where, MSG_END_STOP, t, x, xd, "end stop")
        non_finite, beyond = bad_state(self._qpos, self._qvel)
        self.fail(non_finite, "the state became NaN or infinite", t0, x0, xd0, "non-finite state")
        self.fail(beyond, "bad qacc/qpos/qvel: |qpos| or |qvel| beyond 1e10", t0, x0, xd0, _UNSTABLE)

    def time(self) -> np.ndarray:
        return self._time.copy()

    def running(self) -> bool:
        return bool(self.alive.any())

    def fail(self, where: np.ndarray, reason: str, t, x, xd, kind: str) -> None:
        for i in np.flatnonzero(where & self.alive):
            exc = DivergenceError(reason, t[i], x[i], xd[i], kind)
            self.failure_time_s[i] = exc.time_s
            self.messages[i] = str(exc)
            self.alive[i] = False

    def start_records(self, nsamples: int, nchannels: int) -> None:
        self._rec = np.full((nchannels, self.n, nsamples), np.nan)

    def record(self, k: int, values: tuple) -> None:
        mask = self.mask
        rec = self._rec
        for i, v in enumerate(values):
            if mask is None:
                rec[i, :, k] = v
            else:
                rec[i, mask, k] = v[mask] if np.ndim(v) else v
        self.n_samples[self.alive] = k + 1

    def columns(self) -> np.ndarray:
        """``(nchannels, N, nsamples)`` records (NaN beyond each lane's samples)."""
        return self._rec


class EngineRun(NamedTuple):
    """What :func:`run_engine` recorded.

    Attributes
    ----------
    channels : dict of str to ndarray
        :data:`CHANNELS` (plus ``x_measured_m``, ``xd_measured_m_per_s`` with a sensor),
        each ``(N, samples)``.
    references : ndarray
        ``(N, samples, 3)`` reference values.
    lanes : PlantLane or BatchLanes
        With the failures and sample counts.
    """

    channels: dict
    references: np.ndarray
    lanes: object


def run_engine(
    controller,
    lanes,
    refs: Sequence[Reference],
    *,
    period_s: float,
    nsub: int,
    nsamples: int,
    x0_m,
    p0_pa=None,
    measure: Callable | None = None,
    disturbance_model: MuscleParams | None = None,
    progress: Callable[[int], object] | None = None,
    stop_at_first_failure: bool = False,
) -> EngineRun:
    """Run the closed loop of the module docstring on ``lanes``.

    Parameters
    ----------
    controller : Controller or ControllerLanes
        Matching ``lanes`` (scalar for :class:`PlantLane`). It is reset.
    lanes : PlantLane or BatchLanes
    refs : sequence of Reference
        One per lane.
    period_s : float
        Control period [s].
    nsub : int
        Physics steps per period.
    nsamples : int
        Samples at ``0, T, ..., (nsamples-1)*T``.
    x0_m : float or ndarray
        Initial contraction(s) [m], at rest.
    p0_pa : float or ndarray, optional
        Initial valve command and chamber pressure(s) [Pa]; default the lower supply limit.
    measure : callable, optional
        ``measure(x, xd) -> (x_measured, xd_measured)``, called once per sample.
    disturbance_model : MuscleParams, optional
        Also record the true lumped disturbance ``w`` [N] against this model: plant muscle
        force minus model muscle force, plus viscous and Coulomb friction and end-stop
        forces (one ``mj_forward`` per sample).
    progress : callable, optional
        Called with the number of periods done after each period.
    stop_at_first_failure : bool
        End the whole run as soon as any lane fails (the others keep the samples so far).
    """
    lo_stop, hi_stop = SLIDER_RANGE_M[0] + END_STOP_MARGIN_M, SLIDER_RANGE_M[1] - END_STOP_MARGIN_M
    lanes.reset(x0_m, p0_pa=p0_pa)
    controller.reset()
    table = reference_table(refs, period_s, nsamples)
    ref_at = table[0].tolist() if lanes.n == 1 else np.ascontiguousarray(table.transpose(1, 2, 0))
    chamber = lanes.has_chamber  # then also the chamber's gauge pressure at each sample
    nchannels = len(CHANNELS) + (2 if measure is not None else 0) + (1 if chamber else 0)
    lanes.start_records(nsamples, nchannels)
    observed = lanes.observer_pressure(period_s)
    last = nsamples - 1
    for k in range(nsamples):
        t = k * period_s
        mask = lanes.mask
        x, xd = lanes.read()
        xr, xrd, xrdd = ref_at[k]
        xm, xdm = (x, xd) if measure is None else measure(x, xd)
        p_cmd, p = control_sample(controller, t, xm, xdm, xr, xrd, xrdd, lanes.apply, mask, observed)
        force = lanes.muscle_force(x, xd)
        w_true = math.nan
        if disturbance_model is not None:
            p_now = lanes.chamber_pressure()
            passive, constraint = lanes.constraint_and_passive()
            w_true = force - muscle_force(disturbance_model, p_now, x, xd) + passive + constraint
        values = (x, xd, p_cmd, p, force, controller.disturbance_estimate_n, w_true)
        values = values if measure is None else (*values, xm, xdm)
        lanes.record(k, (*values, lanes.chamber_pressure()) if chamber else values)
        if k == last:
            break
        lanes.hold(nsub, lo_stop, hi_stop)
        held = lanes.held_pressure()
        if held is not None:  # the chamber: observers are told the pressure that acted over the hold
            if mask is None:
                controller.notify_applied(held)
            else:
                controller.notify_applied(held, active=mask)
        x, xd = lanes.read()
        lanes.fail((x <= lo_stop) | (x >= hi_stop), MSG_END_STOP, lanes.time(), x, xd, "end stop")
        if progress is not None:
            progress(1)
        if not lanes.running() or (stop_at_first_failure and lanes.mask is not None):
            if progress is not None and last - 1 - k > 0:
                progress(last - 1 - k)
            break
    cols = lanes.columns()
    names = CHANNELS + (("x_measured_m", "xd_measured_m_per_s") if measure is not None else ())
    names += ("chamber_pressure_pa",) if chamber else ()
    return EngineRun(dict(zip(names, cols, strict=True)), table, lanes)


def run_meta(controller_name: str, controller_repr: str, reference: Reference, config: PlantConfig, **loop) -> dict:
    """The metadata of one lane's run (controller, reference, plant and loop settings)."""
    return {
        "controller": controller_name,
        "controller_repr": controller_repr,
        "reference": reference.describe(),
        "backend": loop.pop("backend"),
        "control_rate_hz": float(loop.pop("control_rate_hz")),
        "timestep_s": config.timestep_s,
        "integrator": config.integrator,
        "duration_s": loop.pop("duration_s"),
        "coulomb_friction_n": config.coulomb_friction_n,
        "viscous_friction_ns_per_m": config.viscous_friction_ns_per_m,
        "pressure_min_pa": config.pressure_min_pa,
        "pressure_max_pa": config.pressure_max_pa,
        "valve_time_constant_s": config.valve_time_constant_s,
        **loop,
    }
