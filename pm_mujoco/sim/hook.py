"""The Python muscle-force hook, scoped so that no other model ever sees it.

MuJoCo's ``mjcb_control`` is process-global: one callback fires for every model stepped in
the process. A model cannot be compiled while a Python callback is installed ("Python
exception raised"), ``mujoco.batch.Batch`` refuses to run under one, and inside threaded
``mujoco.rollout`` every call takes the GIL. So:

* While at least one hook run is stepping (:meth:`MuscleForceHook.installed`), a single
  *dispatcher* is installed. It hands each call to the hook registered for that ``MjData``
  and returns at once for any other data, so two hook plants can step in two threads.
* Compiles, batches, native rollouts and native steps need no callback installed. They run
  inside :func:`callback_free`, hook steps inside :func:`hook_window`. The two kinds of work
  never overlap (a native ``mj_step`` that began under the dispatcher would fail once it is
  uninstalled: "py_mjcb_control is null"), but work of one kind never waits for more work of
  the same kind: two threads of native closed loops run side by side, and they take turns
  with hook steps only while a hook plant is running. Only hook runs pay for the hook.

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

__all__ = ["MuscleForceHook", "callback_free", "hook_window"]

_HOOK, _FREE = 0, 1


class _TwoSidedRoom:
    """Either hook work or callback-free work inside, never both; each kind runs concurrently.

    When the other kind is waiting, new entrants of the kind inside wait for their turn, so
    neither kind starves the other. Re-entry by a thread already inside never blocks (while a
    kind is inside, the turn is its own).
    """

    def __init__(self) -> None:
        self._cond = threading.Condition(threading.Lock())
        self._inside = [0, 0]
        self._waiting = [0, 0]
        self._turn = _FREE
        self._previous = None

    def enter(self, side: int) -> None:
        other = 1 - side
        with self._cond:
            if self._inside[other] > 0 or (self._waiting[other] > 0 and self._turn == other):
                self._waiting[side] += 1
                while self._inside[other] > 0 or (self._waiting[other] > 0 and self._turn == other):
                    self._cond.wait()
                self._waiting[side] -= 1
            self._inside[side] += 1
            if self._inside[side] == 1:
                self._turn = side
                if side == _HOOK:
                    self._previous = mujoco.get_mjcb_control()
                    mujoco.set_mjcb_control(_dispatch)

    def leave(self, side: int) -> None:
        with self._cond:
            self._inside[side] -= 1
            if self._inside[side] == 0:
                if side == _HOOK:
                    mujoco.set_mjcb_control(self._previous)
                    self._previous = None
                if self._waiting[1 - side] > 0:
                    self._turn = 1 - side
                    self._cond.notify_all()


class _Side:
    """A context manager that enters one side of the room (cheap: no generator)."""

    __slots__ = ("_room", "_side")

    def __init__(self, room: _TwoSidedRoom, side: int) -> None:
        self._room, self._side = room, side

    def __enter__(self) -> None:
        self._room.enter(self._side)

    def __exit__(self, *exc) -> None:
        self._room.leave(self._side)


_ROOM = _TwoSidedRoom()
#: The hook registered for each MjData being stepped, by ``id(data)``.
_HOOKS: dict[int, MuscleForceHook] = {}


def _dispatch(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    hook = _HOOKS.get(id(d))
    if hook is not None:
        hook(m, d)
    else:
        previous = _ROOM._previous
        if previous is not None:  # a callback the user had installed keeps seeing the others
            previous(m, d)


_FREE_SIDE = _Side(_ROOM, _FREE)
_HOOK_SIDE = _Side(_ROOM, _HOOK)


def callback_free() -> _Side:
    """Context manager: no Python control callback is installed inside (compiles, batches).

    Waits while hook runs are stepping; does not wait for other callback-free work.
    """
    return _FREE_SIDE


def hook_window() -> _Side:
    """Context manager: the dispatcher is installed inside; waits while callback-free work runs."""
    return _HOOK_SIDE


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
            raise RuntimeError("MuscleForceHook called for a model/data it does not own")
        mode = self._mode_now()
        if self._has_lag and not self._symmetric:
            self.mode = mode  # each integrator stage follows the chamber pressure
        f = self._force(mode)
        self._qfrc[0] = f
        self.last_force_n = f

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        """Route this hook's data to it for the block (inside :func:`hook_window`)."""
        with hook_window():
            _HOOKS[id(self.data)] = self
            try:
                yield
            finally:
                del _HOOKS[id(self.data)]
