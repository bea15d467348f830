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
the complement: see ``scripts/design_100hz_preset.py``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from controllers import Controller

from .params import PlantConfig, check_range
from .plant import Plant
from .rollout import control_substeps

__all__ = ["StabilityResult", "closed_loop_map", "sampled_data_stability"]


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
        self.controller = copy.deepcopy(controller)
        self.controller.reset()
        self.plant = Plant(plant_config, backend=backend)
        self.nsub = control_substeps(control_rate_hz, plant_config.timestep_s)
        self.reference_m = reference_m
        self._has_act = self.plant.model.na > 0
        # Controller memory: the float entries are state, bools are fixed (started = True).
        self.controller.compute(0.0, reference_m, 0.0, reference_m, 0.0, 0.0)
        self.controller.notify_applied(self.controller.last_command_pa)
        template = self.controller.get_state()
        self._fixed = {k: v for k, v in template.items() if isinstance(v, bool)}
        self._float_keys = [k for k, v in template.items() if not isinstance(v, bool)]
        names = ["x_m", "xd_m_per_s"] + (["valve_pressure_pa"] if self._has_act else [])
        self.state_names = tuple(names + [f"controller{k}" for k in self._float_keys])

    def initial_guess(self) -> np.ndarray:
        """Rest at the reference, valve at the command, controller memory after one sample."""
        head = [self.reference_m, 0.0] + ([self.controller.last_command_pa] if self._has_act else [])
        mem = self.controller.get_state()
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
        c.set_state({**self._fixed, **{k: float(v) for k, v in zip(self._float_keys, s[i:], strict=True)}})
        xr = self.reference_m
        cmd = c.compute(0.0, float(s[0]), float(s[1]), xr, 0.0, 0.0)
        c.notify_applied(p.set_pressure(cmd))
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
        raise RuntimeError(
            f"sampled_data_stability: the pressure at the operating point is saturated ({p_op:g} Pa)"
        )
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
