"""Sampled-data stability: linearise one control period through the real simulator.

The closed loop seen at the control instants is a map ``s_{k+1} = Phi(s_k)`` on the state
``s = (x, xd[, valve pressure], controller memory)``: the controller computes a pressure from
``s_k``, the plant holds it for one period (zero-order hold) while MuJoCo integrates the
physics, and the result is ``s_{k+1}``. :func:`sampled_data_stability` finds the fixed point
``s* = Phi(s*)`` for a constant reference (Newton's method, so unstable loops have one too),
differentiates ``Phi`` there by central differences, and reports the spectral radius of the
Jacobian: < 1 means the sampled-data loop is locally asymptotically stable.

Coulomb friction is left out of the linearisation (it is not differentiable; at a stuck
equilibrium it would freeze the state), the viscous part stays. Rollouts with friction are
the complement: see :mod:`pm_mujoco.design.tuning`.

With a sensor (:func:`lane_spectral_radii`'s ``sensor``, e.g. a rig profile's), the state also
holds the sensor's memory: the ``d`` positions (and, with an exact delayed velocity, the ``d``
velocities) of the samples a delay of ``d`` still has to deliver, plus one more position
when the velocity is differenced. Noise and quantisation are left out (they are not
differentiable either); the delay, the differencing, the valve lag and every state of the
controller (an estimator's included) are in the map.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from controllers import Controller
from controllers.vectorized import controller_lanes
from pm_mujoco.core import hysteresis as _hysteresis
from pm_mujoco.core.params import PlantConfig, check_range
from pm_mujoco.core.physics import physics_profile
from pm_mujoco.design.linear_loop import (
    SensedMemory,
    newton_step,
    pinned_memory,
    sensor_memory,
    split_memory,
)
from pm_mujoco.sim.engine import BatchLanes, PlantLane, control_sample, control_substeps
from pm_mujoco.sim.plant import Plant

__all__ = [
    "StabilityResult",
    "closed_loop_map",
    "lane_spectral_radii",
    "sampled_data_stability",
    "sensor_memory",
]


@dataclass(frozen=True)
class StabilityResult:
    """Outcome of :func:`sampled_data_stability`.

    Attributes
    ----------
    spectral_radius : float
        Largest eigenvalue modulus of the period map's Jacobian (< 1: stable).
    eigenvalues : ndarray
        All eigenvalues (complex).
    jacobian : ndarray
        The Jacobian, state order ``state_names``.
    state_names : tuple of str
    operating_point : ndarray
        The fixed point ``s*``.
    control_rate_hz : float
    reference_m : float
        The constant reference the loop was linearised at [m].
    """

    spectral_radius: float
    eigenvalues: np.ndarray
    jacobian: np.ndarray
    state_names: tuple[str, ...]
    operating_point: np.ndarray
    control_rate_hz: float
    reference_m: float

    @property
    def stable(self) -> bool:
        """True if the spectral radius is below 1."""
        return bool(self.spectral_radius < 1.0)


class closed_loop_map:
    """The period map ``Phi`` of a controller and a plant, as a callable on state vectors.

    Parameters
    ----------
    controller : Controller
        Used as a template; it is copied, never modified.
    plant_config : PlantConfig
    control_rate_hz : float
    reference_m : float
        Constant reference [m].
    backend : {"native", "hook"}
    """

    def __init__(
        self,
        controller: Controller,
        plant_config: PlantConfig,
        control_rate_hz: float,
        reference_m: float,
        backend: str = "native",
    ) -> None:
        controller, pinned = pinned_memory(controller, [plant_config])
        self._pinned = {key: float(values[0]) for key, values in pinned.items()}
        self.controller = copy.deepcopy(controller)
        self.controller.reset()
        self.plant = Plant(plant_config, backend=backend)
        self.nsub = control_substeps(control_rate_hz, plant_config.timestep_s)
        self.reference_m = reference_m
        self._has_act = self.plant.model.na > 0
        self._observed = PlantLane(self.plant).observer_pressure(1.0 / control_rate_hz)
        # Controller memory: the float entries are state, bools are fixed (started = True).
        self.controller.compute(0.0, reference_m, 0.0, reference_m, 0.0, 0.0)
        self.controller.notify_applied(self.controller.last_command_pa)
        self._fixed, self._float_keys = split_memory(
            self.controller.settle_memory(self.controller.get_state()), self._pinned
        )
        names = ["x_m", "xd_m_per_s"] + (["valve_pressure_pa"] if self._has_act else [])
        self.state_names = tuple(names + [f"controller{k}" for k in self._float_keys])

    def initial_guess(self) -> np.ndarray:
        """Rest at the reference, valve at the command, controller memory after one sample."""
        head = [self.reference_m, 0.0] + ([self.controller.last_command_pa] if self._has_act else [])
        mem = self.controller.settle_memory(self.controller.get_state())
        return np.array(head + [float(mem[k]) for k in self._float_keys])

    def __call__(self, s: np.ndarray) -> np.ndarray:
        p, c = self.plant, self.controller
        mujoco.mj_resetData(p.model, p.data)
        p.data.qpos[0] = s[0]
        p.data.qvel[0] = s[1]
        i = 2
        if self._has_act:
            p.data.act[0] = s[2]
            i = 3
        floats = {k: float(v) for k, v in zip(self._float_keys, s[i:], strict=True)}
        c.set_state({**self._fixed, **self._pinned, **floats})
        control_sample(
            c, 0.0, float(s[0]), float(s[1]), self.reference_m, 0.0, 0.0, p.set_pressure, observed=self._observed
        )
        p.step(self.nsub)
        head = [p.x_m, p.xd_m_per_s] + ([float(p.data.act[0])] if self._has_act else [])
        mem = c.get_state()
        return np.array(head + [float(mem[k]) for k in self._float_keys])


def _jacobian(phi, s: np.ndarray, scales: np.ndarray) -> np.ndarray:
    n = len(s)
    jac = np.empty((n, n))
    for j in range(n):
        h = 1e-6 * scales[j]
        sp = s.copy()
        sm = s.copy()
        sp[j] += h
        sm[j] -= h
        jac[:, j] = (phi(sp) - phi(sm)) / (2 * h)
    return jac


def sampled_data_stability(
    controller: Controller,
    plant_config: PlantConfig | None = None,
    *,
    control_rate_hz: float | None = None,
    reference_m: float = 0.015,
    backend: str = "native",
    newton_iterations: int = 8,
) -> StabilityResult:
    """Spectral radius of the closed loop linearised over one control period.

    Parameters
    ----------
    controller : Controller
        The controller (copied; its ``dt_s`` sets the default rate).
    plant_config : PlantConfig, optional
        The plant; its Coulomb friction is set to 0 for the linearisation.
    control_rate_hz : float, optional
        Default ``1/controller.dt_s``.
    reference_m : float
        Constant reference (operating point) [m]; default 15 mm.
    backend : {"native", "hook"}
    newton_iterations : int
        Iterations of Newton's method for the fixed point.

    Returns
    -------
    StabilityResult

    Raises
    ------
    RuntimeError
        If the fixed point is not found (residual above 1e-9 relative), or the pressure at it
        is saturated (the linearisation would then describe a clamped, open-loop plant).
    """
    plant_config = PlantConfig() if plant_config is None else plant_config
    rate = 1.0 / controller.dt_s if control_rate_hz is None else control_rate_hz
    check_range("reference_m", reference_m, 0.0, 0.045, unit="m")
    config = plant_config.replace(coulomb_friction_n=0.0)
    phi = closed_loop_map(controller, config, rate, reference_m, backend)
    s = phi.initial_guess()
    scales = np.maximum(np.abs(s), 1.0)
    scales[0] = 1e-3  # x [m]
    scales[1] = 1e-2  # xd [m/s]
    residual = math.inf
    for _ in range(newton_iterations):
        f = phi(s) - s
        residual = float(np.max(np.abs(f) / scales))
        if residual < 1e-12:
            break
        jac = _jacobian(phi, s, scales)
        s = s - np.linalg.solve(jac - np.eye(len(s)), f)
        scales = np.maximum(scales, np.abs(s))
    f = phi(s) - s
    residual = float(np.max(np.abs(f) / scales))
    if residual > 1e-9:
        raise RuntimeError(f"sampled_data_stability: no fixed point found (scaled residual {residual:.3g})")
    pmin, pmax = config.pressure_min_pa, config.pressure_max_pa
    phi(s)
    p_op = phi.plant.commanded_pressure_pa
    if not pmin < p_op < pmax:
        raise RuntimeError(f"sampled_data_stability: the pressure at the operating point is saturated ({p_op:g} Pa)")
    jac = _jacobian(phi, s, scales)
    eig = np.linalg.eigvals(jac)
    return StabilityResult(
        spectral_radius=float(np.max(np.abs(eig))),
        eigenvalues=eig,
        jacobian=jac,
        state_names=phi.state_names,
        operating_point=s,
        control_rate_hz=float(rate),
        reference_m=float(reference_m),
    )


class _LaneMap(SensedMemory):
    """The period map of :class:`closed_loop_map` for ``L`` lanes at once (native batch).

    Lane ``l`` runs plant ``configs[l]`` at the constant reference ``references_m[l]``. With a
    physics profile (``physics``, :mod:`pm_mujoco.core.physics`) the state also holds the
    chamber's gauge pressure and the regulator's integral (with a chamber), and the play
    operators of a hysteresis sit at :attr:`centre_pa` (stuck; see :func:`lane_spectral_radii`).
    """

    def __init__(
        self,
        controller: Controller,
        configs,
        references_m,
        rate_hz: float,
        nthread,
        model_cache,
        sensor=None,
        lanes=None,
        physics=None,
    ) -> None:
        self.lanes = BatchLanes(configs, nthread, model_cache, physics=physics) if lanes is None else lanes
        self.has_act = self.lanes.has_valve_lag
        super().__init__(controller, configs, sensor, 1.0 / rate_hz, 3 if self.has_act else 2)
        self.ctrl = controller_lanes(self.controller, len(configs))
        self.ctrl.raise_on_nan = False  # a lane whose Newton iterate overflows fails alone
        self.nsub = control_substeps(rate_hz, configs[0].timestep_s)
        self.xr = np.asarray(references_m, dtype=float)
        self.observed = self.lanes.observer_pressure(1.0 / rate_hz)
        chamber = self.lanes.chamber
        #: The chamber's state is in the map: its gauge pressure [Pa] and the regulator's integral [-].
        self.has_chamber = chamber is not None and not chamber.instant
        #: The muscle force has play operators (held stuck at :attr:`centre_pa`).
        self.has_hysteresis = chamber is not None and chamber.hysteresis is not None
        #: Where the play operators sit [Pa gauge], per lane: ``None`` puts them at each
        #: evaluation's applied command (no hysteresis force at a hold, the fixed point's
        #: search); an array holds them there (the Jacobian at the fixed point).
        self.centre_pa: np.ndarray | None = None
        #: Lanes whose play operators moved in the last evaluation (a slip: not the stuck linearisation).
        self.slipped = np.zeros(len(configs), dtype=bool)
        self.applied_pa = np.zeros(len(configs))
        self.chamber_at = self.plant_states + self.n_past_x + self.n_past_v
        self.head = self.chamber_at + (2 if self.has_chamber else 0)

    def __call__(self, S: np.ndarray) -> np.ndarray:
        bad = ~np.all(np.isfinite(S), axis=1)
        if bad.any():  # a lane whose Newton step failed: run it from a finite state, report NaN
            S = np.where(bad[:, None], np.nan_to_num(S, nan=0.0, posinf=0.0, neginf=0.0), S)
            S[bad, 0] = self.xr[bad]
            out = self._map(S)
            out[bad] = np.nan
            return out
        return self._map(S)

    def _map(self, S: np.ndarray) -> np.ndarray:
        lanes, c = self.lanes, self.ctrl
        head = self.head
        base = self.plant_states
        lanes.reset(S[:, 0], S[:, 1], S[:, 2] if self.has_act else None)
        chamber = lanes.chamber
        if self.has_chamber:
            chamber.pressure_pa = chamber.params.atmosphere_pa + S[:, self.chamber_at]
            chamber.integral = S[:, self.chamber_at + 1].copy()
        c.set_state({**self.fixed, **self.pinned, **{k: S[:, head + i] for i, k in enumerate(self.float_keys)}})
        xm, xdm = self.measured(S)
        _, applied = control_sample(c, 0.0, xm, xdm, self.xr, 0.0, 0.0, lanes.apply, observed=self.observed)
        self.applied_pa = applied.copy()
        if self.has_hysteresis:
            centre = applied.copy() if self.centre_pa is None else self.centre_pa
            params = chamber.hysteresis
            chamber.h_state = _hysteresis.initial_state(params, centre)
            chamber.hysteresis_n = _hysteresis.hysteresis_force_n(params, chamber.h_state, chamber.gauge_pa)
        with np.errstate(all="ignore"):
            lanes.hold(self.nsub, -math.inf, math.inf)  # no safety stop inside the linearisation
        if chamber is not None:  # the engine's notification after a hold: the pressure that acted over it
            c.notify_applied(chamber.hold_mean_gauge_pa)
        if self.has_hysteresis:
            self.slipped = np.any([y != centre for y in chamber.h_state], axis=0)
        x, xd = lanes.read()
        cols = [x, xd] + ([lanes.chamber_pressure()] if self.has_act else [])
        # the sensor's memory shifts by one sample: this sample's state becomes the newest past one
        nx, nv = self.n_past_x, self.n_past_v
        cols += [S[:, 0]] + [S[:, base + i] for i in range(nx - 1)] if nx else []
        cols += [S[:, 1]] + [S[:, base + nx + i] for i in range(nv - 1)] if nv else []
        if self.has_chamber:
            cols += [chamber.gauge_pa, chamber.integral]
        mem = c.get_state()
        return np.column_stack(cols + [mem[k] for k in self.float_keys])


def lane_spectral_radii(
    controller: Controller,
    plant_configs,
    references_m,
    *,
    newton_iterations: int = 16,
    nthread: int | None = None,
    model_cache: dict | None = None,
    chord_jacobian: np.ndarray | None = None,
    return_jacobians: bool = False,
    sensor=None,
    lane_cache: dict | None = None,
    physics=None,
):
    """:func:`sampled_data_stability`'s spectral radius for many (plant, reference) pairs at once.

    All maps are evaluated as lanes of one native batch: the residuals with one lane per
    pair, the central-difference Jacobians with ``2n`` lanes per pair. Newton's method keeps
    the Jacobian of its start for several steps (a chord method: one batched residual per
    step) and refreshes it every fourth step; the radius is taken from a fresh Jacobian at
    the fixed point. Pairs whose fixed point is not found, or is saturated, get ``inf``
    (what :func:`sampled_data_stability` reports as a ``RuntimeError``).

    Parameters
    ----------
    controller : Controller
        The controller (its lanes are used; it is not modified).
    plant_configs : sequence of PlantConfig
        One per pair; Coulomb friction is set to 0 for the linearisation.
    references_m : sequence of float
        Constant reference of each pair [m], in [0, 0.045].
    newton_iterations : int
        Most Newton (chord) steps.
    nthread : int, optional
        Threads of the batch.
    model_cache : dict, optional
        Compiled models by config, shared between calls.
    chord_jacobian : ndarray, optional
        ``(pairs, n, n)`` Jacobians to start the chord method with instead of computing them
        at the initial guess (e.g. those of a nearby gain set, from ``return_jacobians``); it
        only steers the search for the fixed point, the radius always comes from a fresh
        Jacobian there. Ignored unless its shape fits and it is finite.
    return_jacobians : bool
        Also return the Jacobians at the fixed points.
    sensor : Sensor, optional
        What the controller measures: its delay and differencing enter the map (noise and
        quantisation do not; see the module docstring).
    lane_cache : dict, optional
        The batches of plants (:class:`~pm_mujoco.sim.engine.BatchLanes`) by plant configs and
        thread count, shared between calls with the same plants (a tuning's corners): every
        map resets the batch's whole state first, so a reused batch gives the same numbers
        as a new one, without building it again.
    physics : {"seed", "realistic", "chamber", "hysteresis"} or RealisticPhysics, optional
        The plant's physics profile (:func:`pm_mujoco.core.physics.physics_profile`; default
        the seed's). A chamber replaces the configs' valve lag, as in a rollout, and adds
        the chamber's gauge pressure [Pa] and the regulator's integral [-] to the state,
        after the sensor's memory. A hysteresis is linearised with its play operators stuck
        where the fixed point puts them (see the Notes).

    Returns
    -------
    numpy.ndarray
        Spectral radius per pair (and the ``(pairs, n, n)`` Jacobians with
        ``return_jacobians``).

    Raises
    ------
    RuntimeError
        If a play operator slipped in a step of the final Jacobian (its linearisation would
        not be the stuck one; it cannot happen with the steps used, this is a guard).

    Notes
    -----
    On a physics profile (:mod:`pm_mujoco.core.physics`):

    - **The fixed point.** At a hold with a constant reference the chamber's pressure equals the
      command and the regulator's integral and opening are 0 (no flow into a still muscle).
    - **The hysteresis** (rate-independent play operators) has no derivative where an operator
      starts to slip; at a hold within its band every operator is stuck and the force is
      ``h = (W/2N) * sum_i (y_i - P)/r_i`` with the ``y_i`` constant: a linear function of the
      pressure, a local stiffness ``dh/dP = -(W/2N) * sum_i 1/r_i`` (-2.5e-4 N/Pa by default,
      35 % of set C's ``F1``). The map is linearised with the operators stuck at the centre of
      their band, ``y_i = P*`` (no hysteresis force at the fixed point, so the fixed point is
      that of the plant without hysteresis): the stuck operators are constants of the map, not
      states (each would be an eigenvalue of exactly 1, a memory that does not decay). A
      difference step moves the pressure by far less than the smallest radius ``r_1`` (12.5 kPa
      by default), so no operator slips; the final Jacobian checks it.
    - **The valve** has different small-signal gains for filling and venting (a kink at the
      closed valve, where the fixed point is). Central differences average the two one-sided
      slopes: the describing-function gain of the kink for an oscillation about the hold.
    """
    from pm_mujoco.sim.batch import default_nthread

    profile = physics_profile(physics)
    configs = [c.replace(coulomb_friction_n=0.0) for c in plant_configs]
    if profile is not None and profile.replaces_valve_lag:
        configs = [c.replace(valve_time_constant_s=0.0) for c in configs]  # the chamber replaces the lag
    refs = np.array([check_range("reference_m", r, 0.0, 0.045, unit="m") for r in references_m], dtype=float)
    m = len(configs)
    rate = 1.0 / controller.dt_s
    nthread = default_nthread() if nthread is None else nthread
    cache = {} if model_cache is None else model_cache
    plants_key = tuple(configs) if lane_cache is not None else None

    def lanes_of(copies: int) -> BatchLanes | None:
        """The batch of ``copies`` times the plants, from ``lane_cache`` (``None``: build one)."""
        if lane_cache is None:
            return None
        key = (plants_key, copies, nthread, profile)
        if key not in lane_cache:
            lane_cache[key] = BatchLanes(configs * copies, nthread, cache, physics=profile)
        return lane_cache[key]

    phi = _LaneMap(controller, configs, refs, rate, nthread, cache, sensor, lanes_of(1), profile)
    n = phi.head + len(phi.float_keys)
    jac_map = _LaneMap(
        controller, configs * (2 * n), np.tile(refs, 2 * n), rate, nthread, cache, sensor, lanes_of(2 * n), profile
    )

    # initial guess: rest at the reference, valve at the command, memory after one sample (settled)
    controller = pinned_memory(controller, configs)[0]  # what the maps linearise (adapting memory held)
    template_ctrl = controller_lanes(controller, m)
    template_ctrl.reset()
    template_ctrl.compute(0.0, refs, np.zeros(m), refs, 0.0, 0.0)
    template_ctrl.notify_applied(template_ctrl.last_command_pa)
    mem = controller.settle_memory(template_ctrl.get_state())
    head = [refs, np.zeros(m)] + ([template_ctrl.last_command_pa] if phi.has_act else [])
    head += [refs] * phi.n_past_x + [np.zeros(m)] * phi.n_past_v
    head += [template_ctrl.last_command_pa, np.zeros(m)] if phi.has_chamber else []  # chamber at the command
    S = np.column_stack(head + [mem[k] for k in phi.float_keys])

    def scales_at(S: np.ndarray) -> np.ndarray:
        """Per-entry scale of the state: 1 mm, 10 mm/s, else max(|s|, 1)."""
        out = np.maximum(np.abs(np.nan_to_num(S)), 1.0)
        out[:, 0] = 1e-3  # x [m]
        out[:, 1] = 1e-2  # xd [m/s]
        base = 3 if phi.has_act else 2
        out[:, base : base + phi.n_past_x] = 1e-3  # past positions [m]
        out[:, base + phi.n_past_x : phi.chamber_at] = 1e-2  # past velocities [m/s]
        return out

    scales = scales_at(S)

    def jacobian(S: np.ndarray, scales: np.ndarray) -> np.ndarray:
        h = 1e-6 * scales  # (m, n)
        plus = np.repeat(S[None], n, axis=0)  # (n, m, n): perturbation j of every pair
        minus = plus.copy()
        idx = np.arange(n)
        plus[idx, :, idx] += h.T
        minus[idx, :, idx] -= h.T
        out = jac_map(np.concatenate([plus.reshape(-1, n), minus.reshape(-1, n)]))
        fp, fm = out[: n * m].reshape(n, m, n), out[n * m :].reshape(n, m, n)
        return np.transpose((fp - fm) / (2 * h.T[:, :, None]), (1, 2, 0))  # (m, n_out, n_in)

    with np.errstate(all="ignore"):
        usable = chord_jacobian is not None and chord_jacobian.shape == (m, n, n) and np.isfinite(chord_jacobian).all()
        jac = chord_jacobian if usable else jacobian(S, scales)
        for it in range(newton_iterations):
            f = phi(S) - S
            residual = np.max(np.abs(f) / scales, axis=1)
            todo = residual >= 1e-12
            if not todo.any():
                break
            if it and it % 4 == 0:
                jac = jacobian(S, scales)
            S = S - newton_step(jac, f, todo)
            scales = np.maximum(scales, np.abs(np.nan_to_num(S)))
        f = phi(S) - S
        residual = np.max(np.abs(f) / scales, axis=1)
        p_op = phi.applied_pa.copy()  # the command the map applied at the fixed point
        pmin = np.array([c.pressure_min_pa for c in configs])
        pmax = np.array([c.pressure_max_pa for c in configs])
        jac_map.centre_pa = np.tile(p_op, 2 * n)  # play operators stuck at the fixed point's pressure
        jac = jacobian(S, scales_at(S))  # steps from the fixed point alone: the radius does not depend on the path
        jac_map.centre_pa = None
        slipped = jac_map.slipped.reshape(2 * n, m).any(axis=0)
    radii = np.full(m, math.inf)
    good = (residual <= 1e-9) & (pmin < p_op) & (p_op < pmax) & np.all(np.isfinite(jac), axis=(1, 2))
    if (good & slipped).any():
        raise RuntimeError("lane_spectral_radii: a play operator slipped in a difference step of the Jacobian")
    if good.any():
        radii[good] = np.max(np.abs(np.linalg.eigvals(jac[good])), axis=1)
    if usable and not good.all():  # the borrowed Jacobian misled the search: those pairs again, from scratch
        again = np.flatnonzero(~good)
        radii[again], jac[again] = lane_spectral_radii(
            controller,
            [plant_configs[i] for i in again],
            [references_m[i] for i in again],
            newton_iterations=newton_iterations,
            nthread=nthread,
            model_cache=model_cache,
            return_jacobians=True,
            sensor=sensor,
            physics=profile,
        )
    return (radii, jac) if return_jacobians else radii
