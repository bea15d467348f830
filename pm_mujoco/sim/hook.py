"""The Python muscle-force hook, installed only while its own model steps.

MuJoCo's ``mjcb_control`` is process-global: one callback fires for every model stepped in
the process. :meth:`MuscleForceHook.installed` therefore installs the hook for the block (one
hold, one step, one ``mj_forward``) and puts back whatever was installed before, so models
stepped or compiled between hook steps never see it.

The hook path steps in one thread at a time. While a hook plant steps, its callback is the
process's, so nothing else may step or compile a MuJoCo model in another thread meanwhile (a
model cannot be compiled under a Python callback, ``mujoco.batch.Batch`` refuses to run under
one, and any other data stepped would reach this hook). Both are refused with
:class:`HookThreadError` instead of left to fail obscurely: a second thread entering
:meth:`MuscleForceHook.installed`, and callback-free work (:func:`callback_free`: native steps,
compiles, batches) while a hook plant steps. The check is made on entry: work already running
when another thread's hook plant starts stepping reaches the hook, which refuses it with the
same error (a compile fails with MuJoCo's "Python exception raised"). For threads, use the
native force path (``backend="native"``), which installs no callback.

At every integrator stage (RK4 calls it four times a step) the callback evaluates
:func:`pm_mujoco.core.force_law.muscle_force` from the stage's ``qpos``/``qvel`` and the applied
pressure and writes it to ``qfrc_applied`` of the slider.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

import mujoco

from pm_mujoco.core.force_law import INFLATING, damping_mode, muscle_force
from pm_mujoco.core.params import PlantConfig

__all__ = ["HookThreadError", "MuscleForceHook", "callback_free"]

_USE_NATIVE = "the hook path steps in one thread at a time: use backend='native' for threads"


class HookThreadError(RuntimeError):
    """MuJoCo work in a second thread while a hook plant steps (the hook path is single-threaded)."""


#: Taken (never waited for) by the thread whose hook is installed.
_CLAIM = threading.Lock()
#: ``threading.get_ident()`` of that thread, or None.
_owner: int | None = None


def _refuse(what: str) -> HookThreadError:
    return HookThreadError(f"{what} while a hook plant steps in thread {_owner}; {_USE_NATIVE}")


class _CallbackFree:
    """The context manager of :func:`callback_free` (cheap: one check on entry, no lock)."""

    __slots__ = ()

    def __enter__(self) -> None:
        if _owner is not None:
            raise _refuse("MuJoCo work that needs no control callback (a native step, a compile, a batch)")

    def __exit__(self, *exc) -> None:
        return None


_CALLBACK_FREE = _CallbackFree()


def callback_free() -> _CallbackFree:
    """Context manager for work that must run with no hook installed (native steps, compiles, batches).

    Raises
    ------
    HookThreadError
        On entry, while a hook plant is stepping (in another thread: in this one no such
        work runs inside a hook step).
    """
    return _CALLBACK_FREE


class MuscleForceHook:
    """Computes the muscle force for one (model, data) pair at every integrator stage.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        Built by :func:`pm_mujoco.sim.model.build_model` with ``backend="hook"``.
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
        """The muscle force for the data's current state and pressure [N]; changes nothing.

        With a valve lag and separate deflation damping, the damping mode is the one the
        next integrator stage will use (the sign of command minus chamber pressure).
        """
        return self._force(self._mode_now())

    def _mode_now(self) -> int:
        if self._symmetric:
            return INFLATING
        if self._has_lag:
            return damping_mode(self.commanded_pa - self._act[0], self.mode)
        return self.mode

    def _force(self, mode: int) -> float:
        p = self._act[0] if self._has_lag else self.commanded_pa
        return muscle_force(self._params, p, self._qpos[0], self._qvel[0], mode, self._tension_only)

    def __call__(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if d is not self.data:
            raise HookThreadError(
                f"MuscleForceHook called for a model/data it does not own (stepped while a hook plant steps); "
                f"{_USE_NATIVE}"
            )
        mode = self._mode_now()
        if self._has_lag and not self._symmetric:
            self.mode = mode  # each integrator stage follows the chamber pressure
        f = self._force(mode)
        self._qfrc[0] = f
        self.last_force_n = f

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        """Install this hook as MuJoCo's control callback for the block, then put back the previous one.

        Raises
        ------
        HookThreadError
            If a hook plant is stepping in another thread (nesting in one thread is allowed).
        """
        global _owner
        me = threading.get_ident()
        outer = _owner != me
        if outer:
            if not _CLAIM.acquire(blocking=False):
                raise _refuse("a hook plant cannot step")
            _owner = me
        try:
            previous = mujoco.get_mjcb_control()
            mujoco.set_mjcb_control(self)
            try:
                yield
            finally:
                mujoco.set_mjcb_control(previous)
        finally:
            if outer:
                _owner = None
                _CLAIM.release()
