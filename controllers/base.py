"""The controller interface shared by every pneumatic-muscle (PM) controller.

A controller maps (time, measured state, reference) to a commanded gauge pressure [Pa]
once per control period ``dt_s`` and keeps its own state. It knows nothing about MuJoCo.

Calling protocol of the closed loop, once per sample ``k``::

    p_cmd = ctrl.compute(t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2)
    p_applied = plant_clamp(p_cmd)        # the plant's own supply limits, valve, ...
    ctrl.notify_applied(p_applied)        # right after compute(), before the next one
    ... hold p_applied for dt_s ...

``compute()`` already clamps to the controller's ``pressure_limits_pa``. Controllers with an
observer use the value passed to :meth:`Controller.notify_applied` (not their own command)
as the pressure that acted on the plant during the sample; without the call they assume
their own clamped command was applied.

Each law is written once
------------------------
A controller's law is a plain function (its class attribute :attr:`Controller.law`)::

    law(params, state, x, xd, xr, xrd, xrdd, p_applied) -> (pressure, new_state, events)

``params`` is a named tuple of the gains and the model (fixed at construction), ``state``
the named tuple of the controller's memory, ``p_applied`` the pressure applied during the
previous sample [Pa] (NaN before the first), ``pressure`` the *unclamped* command [Pa] and
``events`` a tuple of bools, one per name of :attr:`Controller.EVENTS`. The function uses
only arithmetic and :func:`pm_mujoco.core.arrays.where`, so it runs unchanged on Python floats
(this class, one lane) and on numpy arrays (:class:`controllers.vectorized.ControllerLanes`,
``N`` lanes, bit-identical lane by lane). The command is then clamped by
:func:`clamp_command`, also shared by both.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, NamedTuple

from pm_mujoco.core.arrays import where
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import check_finite, check_range

__all__ = [
    "DEFAULT_PRESSURE_LIMITS_PA",
    "INPUT_NAMES",
    "Controller",
    "clamp_command",
    "has_law",
    "raise_non_finite",
]

#: Default supply limits on the commanded gauge pressure [Pa]: a 6 bar valve.
DEFAULT_PRESSURE_LIMITS_PA = (0.0, 6.0e5)

#: Names (with units) of the arguments of :meth:`Controller.compute`, in order.
INPUT_NAMES = ("t_s", "x_m", "xd_m_per_s", "xr_m", "xrd_m_per_s", "xrdd_m_per_s2")

_isfinite = math.isfinite


def raise_non_finite(*values: float) -> None:
    """Raise ``ValueError`` naming the first non-finite argument of ``compute()``.

    Parameters
    ----------
    *values : float
        The six inputs of :meth:`Controller.compute`, in the order of :data:`INPUT_NAMES`.
    """
    for name, value in zip(INPUT_NAMES, values, strict=True):
        check_finite(name, value)
    raise ParameterError("inputs", "must be finite")  # pragma: no cover - unreachable


def clamp_command(pressure_pa, p_min_pa: float, p_max_pa: float):
    """Clamp an unclamped command to ``[p_min_pa, p_max_pa]``; one lane or N.

    Returns
    -------
    pressure_pa : float or numpy.ndarray
        The clamped command [Pa].
    saturated : bool or numpy.ndarray of bool
        Where the command was outside the limits.
    """
    high = pressure_pa > p_max_pa
    low = pressure_pa < p_min_pa
    return where(high, p_max_pa, where(low, p_min_pa, pressure_pa)), high | low


def _check_limits(limits: tuple[float, float]) -> tuple[float, float]:
    try:
        low, high = limits
    except (TypeError, ValueError):
        raise ParameterError("pressure_limits_pa", f"must be a (min, max) pair in Pa, got {limits!r}") from None
    low = check_range("pressure_limits_pa[0]", low, 0.0, 1.0e7, unit="Pa")
    high = check_range("pressure_limits_pa[1]", high, 0.0, 1.0e7, unit="Pa")
    if not high > low:
        raise ParameterError("pressure_limits_pa", f"max must be > min, got ({low!r}, {high!r}) Pa")
    return low, high


class _NoState(NamedTuple):
    """The memory of a controller without any."""


class Controller:
    """Abstract PM controller: a sampled map from state and reference to pressure.

    Subclasses set :attr:`law`, :attr:`EVENTS` and ``self._params`` and implement
    :meth:`initial_state`; the protocol below is common to all.

    Parameters
    ----------
    dt_s : float
        Control period [s], in (0, 1]. ``compute()`` must be called once per period;
        controllers with internal dynamics use ``dt_s``, not differences of ``t_s``.
    pressure_limits_pa : (float, float)
        (min, max) commanded gauge pressure [Pa]; default (0, 6e5). ``compute()``'s output
        is clamped to it.
    name : str
        Label used in reports.

    Attributes
    ----------
    name : str
        Label used in reports.
    flags : dict of str to int
        Per-sample event counters since the last :meth:`reset`. Every controller has
        ``"saturated"`` (samples whose unclamped command was outside
        ``pressure_limits_pa``), then one per name of :attr:`EVENTS`.
    """

    #: Names of the law's events (beside ``"saturated"``), in the order the law returns them.
    EVENTS: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self,
        *,
        dt_s: float = 0.01,
        pressure_limits_pa: tuple[float, float] = DEFAULT_PRESSURE_LIMITS_PA,
        name: str = "controller",
    ) -> None:
        if type(self) is Controller:
            raise TypeError("Controller is abstract: use NDOBC, PID, ConstantPressure or a subclass with a law")
        self._dt_s = check_range("dt_s", dt_s, 0.0, 1.0, low_open=True, unit="s")
        self._p_min, self._p_max = _check_limits(pressure_limits_pa)
        if not isinstance(name, str):
            raise ParameterError("name", f"must be a str, got {name!r}")
        self.name = name
        self.flags: dict[str, int] = {"saturated": 0, **{key: 0 for key in self.EVENTS}}
        self._params: tuple = ()
        self._state: tuple = _NoState()
        self._last_command_pa = math.nan
        self._applied_pa = math.nan

    # -- the law (set by subclasses) ---------------------------------------------------
    @staticmethod
    def law(params, state, x, xd, xr, xrd, xrdd, p_applied):
        """The control law: ``(pressure [Pa] unclamped, new state, events)``; see the module docstring.

        A subclass that overrides :meth:`compute` instead (and clamps with :meth:`_finish`)
        runs on one lane only.
        """
        raise NotImplementedError("this controller has no law function: it overrides compute() (one lane only)")

    def initial_state(self) -> tuple:
        """The law's memory after :meth:`reset` (a named tuple of floats and bools)."""
        return _NoState()

    def settle_memory(self, memory: dict) -> dict:
        """``memory`` (a :meth:`get_state` dict, floats or lane arrays) as it is long after the start.

        The period map of :mod:`pm_mujoco.design.stability` linearises the loop in steady state; memory
        that only describes the start (a soft start's clock) is set to its final value here.
        The default returns ``memory`` unchanged.
        """
        return memory

    def linearisation(self, plants) -> tuple[Controller, dict[str, tuple[float, ...]]]:
        """The controller a period map linearises on ``plants``, and the memory it holds there.

        Memory that adapts a parameter (the rig estimator's stiffness slope) is neutral at every
        fixed point of the loop: held still, it stays where it is, an eigenvalue of exactly 1.
        The period maps of :mod:`pm_mujoco.design` linearise a copy that does not adapt and hold
        those entries as parameters of the map, one value per plant (what the adaptation settles
        to on that plant), not as states.

        Parameters
        ----------
        plants : sequence of MuscleParams
            The simulated muscle of each lane.

        Returns
        -------
        controller : Controller
            The controller to linearise (the default: this one).
        pinned : dict of str to tuple of float
            Memory entries held fixed, one value per plant (the default: none).
        """
        return self, {}

    @staticmethod
    def estimate_of(params, state):
        """The disturbance estimate [N] held in ``state``; NaN for controllers without one."""
        return math.nan

    @property
    def params(self) -> tuple:
        """The law's fixed parameters (a named tuple: gains, model, period, limits)."""
        return self._params

    # -- read-only configuration --------------------------------------------------------
    @property
    def dt_s(self) -> float:
        """Control period [s]."""
        return self._dt_s

    @property
    def pressure_limits_pa(self) -> tuple[float, float]:
        """(min, max) commanded gauge pressure [Pa]."""
        return (self._p_min, self._p_max)

    @property
    def last_command_pa(self) -> float:
        """The last clamped output of :meth:`compute` [Pa]; ``nan`` before the first."""
        return self._last_command_pa

    @property
    def last_applied_pa(self) -> float:
        """The pressure assumed applied during the latest sample [Pa].

        The value given to :meth:`notify_applied` after the latest ``compute()``, else that
        ``compute()``'s own output; ``nan`` before the first sample.
        """
        return self._applied_pa

    @property
    def disturbance_estimate_n(self) -> float:
        """Estimate of the lumped disturbance force [N]; ``nan`` if the controller has none."""
        return self.estimate_of(self._params, self._state)

    # -- internal state, for analysis (linearisation) and checkpoints ----------------------
    def get_state(self) -> dict[str, Any]:
        """A copy of the controller's memory between samples (plain floats and bools).

        The law's state fields, then ``applied_pa`` and ``last_command_pa``. Together with
        the plant's state it fully determines the next sample; used by
        :mod:`pm_mujoco.design.stability` to linearise the sampled-data loop.
        """
        return {
            **self._state._asdict(),
            "applied_pa": self._applied_pa,
            "last_command_pa": self._last_command_pa,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore memory returned by :meth:`get_state` (keys must match exactly)."""
        expected = set(self.get_state())
        if set(state) != expected:
            raise ParameterError("state", f"expected keys {sorted(expected)}, got {sorted(state)}")
        self._state = type(self._state)(**{k: state[k] for k in self._state._fields})
        self._applied_pa = state["applied_pa"]
        self._last_command_pa = state["last_command_pa"]

    # -- protocol ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Clear all internal state and zero the counters in :attr:`flags`."""
        for key in self.flags:
            self.flags[key] = 0
        self._state = self.initial_state()
        self._last_command_pa = math.nan
        self._applied_pa = math.nan

    def compute(
        self,
        t_s: float,
        x_m: float,
        xd_m_per_s: float,
        xr_m: float,
        xrd_m_per_s: float,
        xrdd_m_per_s2: float,
    ) -> float:
        """Commanded gauge pressure for one sample [Pa].

        Parameters
        ----------
        t_s : float
            Time of the sample [s]; only checked (the law steps by ``dt_s``).
        x_m, xd_m_per_s : float
            Measured contraction [m] (positive up) and its velocity [m/s].
        xr_m, xrd_m_per_s, xrdd_m_per_s2 : float
            Reference contraction [m], velocity [m/s] and acceleration [m/s^2].

        Returns
        -------
        float
            Pressure [Pa], finite and inside :attr:`pressure_limits_pa`.

        Raises
        ------
        ValueError
            If an input is not finite (the message names it).
        ValueError
            Also if the law gives NaN (only through overflow of huge finite inputs); the
            message names the inputs.
        """
        x = float(x_m)
        xd = float(xd_m_per_s)
        xr = float(xr_m)
        xrd = float(xrd_m_per_s)
        xrdd = float(xrdd_m_per_s2)
        if not (
            _isfinite(x)
            and _isfinite(xd)
            and _isfinite(xr)
            and _isfinite(xrd)
            and _isfinite(xrdd)
            and _isfinite(float(t_s))
        ):
            raise_non_finite(t_s, x, xd, xr, xrd, xrdd)
        p, self._state, events = self.law(self._params, self._state, x, xd, xr, xrd, xrdd, self._applied_pa)
        flags = self.flags
        for key, hit in zip(self.EVENTS, events, strict=True):
            if hit:
                flags[key] += 1
        return self._finish(p)

    def _finish(self, pressure_pa: float) -> float:
        """Clamp an unclamped command, count saturation, record it; return it [Pa]."""
        p, saturated = clamp_command(pressure_pa, self._p_min, self._p_max)
        if saturated:
            self.flags["saturated"] += 1
        elif p != p:
            raise ParameterError(
                "inputs", f"{self.name}'s pressure law gave NaN (inputs too large for float arithmetic)"
            )
        self._last_command_pa = p
        self._applied_pa = p
        return p

    def notify_applied(self, pressure_pa: float) -> None:
        """Tell the controller which pressure the plant actually applied this sample [Pa].

        Call it right after :meth:`compute`, with the pressure after the plant's own
        clamp. Observers use it, at the next ``compute()``, instead of their own command.

        Raises
        ------
        ValueError
            If ``pressure_pa`` is not finite.
        """
        p = float(pressure_pa)
        if not _isfinite(p):
            check_finite("pressure_pa", p)
        self._applied_pa = p

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dt_s={self._dt_s!r})"


def has_law(controller: Controller) -> bool:
    """True if the controller's class defines a law function, so it runs on N lanes at once.

    A controller that only overrides :meth:`Controller.compute` runs one lane at a time
    (:class:`controllers.vectorized.SerialLanes`).
    """
    return type(controller).law is not Controller.law
