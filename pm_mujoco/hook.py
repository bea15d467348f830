"""The Python muscle-force hook, scoped so that no other model ever sees it.

MuJoCo's ``mjcb_control`` is process-global: one callback fires for every model stepped in
the process, a model cannot be compiled while one is installed, and inside threaded
``mujoco.rollout`` every call takes the GIL. :class:`MuscleForceHook` therefore installs its
callback only for the duration of :meth:`MuscleForceHook.installed` (one ``mj_step`` call of
its own model), under a process-wide lock, and restores whatever was installed before. The
callback checks that it is called for its own model and data and raises otherwise, so a
foreign model can never silently receive this muscle's force.

At every integrator stage (RK4 calls it four times a step) the callback evaluates
:func:`pm_mujoco.force_law.muscle_force` from the stage's ``qpos``/``qvel`` and the applied
pressure and writes it to ``qfrc_applied`` of the slider.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

import mujoco

from .force_law import INFLATING, damping_mode, muscle_gain_bias
from .params import PlantConfig

__all__ = ["MuscleForceHook", "hook_lock"]

#: Serialises every use of the global control callback in this process.
hook_lock = threading.RLock()


class MuscleForceHook:
    """Computes the muscle force for one (model, data) pair at every integrator stage.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        Built by :func:`pm_mujoco.model.build_model` with ``backend="hook"``.
    config : PlantConfig
        The plant's coefficients, pressure limits, valve lag and ``tension_only``.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, config: PlantConfig) -> None:
        self.model = model
        self.data = data
        self.config = config
        self._params = config.muscle
        self._qpos = data.qpos
        self._qvel = data.qvel
        self._qfrc = data.qfrc_applied
        self._act = data.act
        self._has_lag = model.na > 0
        self._pmin = config.pressure_min_pa
        self._pmax = config.pressure_max_pa
        self._symmetric = config.muscle.symmetric_damping
        self._tension_only = config.tension_only
        self.commanded_pa = config.pressure_min_pa
        self.mode = INFLATING
        self.last_force_n = 0.0

    def reset(self, commanded_pa: float) -> None:
        """Forget the damping mode (start inflating) and set the held command [Pa]."""
        self.mode = INFLATING
        self.commanded_pa = min(max(commanded_pa, self._pmin), self._pmax)

    def set_command(self, pressure_pa: float) -> float:
        """Hold a new commanded pressure; return it clamped to the supply limits [Pa].

        Without a valve lag the damping mode follows the sign of this pressure change.
        """
        p = min(max(pressure_pa, self._pmin), self._pmax)
        if not self._has_lag:
            self.mode = damping_mode(p - self.commanded_pa, self.mode)
        self.commanded_pa = p
        return p

    @property
    def pressure_pa(self) -> float:
        """The pressure acting on the muscle now [Pa] (the lagged chamber pressure if any)."""
        return float(self._act[0]) if self._has_lag else self.commanded_pa

    def force_n(self) -> float:
        """The muscle force for the data's current state and pressure [N]."""
        x = self._qpos[0]
        xd = self._qvel[0]
        if self._has_lag:
            p = self._act[0]
            if not self._symmetric:
                self.mode = damping_mode(self.commanded_pa - p, self.mode)
        else:
            p = self.commanded_pa
        gain, bias = muscle_gain_bias(self._params, x, xd, self.mode if not self._symmetric else INFLATING)
        f = gain * p + bias
        if self._tension_only and f < 0.0:
            f = 0.0
        return f

    def __call__(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if d is not self.data:
            raise RuntimeError("MuscleForceHook called for a model/data it does not own")
        f = self.force_n()
        self._qfrc[0] = f
        self.last_force_n = f

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        """Install this hook as ``mjcb_control`` for the block, then restore the previous one."""
        with hook_lock:
            previous = mujoco.get_mjcb_control()
            mujoco.set_mjcb_control(self)
            try:
                yield
            finally:
                mujoco.set_mjcb_control(previous)
