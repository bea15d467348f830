"""The sampled-data loop's period map without the simulator: exact ZOH plant, controller by differences.

:func:`pm_mujoco.design.stability.lane_spectral_radii` linearises one control period through
MuJoCo. This module builds the same period map ``s_{k+1} = Phi(s_k)`` from its two parts and
no physics engine (it imports no MuJoCo):

**The plant over one hold.** At an equilibrium ``x0`` (rest, the pressure
``P0 = holding_pressure(x0)`` of :func:`pm_mujoco.core.force_law.holding_pressure`) the plant

    M*xdd = F(P) - K(P)*x - B(P)*xd - M*g - c*xd

(viscous joint friction ``c``; Coulomb friction left out, as the simulator's linearisation
does) is linearised in ``z = (x, xd[, P_chamber])``, the chamber pressure being a state with a
first-order valve lag ``tau`` (``P_ch' = (u - P_ch)/tau``; without a lag the command ``u``
drives the force directly)::

    z' = A (z - z0) + b (u - P0),   A = [[0, 1, 0], [-K(P0)/M, -(B(P0) + c)/M, g/M], [0, 0, -1/tau]],
    b = [0, 0, 1/tau]   (g = dF/dP - dK/dP*x0 = F1 - K1*x0)

and discretised over the period ``T`` with the input held: the exponential of the augmented
matrix ``[[A, b], [0, 0]]*T`` (``integrator="exact"``, :func:`scipy.linalg.expm`), or the
composition of the simulator's physics steps (``integrator="rk4"``, the default: one classical
RK4 step of a linear system is the Taylor polynomial of degree 4 of the step's matrix, which is
what MuJoCo integrates). Around the equilibrium the plant's own flow is constant, so its
variational equation is this linear system and the plant part is exact (for ``"rk4"``: exactly
the simulated plant's). The two differ by the simulator's RK4 error at 1 ms: up to about 2e-5 in
the radius on the shipped presets, where ``"rk4"`` agrees with the simulator's radius to about
2e-6 (the rest is the simulator's finite differences).

**The controller at a sample.** The controller's own law on the measured position and velocity
(the sensor's delay and differenced velocity as in the simulator's map), the command clamped by
the supply, and the pressure the controller is told it had (with a valve lag, the hold mean from
the chamber pressure at the sample): its command and new memory as functions of the state are
differentiated by central differences (steps ``1e-6`` times the entry's scale, as the
simulator's map), vectorised over lanes with :class:`controllers.vectorized.ControllerLanes`.

**Composed,** the Jacobian is the plant's ``Ad`` plus ``bd`` times the command's gradient in the
plant rows, the sensor memory's shift, and the memory's gradient. The fixed point comes from
Newton's method (a chord method: the Jacobian refreshed every fourth step) on the map with the
plant linearised at the current iterate's position (at the fixed point the linearisation is
exact, so the fixed point is the simulator's); the radius from a fresh Jacobian there. The state and
its order are those of :func:`~pm_mujoco.design.stability.lane_spectral_radii`, and so are the
answers: an ``inf`` radius where the fixed point is not found or the command is saturated there.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from scipy.linalg import expm

from controllers import Controller
from controllers.vectorized import ControllerLanes, controller_lanes
from pm_mujoco.core.force_law import holding_pressure, muscle_curves
from pm_mujoco.core.params import PlantConfig, check_range

__all__ = [
    "INTEGRATORS",
    "SensedMemory",
    "fast_spectral_radii",
    "newton_step",
    "phi_template",
    "pinned_memory",
    "plant_period_map",
    "sensor_memory",
    "split_memory",
]

#: How the plant's linearisation is discretised over a period: exactly, or as the simulator's RK4.
INTEGRATORS = ("exact", "rk4")


def sensor_memory(sensor) -> tuple[int, bool]:
    """``(delay_samples, differenced)`` of a sensor for the period map (``(0, False)`` for none).

    Raises
    ------
    ValueError
        For a filtered differenced velocity (its filter state is not part of the map).
    """
    if sensor is None:
        return 0, False
    if sensor.velocity_filter_s > 0.0:
        raise ValueError("Parameter `sensor`: a filtered velocity is not supported by the period map")
    return sensor.delay_samples, sensor.differentiates


def split_memory(memory: dict, pinned=()) -> tuple[dict, list[str]]:
    """A controller's ``get_state()`` split into its fixed flags (bools, e.g. ``started``) and
    the names of its float entries, which are the period map's controller state; the entries
    named in ``pinned`` are neither (the map holds them, :meth:`controllers.Controller.linearisation`)."""
    fixed = {k: v for k, v in memory.items() if isinstance(v, bool)}
    return fixed, [k for k in memory if k not in fixed and k not in pinned]


def pinned_memory(controller: Controller, configs) -> tuple[Controller, dict[str, np.ndarray]]:
    """:meth:`controllers.Controller.linearisation` on the plants of ``configs``: the controller to
    linearise and the memory it holds, as one array per entry (one value per lane)."""
    linearised, pinned = controller.linearisation([c.muscle for c in configs])
    return linearised, {key: np.asarray(values, dtype=float) for key, values in pinned.items()}


def phi_template(controller: Controller) -> dict:
    """The controller's memory after one sample at rest at 15 mm (which entries are state)."""
    c = copy.deepcopy(controller)
    c.reset()
    c.compute(0.0, 0.015, 0.0, 0.015, 0.0, 0.0)
    c.notify_applied(c.last_command_pa)
    return c.settle_memory(c.get_state())


def _hold_mean_factor(tau_s: np.ndarray, period_s: float) -> np.ndarray:
    """``(tau/T)*(1 - exp(-T/tau))``, 0 without a lag (the simulator's ``hold_mean_factor``)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(tau_s > 0.0, tau_s / period_s * -np.expm1(-period_s / np.where(tau_s > 0.0, tau_s, 1.0)), 0.0)


def _coefficients(configs) -> dict[str, np.ndarray]:
    """The plant's numbers per lane, as arrays (``muscle`` a namespace of coefficient arrays)."""

    class _Muscle:
        pass

    muscle = _Muscle()
    for name in ("F0", "F1", "K0", "K1", "B0", "B1", "mass_kg", "weight_n"):
        setattr(muscle, name, np.array([getattr(c.muscle, name) for c in configs], dtype=float))
    return {
        "muscle": muscle,
        "viscous": np.array([c.viscous_friction_ns_per_m for c in configs], dtype=float),
        "tau": np.array([c.valve_time_constant_s for c in configs], dtype=float),
        "timestep": np.array([c.timestep_s for c in configs], dtype=float),
        "pmin": np.array([c.pressure_min_pa for c in configs], dtype=float),
        "pmax": np.array([c.pressure_max_pa for c in configs], dtype=float),
    }


def plant_period_map(
    configs, x0_m, period_s: float, *, integrator: str = "exact", _coef: dict | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plant's linearised period map at rest at ``x0_m``, one per lane.

    Parameters
    ----------
    configs : sequence of PlantConfig
        The plants (all with a valve lag or all without).
    x0_m : array_like
        Contraction of each lane's equilibrium [m].
    period_s : float
        The hold [s].
    integrator : {"exact", "rk4"}
        ``"exact"``: the matrix exponential; ``"rk4"``: the simulator's classical RK4 steps of
        each config's ``timestep_s`` (the period must be a whole number of them).

    Returns
    -------
    ad : ndarray, shape (L, k, k)
        ``dz_{k+1}/dz_k`` with ``z = (x, xd[, P_chamber])``.
    bd : ndarray, shape (L, k)
        ``dz_{k+1}/du`` [per Pa] for the held command ``u``.
    p0 : ndarray, shape (L,)
        The holding pressure at ``x0_m`` [Pa] (NaN where none holds the mass).
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"Parameter `integrator`: must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
    coef = _coefficients(configs) if _coef is None else _coef
    mu = coef["muscle"]
    x0 = np.broadcast_to(np.asarray(x0_m, dtype=float), mu.F0.shape)
    p0 = holding_pressure(mu, x0)
    _f, k_p, b_p = muscle_curves(mu, p0)
    mass = mu.mass_kg
    gain = mu.F1 - mu.K1 * x0  # dF/dP - dK/dP*x at rest [N/Pa]
    tau = coef["tau"]
    lag = bool(tau[0] > 0.0)
    if np.any((tau > 0.0) != lag):
        raise ValueError("Parameter `configs`: all plants must have a valve lag, or none")
    n = len(x0)
    k = 3 if lag else 2
    aug = np.zeros((n, k + 1, k + 1))
    aug[:, 0, 1] = 1.0
    aug[:, 1, 0] = -k_p / mass
    aug[:, 1, 1] = -(b_p + coef["viscous"]) / mass
    if lag:
        aug[:, 1, 2] = gain / mass
        aug[:, 2, 2] = -1.0 / tau
        aug[:, 2, 3] = 1.0 / tau
    else:
        aug[:, 1, 2] = gain / mass
    bad = ~np.isfinite(aug).all(axis=(1, 2))
    aug[bad] = 0.0
    if integrator == "exact":
        phi = expm(aug * period_s)
    else:
        phi = np.empty_like(aug)
        for h in np.unique(coef["timestep"]):  # one batch per physics step
            lanes = coef["timestep"] == h
            steps = round(period_s / h)
            if abs(steps * h - period_s) > 1e-9 * period_s:
                raise ValueError(f"Parameter `period_s`: {period_s!r} s is not a whole number of {h!r} s steps")
            ah = aug[lanes] * h
            term = np.broadcast_to(np.eye(k + 1), ah.shape)
            step = term.copy()
            for order in range(1, 5):  # one classical RK4 step of a linear system: exp's Taylor polynomial
                term = term @ ah / order
                step = step + term
            phi[lanes] = np.linalg.matrix_power(step, steps)
    phi[bad] = np.nan
    return phi[:, :k, :k], phi[:, :k, k], p0


class SensedMemory:
    """The state layout both period maps share (this module's and :mod:`pm_mujoco.design.stability`'s):
    the plant's ``plant_states`` entries (position, velocity and, with a valve lag, the chamber
    pressure), then the sensor's past positions and velocities, then, after anything the map adds,
    the controller's float memory; and the reading the controller takes from it.

    Parameters
    ----------
    controller : Controller
        The controller; :attr:`controller` is its linearisation on ``configs`` (:func:`pinned_memory`).
    configs : sequence of PlantConfig
        The lanes' plants.
    sensor : pm_mujoco.core.sensing.Sensor or None
        What the controller measures (:func:`sensor_memory`).
    period_s : float
        The control period [s].
    plant_states : int
        How many plant states come first (2, or 3 with a valve lag).
    """

    def __init__(self, controller: Controller, configs, sensor, period_s: float, plant_states: int) -> None:
        self.controller, self.pinned = pinned_memory(controller, configs)
        self.period_s = period_s
        self.plant_states = plant_states
        self.fixed, self.float_keys = split_memory(phi_template(self.controller), self.pinned)
        self.delay, self.differenced = sensor_memory(sensor)
        #: Past positions and past velocities in the state (the sensor's delay; a differenced velocity
        #: needs one more position and no velocity).
        self.n_past_x = self.delay + (1 if self.differenced else 0)
        self.n_past_v = 0 if self.differenced else self.delay

    def measured(self, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sensor's reading at this sample, ``(x [m], xd [m/s])`` per row of ``S``: the position
        ``delay`` samples back and its velocity (or the difference of two past positions)."""
        k, nx = self.plant_states, self.n_past_x
        past_x = [S[:, 0]] + [S[:, k + i] for i in range(nx)]
        past_v = [S[:, 1]] + [S[:, k + nx + i] for i in range(self.n_past_v)]
        d = self.delay
        if self.differenced:
            return past_x[d].copy(), (past_x[d] - past_x[d + 1]) / self.period_s
        return past_x[d].copy(), past_v[d].copy()


class _ControllerPart(SensedMemory):
    """The controller's half of the period map for ``L`` lanes: ``s -> (command, new memory)``."""

    def __init__(
        self, controller: Controller, references_m, period_s: float, coef: dict, lag: bool, sensor, configs
    ) -> None:
        super().__init__(controller, configs, sensor, period_s, 3 if lag else 2)
        self.xr = np.asarray(references_m, dtype=float)
        self.coef = coef
        self.lag = lag
        self.factor = _hold_mean_factor(coef["tau"], period_s)
        self.head = self.plant_states + self.n_past_x + self.n_past_v
        self.n = self.head + len(self.float_keys)
        self._lanes: dict[int, ControllerLanes] = {}

    def lanes(self, copies: int) -> ControllerLanes:
        if copies not in self._lanes:
            lanes = controller_lanes(self.controller, copies * len(self.xr))
            lanes.raise_on_nan = False
            self._lanes[copies] = lanes
        return self._lanes[copies]

    def __call__(self, S: np.ndarray, copies: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """``(p, memory)`` of the lanes ``S`` (``copies`` times the pairs, stacked): the clamped
        command [Pa] and the memory after the sample, ``(rows, len(float_keys))``."""
        c = self.lanes(copies)
        xm, xdm = self.measured(S)
        head = self.head
        held = {key: np.tile(values, copies) for key, values in self.pinned.items()}
        c.set_state({**self.fixed, **held, **{key: S[:, head + i] for i, key in enumerate(self.float_keys)}})
        xr = np.tile(self.xr, copies)
        with np.errstate(all="ignore"):
            p_cmd = c.compute(0.0, xm, xdm, xr, 0.0, 0.0)
            p = np.clip(p_cmd, np.tile(self.coef["pmin"], copies), np.tile(self.coef["pmax"], copies))
            if self.lag:
                factor = np.tile(self.factor, copies)
                c.notify_applied(p + (S[:, 2] - p) * factor)
            else:
                c.notify_applied(p)
        mem = c.get_state()
        return p, np.column_stack([mem[key] for key in self.float_keys])


def _scales(S: np.ndarray, part: _ControllerPart) -> np.ndarray:
    """Per-entry scale of the state: 1 mm, 10 mm/s, else max(|s|, 1) (the simulator map's)."""
    out = np.maximum(np.abs(np.nan_to_num(S)), 1.0)
    out[:, 0] = 1e-3
    out[:, 1] = 1e-2
    k, nx = part.plant_states, part.n_past_x
    out[:, k : k + nx] = 1e-3
    out[:, k + nx : part.head] = 1e-2
    return out


def _evaluate(part: _ControllerPart, S: np.ndarray, ad, bd, p0, scales, with_jacobian: bool = True):
    """The map's value at ``S`` (plant linearised at ``S``'s position) and, optionally, its Jacobian."""
    m, n = S.shape
    k, nx, nv, head = part.plant_states, part.n_past_x, part.n_past_v, part.head
    p, mem = part(S)
    z0 = np.zeros((m, k))
    z0[:, 0] = S[:, 0]
    if k == 3:
        z0[:, 2] = p0
    dz = S[:, :k] - z0
    out = np.empty_like(S)
    out[:, :k] = z0 + np.einsum("lij,lj->li", ad, dz) + bd * (p - p0)[:, None]
    if nx:
        out[:, k] = S[:, 0]
        out[:, k + 1 : k + nx] = S[:, k : k + nx - 1]
    if nv:
        out[:, k + nx] = S[:, 1]
        out[:, k + nx + 1 : head] = S[:, k + nx : head - 1]
    out[:, head:] = mem
    if not with_jacobian:
        return out, p, None
    h = 1e-6 * scales  # (m, n)
    plus = np.repeat(S[None], n, axis=0)  # (n, m, n): perturbation j of every pair
    minus = plus.copy()
    idx = np.arange(n)
    plus[idx, :, idx] += h.T
    minus[idx, :, idx] -= h.T
    pp, mp = part(np.concatenate([plus.reshape(-1, n), minus.reshape(-1, n)]), copies=2 * n)
    dp = ((pp[: n * m] - pp[n * m :]).reshape(n, m) / (2 * h.T)).T  # (m, n_in)
    dmem = ((mp[: n * m] - mp[n * m :]).reshape(n, m, -1) / (2 * h.T[:, :, None])).transpose(1, 2, 0)
    jac = np.zeros((m, n, n))
    jac[:, :k, :k] = ad
    jac[:, :k, :] += bd[:, :, None] * dp[:, None, :]
    rows = np.arange(k, head)
    src = [0, *range(k, k + nx - 1)] if nx else []
    src += [1, *range(k + nx, head - 1)] if nv else []
    jac[:, rows, src] = 1.0
    jac[:, head:, :] = dmem
    return out, p, jac


def newton_step(jac: np.ndarray, f: np.ndarray, todo: np.ndarray) -> np.ndarray:
    """The Newton steps ``(J - I)^-1 f`` of the fixed-point problems ``Phi(s) = s``, one per lane.

    Parameters
    ----------
    jac : ndarray, shape (m, n, n)
        Jacobians of the period map.
    f : ndarray, shape (m, n)
        Residuals ``Phi(s) - s``.
    todo : ndarray of bool, shape (m,)
        Lanes still iterating; the others (and lanes with a non-finite Jacobian or residual) get
        a zero step, a singular one NaN.
    """
    step = np.zeros_like(f)
    ok = todo & np.all(np.isfinite(jac), axis=(1, 2)) & np.all(np.isfinite(f), axis=1)
    if ok.any():
        eye = np.eye(f.shape[1])
        try:
            step[ok] = np.linalg.solve(jac[ok] - eye, f[ok][:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            for i in np.flatnonzero(ok):
                try:
                    step[i] = np.linalg.solve(jac[i] - eye, f[i])
                except np.linalg.LinAlgError:
                    step[i] = np.nan
    return step


def fast_spectral_radii(
    controller: Controller,
    plant_configs,
    references_m,
    *,
    sensor=None,
    newton_iterations: int = 16,
    return_jacobians: bool = False,
    integrator: str = "rk4",
):
    """:func:`~pm_mujoco.design.stability.lane_spectral_radii`'s radii without the simulator.

    Parameters
    ----------
    controller : Controller
        The controller (its lanes are used; it is not modified).
    plant_configs : sequence of PlantConfig
        One per pair; Coulomb friction is not in the map. All with a valve lag or all without.
    references_m : sequence of float
        Constant reference of each pair [m], in [0, 0.045].
    sensor : Sensor, optional
        Its delay and differenced velocity enter the map (noise and quantisation do not; a
        filtered velocity raises ``ValueError``).
    newton_iterations : int
        Most Newton steps for the fixed point.
    return_jacobians : bool
        Also return the ``(pairs, n, n)`` Jacobians at the fixed points.
    integrator : {"rk4", "exact"}
        The plant's discretisation for the Jacobian (see :func:`plant_period_map`): ``"rk4"``
        (default) the simulator's physics steps, so the radius is that of the simulated loop
        (it agrees with the simulator's to about 2e-6 on the shipped presets); ``"exact"``
        the matrix exponential, the continuous plant's (about 2e-5 from the simulator's, the
        simulator's RK4 error at 1 ms). Newton's method uses the RK4 steps either way (same
        fixed point).

    Returns
    -------
    numpy.ndarray
        Spectral radius per pair (``inf`` where the fixed point is not found or the command
        is saturated there); with ``return_jacobians`` also the Jacobians.
    """
    configs = list(plant_configs)
    if not configs or not all(isinstance(c, PlantConfig) for c in configs):
        raise ValueError("Parameter `plant_configs`: must be a non-empty sequence of PlantConfig")
    refs = np.array([check_range("reference_m", r, 0.0, 0.045, unit="m") for r in references_m], dtype=float)
    if len(refs) != len(configs):
        raise ValueError(f"Parameter `references_m`: needs one per plant ({len(configs)}), got {len(refs)}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"Parameter `integrator`: must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
    m = len(configs)
    period = controller.dt_s
    coef = _coefficients(configs)
    lag = bool(coef["tau"][0] > 0.0)
    part = _ControllerPart(controller, refs, period, coef, lag, sensor, configs)
    controller = part.controller  # what is linearised (memory that adapts held: pinned_memory)

    # initial guess: rest at the reference, valve at the command, memory after one sample (settled)
    template = controller_lanes(controller, m)
    template.reset()
    template.compute(0.0, refs, np.zeros(m), refs, 0.0, 0.0)
    template.notify_applied(template.last_command_pa)
    mem = controller.settle_memory(template.get_state())
    head = [refs, np.zeros(m)] + ([template.last_command_pa] if lag else [])
    head += [refs] * part.n_past_x + [np.zeros(m)] * part.n_past_v
    S = np.column_stack(head + [mem[key] for key in part.float_keys])
    scales = _scales(S, part)

    def plant_at(S, how="rk4"):
        # Newton's steps use the cheap RK4 discretisation: both have the same equilibria, so the
        # fixed point does not depend on it; the radius comes from ``integrator``'s.
        return plant_period_map(configs, S[:, 0], period, integrator=how, _coef=coef)

    with np.errstate(all="ignore"):
        jac = None
        for it in range(newton_iterations):
            ad, bd, p0 = plant_at(S)
            fresh = it % 4 == 0  # a chord method: the Jacobian of the start, refreshed every fourth step
            f, _p, jac_now = _evaluate(part, S, ad, bd, p0, scales, with_jacobian=fresh)
            jac = jac_now if fresh else jac
            f = f - S
            residual = np.max(np.abs(f) / scales, axis=1)
            todo = residual >= 1e-12
            if not todo.any():
                break
            step = newton_step(jac, f, todo)
            step[todo & ~(np.all(np.isfinite(jac), axis=(1, 2)) & np.all(np.isfinite(f), axis=1))] = np.nan
            S = S - step
            scales = np.maximum(scales, np.abs(np.nan_to_num(S)))
        ad, bd, p0 = plant_at(S, integrator)
        f, p_op, _ = _evaluate(part, S, ad, bd, p0, scales, with_jacobian=False)
        residual = np.max(np.abs(f - S) / scales, axis=1)
        _, _, jac = _evaluate(part, S, ad, bd, p0, _scales(S, part))
    radii = np.full(m, math.inf)
    good = (
        (residual <= 1e-9)
        & (coef["pmin"] < p_op)
        & (p_op < coef["pmax"])
        & np.all(np.isfinite(jac), axis=(1, 2))
        & np.all(np.isfinite(S), axis=1)
    )
    if good.any():
        radii[good] = np.max(np.abs(np.linalg.eigvals(jac[good])), axis=1)
    return (radii, jac) if return_jacobians else radii
