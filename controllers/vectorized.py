"""``N`` independent lanes of one controller on numpy arrays: the same law, the same parameters.

``ControllerLanes(controller, n)`` wraps a configured
controller. It runs the controller's own law function (:attr:`Controller.law`) on float64
arrays of shape ``(n,)``; numpy's element-wise arithmetic rounds exactly as Python's floats
do, so lane ``i`` gives bit for bit the pressures of the scalar controller fed lane ``i``'s
inputs. There is no second copy of any law.

Differences from the scalar protocol
------------------------------------
* ``compute(..., active=mask)`` advances only the lanes where ``mask`` is True: the others
  keep their state, counters and last command, and their inputs are not checked (the
  batched loop passes the trajectories that have not failed).
* :attr:`ControllerLanes.flags` holds one counter per lane (int64 arrays).
* A non-finite input raises ``ValueError`` naming the input and the first bad lane.

A controller without a law function (one that only overrides ``compute()``, e.g. a
plug-in) runs in :class:`SerialLanes` instead: ``n`` copies of it, one lane after the other,
with the same interface. :func:`controller_lanes` picks the right one.

:class:`MixedLanes` puts several controllers (of one control period) into one set of lanes,
one lane each: the lanes of each controller run as its own :func:`controller_lanes`, so a
batch of plants can run a comparison of controllers in one go (each lane equals its
controller's one-lane run).
"""

from __future__ import annotations

import copy
import math

import numpy as np

from pm_mujoco.core.errors import ParameterError

from .base import INPUT_NAMES, Controller, clamp_command, has_law

__all__ = ["ControllerLanes", "MixedLanes", "SerialLanes", "controller_lanes"]


def _check_n(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError("n", f"must be an integer >= 1 (number of trajectories), got {n!r}")
    return int(n)


class _Lanes:
    """What both lane views share: the scalar controller, ``n``, the per-lane counters and its configuration."""

    def __init__(self, controller: Controller, n: int) -> None:
        if not isinstance(controller, Controller):
            raise ParameterError("controller", f"must be a controllers.Controller, got {controller!r}")
        self.n = _check_n(n)
        self.controller = controller
        self.name = controller.name
        self.flags: dict[str, np.ndarray] = {key: np.zeros(self.n, dtype=np.int64) for key in controller.flags}
        #: Raise ``ValueError`` when the law gives NaN on a lane, or NaN is notified as applied (the
        #: protocol); the period map of
        #: :mod:`pm_mujoco.design.stability` turns it off and lets such a lane's linearisation fail alone.
        self.raise_on_nan = True

    dt_s = property(lambda self: self.controller.dt_s, doc="Control period [s].")
    pressure_limits_pa = property(
        lambda self: self.controller.pressure_limits_pa, doc="(min, max) commanded gauge pressure [Pa]."
    )

    @property
    def scalar_repr(self) -> str:
        """``repr()`` of the scalar controller (for run metadata)."""
        return repr(self.controller)

    def lane_name(self, i: int) -> str:
        """The name of lane ``i``'s controller (for run metadata)."""
        return self.name

    def lane_repr(self, i: int) -> str:
        """``repr()`` of lane ``i``'s controller (for run metadata)."""
        return self.scalar_repr


class ControllerLanes(_Lanes):
    """``n`` lanes of one configured controller; see the module docstring.

    Parameters
    ----------
    controller : Controller
        A configured controller; its parameters (not its state) are used.
    n : int
        Number of lanes (trajectories), >= 1.

    Attributes
    ----------
    n : int
        Number of lanes.
    controller : Controller
        The scalar controller whose law and parameters the lanes run.
    name : str
        Its label.
    flags : dict of str to numpy.ndarray
        Per-lane event counters (int64, shape ``(n,)``), the scalar controller's keys.
    """

    def __init__(self, controller: Controller, n: int) -> None:
        super().__init__(controller, n)
        self._law = controller.law
        self._params = controller.params
        self._events = controller.EVENTS
        self._p_min, self._p_max = controller.pressure_limits_pa
        self.reset()

    # -- configuration -------------------------------------------------------------------
    @property
    def last_command_pa(self) -> np.ndarray:
        """The last clamped output per lane [Pa] (``nan`` before the first); a copy."""
        return self._last_command_pa.copy()

    @property
    def last_applied_pa(self) -> np.ndarray:
        """The pressure assumed applied during the latest sample, per lane [Pa]; a copy."""
        return self._applied_pa.copy()

    @property
    def disturbance_estimate_n(self) -> np.ndarray:
        """Per-lane disturbance estimate [N]; ``nan`` for controllers without one."""
        return np.broadcast_to(self.controller.estimate_of(self._params, self._state), (self.n,)).astype(float)

    @property
    def state(self) -> tuple:
        """The law's memory, one array per field (the scalar controller's named tuple)."""
        return self._state

    def get_state(self) -> dict[str, np.ndarray]:
        """Every lane's memory, as :meth:`controllers.Controller.get_state` (one array per key)."""
        return {
            **{k: np.broadcast_to(v, (self.n,)).copy() for k, v in self._state._asdict().items()},
            "applied_pa": self._applied_pa.copy(),
            "last_command_pa": self._last_command_pa.copy(),
        }

    def set_state(self, state: dict) -> None:
        """Restore memory in the form of :meth:`get_state` (keys must match exactly)."""
        expected = set(self.get_state())
        if set(state) != expected:
            raise ParameterError("state", f"expected keys {sorted(expected)}, got {sorted(state)}")
        fields = self._state._fields
        self._state = type(self._state)(*(np.broadcast_to(state[k], (self.n,)).copy() for k in fields))
        self._applied_pa = np.broadcast_to(state["applied_pa"], (self.n,)).astype(float)
        self._last_command_pa = np.broadcast_to(state["last_command_pa"], (self.n,)).astype(float)

    def lane_flags(self, i: int) -> dict[str, int]:
        """The counters of lane ``i`` as the scalar controller's ``flags`` dict."""
        return {key: int(value[i]) for key, value in self.flags.items()}

    # -- protocol ------------------------------------------------------------------------
    def reset(self) -> None:
        """Clear every lane's state and zero the counters."""
        for value in self.flags.values():
            value[:] = 0
        initial = self.controller.initial_state()
        self._state = type(initial)(
            *(np.full(self.n, v, dtype=bool if isinstance(v, bool) else float) for v in initial)
        )
        self._last_command_pa = np.full(self.n, math.nan)
        self._applied_pa = np.full(self.n, math.nan)

    def compute(self, t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2, active=None) -> np.ndarray:
        """Commanded pressure per lane [Pa], clamped; see :meth:`controllers.Controller.compute`.

        Parameters
        ----------
        t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2 : float or array_like
            The scalar inputs, each a scalar or shape ``(n,)``.
        active : array_like of bool, optional
            Lanes to advance, shape ``(n,)``; default all.

        Returns
        -------
        numpy.ndarray
            Shape ``(n,)``: the new command on active lanes, the previous one elsewhere.
        """
        mask = self._mask(active)
        _t, x, xd, xr, xrd, xrdd = self._inputs((t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2), mask)
        with np.errstate(all="ignore"):  # inactive lanes may hold anything
            p, state, events = self._law(self._params, self._state, x, xd, xr, xrd, xrdd, self._applied_pa)
            p, saturated = clamp_command(np.broadcast_to(p, (self.n,)), self._p_min, self._p_max)
        bad = p != p
        if mask is not None:
            bad &= mask
        if bad.any() and self.raise_on_nan:
            i = int(np.flatnonzero(bad)[0])
            raise ParameterError(
                "inputs", f"{self.name}'s pressure law gave NaN at lane {i} (inputs too large for float arithmetic)"
            )
        self._state = type(state)(*(self._keep(new, old, mask) for new, old in zip(state, self._state, strict=True)))
        for key, hit in zip(self._events, events, strict=True):
            self._count(key, hit, mask)
        self._count("saturated", saturated, mask)
        out = self._keep(p, self._last_command_pa, mask)
        self._last_command_pa = out
        self._applied_pa = self._keep(out, self._applied_pa, mask)
        return out.copy()

    def notify_applied(self, pressure_pa, active=None) -> None:
        """The pressure each lane's plant applied this sample [Pa] (see the scalar method)."""
        mask = self._mask(active)
        p = self._lanes("pressure_pa", pressure_pa)
        if self.raise_on_nan:
            self._check_finite("pressure_pa", p, mask)
        self._applied_pa = p.copy() if mask is None else np.where(mask, p, self._applied_pa)

    # -- helpers ---------------------------------------------------------------------------
    def _mask(self, active) -> np.ndarray | None:
        if active is None:
            return None
        mask = np.asarray(active)
        if mask.dtype != bool or mask.shape != (self.n,):
            raise ParameterError("active", f"must be a bool array of shape ({self.n},), got {mask!r}")
        return None if mask.all() else mask

    def _lanes(self, name: str, value) -> np.ndarray:
        if type(value) is np.ndarray and value.shape == (self.n,) and value.dtype == np.float64:
            return value  # the hot path: the batched loop passes float64 lanes
        try:
            arr = np.asarray(value, dtype=float)
            return np.broadcast_to(arr, (self.n,))
        except (TypeError, ValueError):
            raise ParameterError(
                name, f"must be a real number or an array of shape ({self.n},), got {value!r}"
            ) from None

    def _check_finite(self, name: str, arr: np.ndarray, mask: np.ndarray | None) -> None:
        ok = np.isfinite(arr)
        if mask is not None:
            ok |= ~mask
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise ParameterError(name, f"must be finite, got {float(arr[i])!r} at lane {i}")

    def _inputs(self, values, mask) -> list:
        out: list = []
        for name, value in zip(INPUT_NAMES, values, strict=True):
            if isinstance(value, (float, int)) and not isinstance(value, bool):
                # a scalar common to every lane (e.g. the time): numpy broadcasts it as is
                v = float(value)
                if not math.isfinite(v):
                    raise ParameterError(name, f"must be finite, got {v!r}")
                out.append(v)
                continue
            arr = self._lanes(name, value)
            self._check_finite(name, arr, mask)
            out.append(arr)
        return out

    def _count(self, key: str, event, mask: np.ndarray | None) -> None:
        if mask is not None:
            event = event & mask
        self.flags[key] += event

    @staticmethod
    def _keep(new, old, mask: np.ndarray | None):
        """``new`` on active lanes, ``old`` elsewhere."""
        return new if mask is None else np.where(mask, new, old)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n={self.n}, {self.controller!r})"


class SerialLanes(_Lanes):
    """``n`` lanes of a controller without a law function: ``n`` copies, stepped one by one.

    The interface of :class:`ControllerLanes`; lane ``i`` is the scalar protocol of copy
    ``i``, so it equals a one-lane run to the bit. It is slower: Python steps every lane.

    Parameters
    ----------
    controller : Controller
        A configured controller; it is copied ``n`` times (its state is reset).
    n : int
        Number of lanes, >= 1.
    """

    def __init__(self, controller: Controller, n: int) -> None:
        super().__init__(controller, n)
        self.copies = [copy.deepcopy(controller) for _ in range(self.n)]
        self.reset()

    @property
    def last_command_pa(self) -> np.ndarray:
        """The last clamped output per lane [Pa]."""
        return np.array([c.last_command_pa for c in self.copies])

    @property
    def last_applied_pa(self) -> np.ndarray:
        """The pressure assumed applied during the latest sample, per lane [Pa]."""
        return np.array([c.last_applied_pa for c in self.copies])

    @property
    def disturbance_estimate_n(self) -> np.ndarray:
        """Per-lane disturbance estimate [N]; ``nan`` for controllers without one."""
        return np.array([c.disturbance_estimate_n for c in self.copies], dtype=float)

    def get_state(self) -> dict[str, np.ndarray]:
        """Every lane's memory (one array per key of the scalar ``get_state``)."""
        states = [c.get_state() for c in self.copies]
        return {k: np.array([s[k] for s in states]) for k in states[0]}

    def set_state(self, state: dict) -> None:
        """Restore memory in the form of :meth:`get_state`."""
        for i, c in enumerate(self.copies):
            c.set_state({k: np.broadcast_to(v, (self.n,))[i].item() for k, v in state.items()})

    def lane_flags(self, i: int) -> dict[str, int]:
        """The counters of lane ``i``."""
        return dict(self.copies[i].flags)

    def _sync_flags(self, i: int) -> None:
        for key, value in self.copies[i].flags.items():
            self.flags[key][i] = value

    def reset(self) -> None:
        """Reset every copy and zero the counters."""
        for c in self.copies:
            c.reset()
        for value in self.flags.values():
            value[:] = 0

    def compute(self, t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2, active=None) -> np.ndarray:
        """Commanded pressure per lane [Pa]; inactive lanes keep their last command."""
        mask = np.ones(self.n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        values = (t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2)
        inputs = [np.broadcast_to(np.asarray(v, dtype=float), (self.n,)) for v in values]
        out = self.last_command_pa
        for i in np.flatnonzero(mask):
            out[i] = self.copies[i].compute(*(float(v[i]) for v in inputs))
            self._sync_flags(i)
        return out

    def notify_applied(self, pressure_pa, active=None) -> None:
        """The pressure each lane's plant applied this sample [Pa]."""
        mask = np.ones(self.n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        p = np.broadcast_to(np.asarray(pressure_pa, dtype=float), (self.n,))
        for i in np.flatnonzero(mask):
            self.copies[i].notify_applied(float(p[i]))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n={self.n}, {self.controller!r})"


class MixedLanes(_Lanes):
    """One lane per controller, for controllers of one control period: the lanes of each distinct
    controller object are one :func:`controller_lanes` of it (its law on arrays, or its copies).

    The interface the batched loop uses (:func:`pm_mujoco.sim.batch.run_closed_loop_batch`):
    ``reset``, ``compute``, ``notify_applied``, the per-lane outputs and counters. Lane ``i``
    equals a one-lane run of ``controllers[i]`` bit for bit.

    Parameters
    ----------
    controllers : sequence of Controller
        Lane ``i`` runs ``controllers[i]`` (the same object on several lanes: one group of lanes
        of it). All must have the same ``dt_s``.
    """

    def __init__(self, controllers) -> None:
        controllers = list(controllers)
        if not controllers:
            raise ParameterError("controllers", "must hold at least one controller")
        super().__init__(controllers[0], len(controllers))
        for i, c in enumerate(controllers):
            if not isinstance(c, Controller):
                raise ParameterError(f"controllers[{i}]", f"must be a controllers.Controller, got {c!r}")
            if c.dt_s != controllers[0].dt_s:
                raise ParameterError(f"controllers[{i}]", f"has dt_s {c.dt_s:g} s, lane 0 {controllers[0].dt_s:g} s")
        groups: dict[int, list[int]] = {}
        for i, c in enumerate(controllers):
            groups.setdefault(id(c), []).append(i)
        self.controllers = controllers
        self.name = "mixed"
        self._parts = [(np.array(idx), controller_lanes(controllers[idx[0]], len(idx))) for idx in groups.values()]
        self._where = {int(i): (part, j) for idx, part in self._parts for j, i in enumerate(idx)}
        keys = sorted({key for c in controllers for key in c.flags})
        self.flags = {key: np.zeros(self.n, dtype=np.int64) for key in keys}

    @property
    def raise_on_nan(self) -> bool:
        return self._raise_on_nan

    @raise_on_nan.setter
    def raise_on_nan(self, value: bool) -> None:
        self._raise_on_nan = bool(value)
        for _, part in getattr(self, "_parts", ()):
            part.raise_on_nan = self._raise_on_nan

    def _gather(self, name: str) -> np.ndarray:
        out = np.empty(self.n)
        for idx, part in self._parts:
            out[idx] = getattr(part, name)
        return out

    last_command_pa = property(lambda self: self._gather("last_command_pa"), doc="Last clamped output per lane [Pa].")
    last_applied_pa = property(
        lambda self: self._gather("last_applied_pa"), doc="Pressure assumed applied in the last sample, per lane [Pa]."
    )
    disturbance_estimate_n = property(
        lambda self: self._gather("disturbance_estimate_n"),
        doc="Per-lane disturbance estimate [N]; ``nan`` for controllers without one.",
    )

    def lane_flags(self, i: int) -> dict[str, int]:
        """The counters of lane ``i``."""
        part, j = self._where[int(i)]
        return part.lane_flags(j)

    def lane_name(self, i: int) -> str:
        return self.controllers[i].name

    def lane_repr(self, i: int) -> str:
        return repr(self.controllers[i])

    def reset(self) -> None:
        """Reset every lane and zero the counters."""
        for _, part in self._parts:
            part.reset()
        for value in self.flags.values():
            value[:] = 0

    def compute(self, t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2, active=None) -> np.ndarray:
        """Commanded pressure per lane [Pa]; inactive lanes keep their last command."""
        values = (t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2)
        inputs = [np.broadcast_to(np.asarray(v, dtype=float), (self.n,)) for v in values]
        mask = None if active is None else np.asarray(active, dtype=bool)
        out = np.empty(self.n)
        for idx, part in self._parts:
            sub = None if mask is None else mask[idx]
            args = [float(inputs[0][idx[0]])] + [v[idx] for v in inputs[1:]]  # one time for all lanes
            out[idx] = part.compute(*args) if sub is None else part.compute(*args, active=sub)
            for key, counts in part.flags.items():
                self.flags[key][idx] = counts
        return out

    def notify_applied(self, pressure_pa, active=None) -> None:
        """The pressure each lane's plant applied this sample [Pa]."""
        p = np.broadcast_to(np.asarray(pressure_pa, dtype=float), (self.n,))
        mask = None if active is None else np.asarray(active, dtype=bool)
        for idx, part in self._parts:
            if mask is None:
                part.notify_applied(p[idx])
            else:
                part.notify_applied(p[idx], active=mask[idx])

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n={self.n}, {len(self._parts)} controllers)"


def controller_lanes(controller: Controller, n: int) -> ControllerLanes | SerialLanes:
    """``n`` lanes of ``controller``: :class:`ControllerLanes` if it has a law function, else :class:`SerialLanes`."""
    return ControllerLanes(controller, n) if has_law(controller) else SerialLanes(controller, n)
