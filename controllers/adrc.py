"""pyadrc's discrete linear ADRC as a pneumatic-muscle controller: a baseline no one here wrote.

The control law is ``pyadrc.StateSpace`` (second order, sampled at the control rate, the
position its only measurement), used as its author ships it. This module only adapts it to
the loop protocol of :class:`controllers.Controller`:

* **Plant model of ADRC.** ``xdd = f + b0*P``: ``b0`` [(m/s^2)/Pa] is the assumed input
  gain, ``f`` [m/s^2] the "total disturbance" (gravity, stiffness, damping, friction, the
  error in ``b0``), which the extended state observer (ESO) estimates as its third state.
  The controller places the closed-loop poles at ``-w_cl`` (double) [rad/s] and the observer
  poles at ``-k_eso*w_cl``, both mapped to the discrete domain by pyadrc (Herbst's
  discretisation). It sees ``x`` and ``xr`` only: no velocity, no reference derivative, no
  muscle model.
* **What the ESO is told the input was.** At each sample pyadrc updates the ESO with the
  *previous* input ``u[k-1]``; the loop passes the pressure the plant applied during the
  previous sample (``notify_applied``), so a supply clamp cannot wind the observer up.
* **Limits.** pyadrc is built without its own magnitude and rate limiters; the command is
  clamped to ``pressure_limits_pa`` by the shared :func:`controllers.base.clamp_command`, so
  saturated samples count in ``flags["saturated"]`` as for every controller.
* **Start.** At the first sample the ESO starts at rest at the measured position with the
  total disturbance that ``p_init_pa`` balances, ``(x, 0, -b0*p_init_pa)``, and is told that
  ``p_init_pa`` acted: a bumpless start from ``p_init_pa`` (default: the model's holding
  pressure at ``x = 0``, 154.9 kPa for set C, the PID's offset).

One law function, one lane or N
-------------------------------
pyadrc keeps the observer inside its object. :func:`adrc_law` makes it a pure function of
``(params, state)``: it writes the state into a scratch ``StateSpace`` (one per thread and
parameter set), calls it once and reads the state back. The state holds everything the
object's output depends on: the three ESO states and pyadrc's previous output ``ukm1``
(its rate limiter computes ``ukm1 + (u - ukm1)``, which rounds). On numpy arrays
(:class:`controllers.vectorized.ControllerLanes`) the same scalar step runs lane by lane in Python, so each lane
equals the one-lane run bit for bit, at the cost of Python speed (about 20 us per lane and
sample).
"""

from __future__ import annotations

import math
import threading
from typing import NamedTuple

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import MuscleParams, check_finite, check_range, muscle_set

from .base import DEFAULT_PRESSURE_LIMITS_PA, Controller

__all__ = ["ADRC", "ADRC_GAINS", "ADRCParams", "ADRCState", "adrc_law", "pyadrc_available"]

#: Bandwidths and input gain for 100 Hz: w_cl [rad/s], k_eso [1], b0 [(m/s^2)/Pa]; exactly what
#: ``pm-mujoco tune --controller adrc`` writes to gains.json on model C (the design of
#: :mod:`pm_mujoco.design.gain_design`: ``b0`` set C's input gain at 22.5 mm, the sweep's choice of
#: ``w_cl`` and ``k_eso``; worst radius 0.9241, limit 0.95).
ADRC_GAINS: dict[str, float] = {"w_cl": 70.0, "k_eso": 5.0, "b0": 0.0024160735826296745}


def pyadrc_available() -> bool:
    """True if the ``pyadrc`` package can be imported."""
    try:
        import pyadrc  # noqa: F401
    except ImportError:
        return False
    return True


class ADRCParams(NamedTuple):
    """The fixed parameters of :func:`adrc_law`."""

    w_cl: float  #: closed-loop bandwidth [rad/s]
    k_eso: float  #: observer bandwidth as a multiple of w_cl [1]
    b0: float  #: assumed input gain [(m/s^2)/Pa]
    dt_s: float  #: sampling period [s]
    p_init_pa: float  #: pressure the ESO starts balanced at [Pa]


class ADRCState(NamedTuple):
    """The memory of :func:`adrc_law` between samples."""

    started: bool
    z1: float  #: ESO position estimate [m]
    z2: float  #: ESO velocity estimate [m/s]
    z3: float  #: ESO total-disturbance estimate [m/s^2]
    ukm1: float  #: pyadrc's previous output [Pa] (its limiter's memory)


_SCRATCH = threading.local()


def _scratch(g: ADRCParams):
    """The thread's scratch ``pyadrc.StateSpace`` for ``g`` (built once per thread and gain set)."""
    engines = getattr(_SCRATCH, "engines", None)
    if engines is None:
        engines = _SCRATCH.engines = {}
    engine = engines.get(g)
    if engine is None:
        import pyadrc

        engine = engines[g] = pyadrc.StateSpace(2, g.dt_s, g.b0, g.w_cl, g.k_eso)
    return engine


def _step(engine, g: ADRCParams, started, z1, z2, z3, ukm1, x, xr, p_applied):
    """One sample of pyadrc on floats: (unclamped u [Pa], z1, z2, z3, ukm1)."""
    if started:
        u_prev = p_applied
        engine.reset((z1, z2, z3))
        engine.ukm1 = ukm1
    else:
        u_prev = g.p_init_pa
        engine.reset((x, 0.0, -g.b0 * g.p_init_pa))
        engine.ukm1 = g.p_init_pa
    u = engine(x, u_prev, xr)
    xhat = engine.xhat
    return u, float(xhat[0, 0]), float(xhat[1, 0]), float(xhat[2, 0]), float(engine.ukm1)


def _lane(value, i: int):
    """Lane ``i`` of an array, or a scalar common to every lane."""
    return value[i] if hasattr(value, "shape") and value.shape else value


def adrc_law(g: ADRCParams, s: ADRCState, x, xd, xr, xrd, xrdd, p_applied):
    """pyadrc's second-order discrete ADRC for one sample; one lane (floats) or N (arrays).

    Uses only ``x`` and ``xr`` (``xd``, ``xrd``, ``xrdd`` are ignored: position only). On
    arrays (the state's fields are arrays in :class:`controllers.vectorized.ControllerLanes`) the
    scalar step runs lane by lane.

    Returns
    -------
    pressure : float or ndarray
        The unclamped command [Pa].
    state : ADRCState
    events : ()
    """
    engine = _scratch(g)
    if not hasattr(s.z1, "shape"):
        u, z1, z2, z3, ukm1 = _step(engine, g, bool(s.started), s.z1, s.z2, s.z3, s.ukm1, x, xr, p_applied)
        return u, ADRCState(True, z1, z2, z3, ukm1), ()
    out = [s.z1 * 0.0 for _ in range(5)]  # float arrays of the lanes' shape, every entry written below
    for i in range(s.z1.shape[0]):
        values = _step(
            engine,
            g,
            bool(s.started[i]),
            float(s.z1[i]),
            float(s.z2[i]),
            float(s.z3[i]),
            float(s.ukm1[i]),
            float(_lane(x, i)),
            float(_lane(xr, i)),
            float(_lane(p_applied, i)),
        )
        for column, value in zip(out, values, strict=True):
            column[i] = value
    return out[0], ADRCState(s.started | True, *out[1:]), ()


class ADRC(Controller):
    """pyadrc's discrete second-order linear ADRC (``pyadrc.StateSpace``), position only.

    See the module docstring for how it is adapted to the loop.

    Parameters
    ----------
    w_cl : float
        Closed-loop bandwidth [rad/s], in (0, 1e4]: both closed-loop poles at ``-w_cl``.
    k_eso : float
        Observer bandwidth relative to ``w_cl`` [1], in (0, 100].
    b0 : float
        Assumed input gain [(m/s^2)/Pa], in (0, 1]; the plant's is
        ``(F1 - K1*x - B1*xd)/M``, 8.7e-4 at ``x = 0`` and 2.9e-3 at 30 mm for set C.
    dt_s : float
        Control period [s], in (0, 1]; pyadrc's sampling time.
    p_init_pa : float, optional
        Pressure the observer starts balanced at [Pa]; default the model's holding pressure
        at ``x = 0``.
    pressure_limits_pa : (float, float)
        (min, max) commanded pressure [Pa]; default (0, 6e5).
    model : MuscleParams, optional
        Only sets the default ``p_init_pa`` (default set C).
    name : str
        Label; default ``"ADRC"``.

    Raises
    ------
    ValueError
        A parameter outside its range (the message names it), or pyadrc not installed.
    """

    law = staticmethod(adrc_law)
    EVENTS = ()

    def __init__(
        self,
        *,
        w_cl: float,
        k_eso: float,
        b0: float,
        dt_s: float = 0.01,
        p_init_pa: float | None = None,
        pressure_limits_pa: tuple[float, float] = DEFAULT_PRESSURE_LIMITS_PA,
        model: MuscleParams | None = None,
        name: str = "ADRC",
    ) -> None:
        super().__init__(dt_s=dt_s, pressure_limits_pa=pressure_limits_pa, name=name)
        if not pyadrc_available():
            raise ParameterError("kind", "the adrc controller needs pyadrc (python3 -m pip install pyadrc)")
        w_cl = check_range("w_cl", w_cl, 0.0, 1.0e4, low_open=True, unit="rad/s")
        k_eso = check_range("k_eso", k_eso, 0.0, 100.0, low_open=True)
        b0 = check_range("b0", b0, 0.0, 1.0, low_open=True, unit="(m/s^2)/Pa")
        if model is None:
            model = muscle_set("C")
        if not isinstance(model, MuscleParams):
            raise ParameterError("model", f"must be a MuscleParams, got {type(model).__name__}")
        if p_init_pa is None:
            p_init_pa = model.holding_pressure_pa(0.0)
        p_init = check_finite("p_init_pa", p_init_pa)
        self._model = model
        self._params = ADRCParams(w_cl=w_cl, k_eso=k_eso, b0=b0, dt_s=self.dt_s, p_init_pa=p_init)
        self.reset()

    def initial_state(self) -> ADRCState:
        """Not started; the observer is set at the first sample (see the module docstring)."""
        return ADRCState(False, 0.0, 0.0, 0.0, 0.0)

    @property
    def model(self) -> MuscleParams:
        """The model that set the default ``p_init_pa``."""
        return self._model

    @property
    def eso_states(self) -> tuple[float, float, float]:
        """The observer's (position [m], velocity [m/s], total disturbance [m/s^2]) after the latest sample."""
        s = self._state
        return (s.z1, s.z2, s.z3) if s.started else (math.nan, math.nan, math.nan)

    def __repr__(self) -> str:
        g = self._params
        return f"ADRC(name={self.name!r}, dt_s={g.dt_s!r}, w_cl={g.w_cl!r}, k_eso={g.k_eso!r}, b0={g.b0!r})"
