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

The hot path works on plain Python floats and :mod:`math` only.
"""

from __future__ import annotations

import abc
import math

from pm_mujoco.params import check_finite, check_range

__all__ = ["DEFAULT_PRESSURE_LIMITS_PA", "INPUT_NAMES", "Controller", "raise_non_finite"]

#: Default supply limits on the commanded gauge pressure [Pa]: a 6 bar valve.
DEFAULT_PRESSURE_LIMITS_PA = (0.0, 6.0e5)

#: Names (with units) of the arguments of :meth:`Controller.compute`, in order.
INPUT_NAMES = ("t_s", "x_m", "xd_m_per_s", "xr_m", "xrd_m_per_s", "xrdd_m_per_s2")


def raise_non_finite(*values: float) -> None:
    """Raise ``ValueError`` naming the first non-finite argument of ``compute()``.

    Parameters
    ----------
    *values : float
        The six inputs of :meth:`Controller.compute`, in the order of :data:`INPUT_NAMES`.
    """
    for name, value in zip(INPUT_NAMES, values, strict=True):
        check_finite(name, value)
    raise ValueError("Parameter `inputs`: must be finite")  # pragma: no cover - unreachable


def _check_limits(limits: tuple[float, float]) -> tuple[float, float]:
    try:
        low, high = limits
    except (TypeError, ValueError):
        raise ValueError(
            f"Parameter `pressure_limits_pa`: must be a (min, max) pair in Pa, got {limits!r}"
        ) from None
    low = check_range("pressure_limits_pa[0]", low, 0.0, 1.0e7, unit="Pa")
    high = check_range("pressure_limits_pa[1]", high, 0.0, 1.0e7, unit="Pa")
    if not high > low:
        raise ValueError(f"Parameter `pressure_limits_pa`: max must be > min, got ({low!r}, {high!r}) Pa")
    return low, high


class Controller(abc.ABC):
    """Abstract PM controller: a sampled map from state and reference to pressure.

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
        ``pressure_limits_pa``); subclasses add their own.
    """

    def __init__(
        self,
        *,
        dt_s: float = 0.01,
        pressure_limits_pa: tuple[float, float] = DEFAULT_PRESSURE_LIMITS_PA,
        name: str = "controller",
    ) -> None:
        self._dt_s = check_range("dt_s", dt_s, 0.0, 1.0, low_open=True, unit="s")
        self._p_min, self._p_max = _check_limits(pressure_limits_pa)
        if not isinstance(name, str):
            raise ValueError(f"Parameter `name`: must be a str, got {name!r}")
        self.name = name
        self.flags: dict[str, int] = {"saturated": 0}
        self._last_command_pa = math.nan
        self._applied_pa = math.nan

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
        return math.nan

    # -- internal state, for analysis (linearisation) and checkpoints ----------------------
    #: Names of the attributes that carry the controller's memory from one sample to the next.
    _STATE_ATTRS: tuple[str, ...] = ("_last_command_pa", "_applied_pa")

    def get_state(self) -> dict[str, float]:
        """A copy of the controller's memory between samples (plain floats and bools).

        Together with the plant's state it fully determines the next sample; used by
        :mod:`pm_mujoco.stability` to linearise the sampled-data loop.
        """
        return {name: getattr(self, name) for name in self._STATE_ATTRS}

    def set_state(self, state: dict[str, float]) -> None:
        """Restore memory returned by :meth:`get_state` (keys must match exactly)."""
        if set(state) != set(self._STATE_ATTRS):
            raise ValueError(
                f"Parameter `state`: expected keys {sorted(self._STATE_ATTRS)}, got {sorted(state)}"
            )
        for name in self._STATE_ATTRS:
            setattr(self, name, state[name])

    # -- protocol ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Clear all internal state and zero the counters in :attr:`flags`.

        Subclasses extend it (and must call ``super().reset()``).
        """
        for key in self.flags:
            self.flags[key] = 0
        self._last_command_pa = math.nan
        self._applied_pa = math.nan

    @abc.abstractmethod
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
            Time of the sample [s].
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
        """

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
        if not math.isfinite(p):
            check_finite("pressure_pa", p)
        self._applied_pa = p

    # -- helpers for subclasses ---------------------------------------------------------
    def _finish(self, pressure_pa: float) -> float:
        """Clamp an unclamped command, count saturation, record it; return it [Pa]."""
        p = pressure_pa
        if p > self._p_max:
            self.flags["saturated"] += 1
            p = self._p_max
        elif p < self._p_min:
            self.flags["saturated"] += 1
            p = self._p_min
        elif p != p:  # NaN: only reachable through overflow of huge (finite) inputs
            raise FloatingPointError(
                f"{self.name}: the pressure law gave NaN (inputs too large for float arithmetic)"
            )
        self._last_command_pa = p
        self._applied_pa = p
        return p

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dt_s={self._dt_s!r})"
