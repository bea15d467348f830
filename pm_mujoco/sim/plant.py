"""The simulated rig: one MuJoCo model and data, on either force path.

:class:`Plant` is what a closed loop talks to: ``reset``, ``set_pressure`` (the command,
clamped to the supply limits), ``step`` (physics steps with divergence detection) and the
measured state. It hides which force path computes the muscle force.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from pm_mujoco.core.errors import DivergenceError, ParameterError
from pm_mujoco.core.force_law import muscle_force
from pm_mujoco.core.params import SLIDER_RANGE_M, PlantConfig, check_range
from pm_mujoco.sim.hook import MuscleForceHook, callback_free
from pm_mujoco.sim.model import build_model

__all__ = ["MUJOCO_MAX_VALUE", "Plant", "bad_state"]

#: MuJoCo's bound on a sane qpos/qvel (``mjMAXVAL``): beyond it MuJoCo warns of a bad state.
MUJOCO_MAX_VALUE = 1.0e10
_NONFINITE = ("non-finite state", "the state became NaN or infinite")
_UNSTABLE = ("MuJoCo instability", "bad qacc/qpos/qvel: |qpos| or |qvel| beyond 1e10")


def bad_state(x_m, xd_m_per_s):
    """``(non_finite, beyond)``: where the state is NaN/infinite, and where it is finite but
    beyond MuJoCo's ``1e10`` (what MuJoCo flags as a bad qpos/qvel); one lane or N.

    The models are built with MuJoCo's automatic reset disabled, so a divergence leaves such
    a state (instead of a silent restart at rest) and this is how it is seen.
    """
    finite = (abs(x_m) < math.inf) & (abs(xd_m_per_s) < math.inf)  # False for NaN
    sane = (abs(x_m) < MUJOCO_MAX_VALUE) & (abs(xd_m_per_s) < MUJOCO_MAX_VALUE)
    return finite ^ True, finite & (sane ^ True)  # ^ True: logical not, for bools and bool arrays


class Plant:
    """A pneumatic muscle lifting a mass, simulated in MuJoCo.

    Parameters
    ----------
    config : PlantConfig, optional
        Coefficients, friction, limits, valve lag, physics step (default ``PlantConfig()``).
    backend : {"native", "hook"}
        Force path (see :mod:`pm_mujoco.sim.model`). ``"native"`` (default) is fast and
        thread-safe; ``"hook"`` is the Python reference with inflation/deflation damping, which
        steps in one thread at a time (:mod:`pm_mujoco.sim.hook`).

    Attributes
    ----------
    model : mujoco.MjModel
    data : mujoco.MjData
    config : PlantConfig
    backend : str
    """

    def __init__(self, config: PlantConfig | None = None, backend: str = "native") -> None:
        self.config = PlantConfig() if config is None else config
        self.backend = backend
        self.model = build_model(self.config, backend)
        self.data = mujoco.MjData(self.model)
        self._hook = MuscleForceHook(self.model, self.data, self.config) if backend == "hook" else None
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._ctrl = self.data.ctrl
        self._act = self.data.act
        self._has_lag = self.model.na > 0
        self._pmin = self.config.pressure_min_pa
        self._pmax = self.config.pressure_max_pa
        self.reset()

    # -- control --------------------------------------------------------------------
    def reset(self, x0_m: float = 0.0, xd0_m_per_s: float = 0.0, pressure0_pa: float | None = None) -> None:
        """Reset to rest (by default at ``x = 0``), time 0.

        Parameters
        ----------
        x0_m : float
            Initial contraction [m], inside the slider range.
        xd0_m_per_s : float
            Initial velocity [m/s].
        pressure0_pa : float, optional
            Initial command (and chamber pressure with a valve lag) [Pa]; default the
            lower supply limit.
        """
        lo, hi = SLIDER_RANGE_M
        x0 = check_range("x0_m", x0_m, lo, hi, unit="m")
        xd0 = check_range("xd0_m_per_s", xd0_m_per_s, -10.0, 10.0, unit="m/s")
        p0 = (
            self._pmin
            if pressure0_pa is None
            else check_range("pressure0_pa", pressure0_pa, self._pmin, self._pmax, unit="Pa")
        )
        mujoco.mj_resetData(self.model, self.data)
        self._qpos[0] = x0
        self._qvel[0] = xd0
        self._ctrl[0] = p0
        if self._has_lag:
            self._act[0] = p0
        if self._hook is not None:
            self._hook.reset(p0)
        self.forward()

    def set_pressure(self, pressure_pa: float) -> float:
        """Command a gauge pressure [Pa], held until the next call; returns it after clamping.

        The supply limits (``config.pressure_min_pa``..``pressure_max_pa``) clamp it; the
        returned value is the pressure the valve is asked for (with a valve lag the chamber
        pressure follows it with the configured time constant).
        """
        if not math.isfinite(pressure_pa):
            raise ParameterError("pressure_pa", f"must be finite, got {pressure_pa!r}")
        p = min(max(pressure_pa, self._pmin), self._pmax)
        self._ctrl[0] = p
        if self._hook is not None:
            self._hook.set_command(p)
        return p

    def hold(self, nstep: int, x_low_m: float, x_high_m: float) -> bool:
        """Advance up to ``nstep`` physics steps, stopping after the first that leaves the band.

        Used by the closed loop to see an end stop reached inside a held period: the hold
        steps one ``mj_step`` at a time and checks the position after each.

        Parameters
        ----------
        nstep : int
            Physics steps of the hold.
        x_low_m, x_high_m : float
            The band [m]: the hold stops once ``x <= x_low_m`` or ``x >= x_high_m`` (or the
            position is not a number).

        Returns
        -------
        bool
            True if it stopped early (left the band).

        Raises
        ------
        DivergenceError
            As :meth:`step`.
        """
        t0, x0, xd0 = self.data.time, self._qpos[0], self._qvel[0]
        with callback_free() if self._hook is None else self._hook.installed():
            left = self._step_singly(nstep, x_low_m, x_high_m)
        self._check_state(t0, x0, xd0)
        return left

    def _step_singly(self, nstep: int, x_low_m: float, x_high_m: float) -> bool:
        m, d, q = self.model, self.data, self._qpos
        for _ in range(nstep):
            mujoco.mj_step(m, d)
            if not x_low_m < q[0] < x_high_m:
                return True
        return False

    def _check_state(self, t0: float, x0: float, xd0: float) -> None:
        non_finite, beyond = bad_state(self._qpos[0], self._qvel[0])
        if non_finite or beyond:
            kind, reason = _NONFINITE if non_finite else _UNSTABLE
            raise DivergenceError(reason, t0, x0, xd0, kind)

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps.

        The model is built with MuJoCo's automatic reset disabled, so a diverging
        simulation shows as a bad state (:func:`bad_state`) instead of a silent restart at
        rest.

        Raises
        ------
        DivergenceError
            The state became bad (the state before this call is reported).
        """
        t0, x0, xd0 = self.data.time, self._qpos[0], self._qvel[0]
        if self._hook is None:
            with callback_free():  # refused while a hook plant steps in another thread
                mujoco.mj_step(self.model, self.data, nstep)
        else:
            with self._hook.installed():
                mujoco.mj_step(self.model, self.data, nstep)
        self._check_state(t0, x0, xd0)

    def forward(self) -> None:
        """Recompute derived quantities (``mj_forward``) without advancing time."""
        if self._hook is None:
            with callback_free():
                mujoco.mj_forward(self.model, self.data)
        else:
            with self._hook.installed():
                mujoco.mj_forward(self.model, self.data)

    # -- measurements -----------------------------------------------------------------
    @property
    def time_s(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    @property
    def x_m(self) -> float:
        """Contraction [m], positive up."""
        return float(self._qpos[0])

    @property
    def xd_m_per_s(self) -> float:
        """Contraction velocity [m/s]."""
        return float(self._qvel[0])

    @property
    def commanded_pressure_pa(self) -> float:
        """The held pressure command after clamping [Pa]."""
        return float(self._ctrl[0])

    @property
    def pressure_pa(self) -> float:
        """The pressure acting on the muscle [Pa] (the chamber pressure with a valve lag)."""
        return float(self._act[0]) if self._has_lag else float(self._ctrl[0])

    @property
    def muscle_force_n(self) -> float:
        """Muscle force on the mass for the current state and pressure [N]."""
        if self._hook is not None:
            return self._hook.force_n()
        c = self.config
        return muscle_force(c.muscle, self.pressure_pa, self.x_m, self.xd_m_per_s, tension_only=c.tension_only)

    def at_end_stop(self, margin_m: float = 5.0e-4) -> bool:
        """True if the mass is within ``margin_m`` of (or beyond) an end stop."""
        lo, hi = SLIDER_RANGE_M
        x = self._qpos[0]
        return bool(x <= lo + margin_m or x >= hi - margin_m)

    def state(self) -> np.ndarray:
        """Full physics state ``[time, qpos, qvel, act, ctrl]`` as a copy (for analysis)."""
        return np.concatenate(([self.data.time], self._qpos, self._qvel, self._act, self._ctrl)).astype(float)
