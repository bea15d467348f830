"""The seed's nonlinear-disturbance-observer based controller (NDOBC, eq. 9-25).

Errors ``e = x - xr`` [m], ``ed = xd - xrd`` [m/s]; gains ``Kp`` [N/m], ``K`` [N*s/m];
``beta = K0 + Kp`` [N/m]. All coefficients are the *controller's* model (default set C)::

    H0 = M*xrdd + B0*xrd + K0*xr + (M*g - F0) - Kp*e        [N]
         (+ f_fric(xrd) with a friction model, see below)
    H1 = F1 - B1*xd - K1*x                                  [N/Pa]
    P  = (H0 - K*ed - w_hat) / H1                           [Pa]   (eq. 24)

Observer, general form (eq. 17), with ``x1 = e``, ``x2 = ed + e``, ``rho = c1*x1 + c2*x2``::

    w_hat = z + rho                                                         [N]
    a2    = ((B0 - beta - M)*x1 - (B0 - M)*x2 - H0 + H1*P_applied) / M
    zd    = -c1*ed - c2*(a2 + w_hat/M)

For the plant ``M*xdd + B(P)*xd + K(P)*x = F(P) - M*g + w`` (``w`` [N] positive up: model
error plus friction) it gives ``d(w_hat)/dt = (c2/M)*(w - w_hat)``. Substituting eq. 24 for
``P_applied`` yields the seed's eq. 25 (:func:`eq25_zdot`); that closed form is wrong once the
pressure saturates, so the controller always runs the general form with the applied pressure.

Friction in the model
---------------------
With ``friction`` (a :class:`pm_mujoco.core.friction.FrictionModel`; off by default, the seed's
law) the model's force along the reference includes the friction it takes,
``f_fric(xrd) = Fc*tanh(xrd/v_s) + c*xrd`` (:func:`pm_mujoco.core.friction.friction_force`), added
to ``H0``. ``H0`` enters both the law and the observer's ``a2``, so the observer estimates
``w + f_fric(xrd)``: only the part of the disturbance the model leaves out (for the plant's own
friction, the difference between its true friction and the model's).

Discrete time (forward Euler at the control period ``dt_s``)
-------------------------------------------------------------
At the first sample after :meth:`NDOBC.reset`, ``z`` is set to ``-rho`` so that
``w_hat = 0``. At every later sample ``k``, first::

    z_k = z_{k-1} + dt_s * zd_{k-1}

where ``zd_{k-1}`` uses the state, the reference, ``w_hat_{k-1}`` and the *applied* pressure of
sample ``k-1`` (the value given to ``notify_applied()`` after that ``compute()``, else the
controller's own clamped output); then ``w_hat_k = z_k + rho_k`` and ``P_k`` from eq. 24.
``w_hat_k`` therefore reflects the plant's response up to sample ``k``. For a constant
disturbance the estimation error obeys approximately
``w~_k = (1 - c2*dt_s/M) * w~_{k-1}``: stable only for ``c2*dt_s/M < 2`` and over-damped
(no sign alternation) for ``c2*dt_s/M < 1``.

Units of the observer gains: ``rho`` is a force [N]; ``x1 = e`` is in m, and the seed's
``x2 = ed + e`` is treated as a velocity [m/s] (its ``e`` term carries an implicit 1/s), so
``c1`` is in N/m and ``c2`` in N*s/m (= kg/s; the observer time constant is ``M/c2`` [s]).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pm_mujoco.core.arrays import where
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.friction import FrictionModel, friction_force
from pm_mujoco.core.params import MuscleParams, check_range, muscle_set

from .base import DEFAULT_PRESSURE_LIMITS_PA, Controller

__all__ = ["NDOBC", "NDOBCParams", "NDOBCState", "NoObserverState", "eq25_zdot", "h0_h1", "ndobc_law"]

#: Default lower bound on the law's denominator H1, as a fraction of the model's F1.
H1_MIN_FRACTION_OF_F1 = 0.25


class NDOBCParams(NamedTuple):
    """The fixed parameters of :func:`ndobc_law` (model coefficients in SI, gains, period)."""

    M: float  #: model mass [kg]
    B0: float  #: [N*s/m]
    B1: float  #: [N*s/(m*Pa)]
    K0: float  #: [N/m]
    K1: float  #: [N/(m*Pa)]
    F1: float  #: [N/Pa]
    mg_minus_f0: float  #: M*g - F0 [N]
    Kp: float  #: position gain [N/m]
    K: float  #: velocity gain [N*s/m]
    c1: float  #: observer gain [N/m]
    c2: float  #: observer gain [N*s/m]
    beta: float  #: K0 + Kp [N/m]
    h1_min: float  #: lower bound on the denominator H1 [N/Pa]
    dt_s: float  #: control period [s]
    use_observer: bool
    h1_at_reference: bool = False  #: H1 from the reference (xr, xrd) instead of the measured state
    friction: FrictionModel | None = None  #: the model's friction along the reference (None: none)


class NDOBCState(NamedTuple):
    """The memory of :func:`ndobc_law` between samples."""

    started: bool  #: a sample has been computed since the reset
    z: float  #: observer state [N] (NaN before the first sample)
    w_hat: float  #: disturbance estimate [N]
    zd_base: float  #: dz/dt of the last sample without its pressure term [N/s]
    zd_gain: float  #: dz/dt's factor on the applied pressure [N/(s*Pa)]


class NoObserverState(NamedTuple):
    """The memory of :func:`ndobc_law` without observer: only whether it has started."""

    started: bool


_STARTED_WITHOUT_OBSERVER = NoObserverState(True)


def h0_h1(g: NDOBCParams, x, xd, xr, xrd, xrdd):
    """The law's ``H0`` [N] and ``H1`` [N/Pa] (eq. 24's numerator terms and denominator).

    ``H1 = F1 - B1*xd - K1*x``, or ``F1 - B1*xrd - K1*xr`` with ``h1_at_reference``. With
    ``g.friction``, ``H0`` includes the model's friction ``f_fric(xrd)``.
    """
    h0 = g.M * xrdd + g.B0 * xrd + g.K0 * xr + g.mg_minus_f0 - g.Kp * (x - xr)
    if g.friction is not None:
        h0 = h0 + friction_force(g.friction, xrd)
    if g.h1_at_reference:
        return h0, g.F1 - g.B1 * xrd - g.K1 * xr
    return h0, g.F1 - g.B1 * xd - g.K1 * x


def ndobc_law(g: NDOBCParams, s: NDOBCState, x, xd, xr, xrd, xrdd, p_applied):
    """Eq. 24 with the eq. 17 observer for one sample; one lane (floats) or N (arrays).

    Parameters
    ----------
    g : NDOBCParams
    s : NDOBCState
        The memory after the previous sample.
    x, xd : float or ndarray
        Measured contraction [m] and velocity [m/s].
    xr, xrd, xrdd : float or ndarray
        Reference [m, m/s, m/s^2].
    p_applied : float or ndarray
        The pressure applied during the previous sample [Pa] (unused at the first).

    Returns
    -------
    pressure : float or ndarray
        The unclamped command [Pa].
    state : NDOBCState
    events : (h1_clamped,)
        Whether the denominator ``H1`` was clamped at ``h1_min``.
    """
    m = g.M
    e = x - xr
    ed = xd - xrd
    h0, h1 = h0_h1(g, x, xd, xr, xrd, xrdd)
    if g.use_observer:
        c1 = g.c1
        c2 = g.c2
        x2 = ed + e
        rho = c1 * e + c2 * x2
        # z_k = z_{k-1} + dt * zd_{k-1}, with zd_{k-1} = zd_base + zd_gain * P_applied_{k-1}
        z = where(s.started, s.z + g.dt_s * (s.zd_base + s.zd_gain * p_applied), -rho)
        w_hat = z + rho
        zd_base = -c1 * ed - (c2 / m) * ((g.B0 - g.beta - m) * e - (g.B0 - m) * x2 - h0 + w_hat)
        state = NDOBCState(True, z, w_hat, zd_base, -(c2 / m) * h1)
    else:
        w_hat = 0.0
        state = _STARTED_WITHOUT_OBSERVER
    clamped = h1 < g.h1_min
    return (h0 - g.K * ed - w_hat) / where(clamped, g.h1_min, h1), state, (clamped,)


def eq25_zdot(
    e_m: float,
    ed_m_per_s: float,
    *,
    mass_kg: float,
    B0: float,
    K: float,
    beta: float,
    c1: float,
    c2: float,
) -> float:
    """The seed's eq. 25: ``zd`` when the applied pressure equals the law's output.

    ``zd = ((c2/M)*(B0 + K - M) - c1)*ed + (c2*beta/M)*e`` [N/s].

    Parameters
    ----------
    e_m, ed_m_per_s : float
        Position error ``x - xr`` [m] and velocity error ``xd - xrd`` [m/s].
    mass_kg : float
        Model mass ``M`` [kg].
    B0 : float
        Model damping offset [N*s/m].
    K : float
        Velocity gain [N*s/m].
    beta : float
        ``K0 + Kp`` [N/m].
    c1, c2 : float
        Observer gains [N/m], [N*s/m].

    Returns
    -------
    float
        ``dz/dt`` [N/s]. Only valid while the pressure is not clamped (and ``H1`` is not
        clamped either); otherwise use :meth:`NDOBC.general_zdot`.
    """
    m = mass_kg
    return ((c2 / m) * (B0 + K - m) - c1) * ed_m_per_s + (c2 * beta / m) * e_m


class NDOBC(Controller):
    """Seed NDOBC (eq. 24 with the eq. 17 observer), or the same law without observer.

    The law is :func:`ndobc_law`; this class validates the parameters and keeps the state.

    Parameters
    ----------
    model : MuscleParams, optional
        The controller's PM model; default ``muscle_set("C")``. Only the inflation damping
        (``B0``, ``B1``) is used, as in the seed.
    Kp : float
        Position gain [N/m], >= 0. ``beta = K0 + Kp``.
    K : float
        Velocity gain [N*s/m], >= 0 (the seed's ``nu = -K*ed``).
    c1 : float
        Observer gain on ``x1 = e`` [N/m], > 0. Required if ``use_observer``.
    c2 : float
        Observer gain on ``x2 = ed + e`` [N*s/m], > 0, with ``c2*dt_s/M < 2`` (forward-Euler
        stability; over-damped below 1). The estimate's time constant is ``M/c2`` [s].
        Required if ``use_observer``.
    dt_s : float
        Control period [s], in (0, 1]; the observer's Euler step.
    use_observer : bool
        False gives the seed's "without NDO": ``w_hat = 0`` always, same law.
    pressure_limits_pa : (float, float)
        (min, max) commanded pressure [Pa]; default (0, 6e5).
    h1_at_reference : bool
        Evaluate the denominator ``H1`` on the reference, ``F1 - B1*xrd - K1*xr``, instead of
        the measured state (default False: the seed's eq. 24). Eq. 24 then is the model's
        inverse along the reference plus the feedback ``(-Kp*e - K*ed - w_hat)/H1``, and no
        longer cancels the pressure-dependent stiffness ``K1*P*x`` through the measured
        position: on a rig, where the position arrives late, that cancellation (about
        -12 000 N/m at 15 mm) turns a delay into a large loop-gain error. The uncancelled
        part ``-K1*P*e`` is the plant's own stiffness change and stays stabilising for
        ``K(P) > 0``.
    h1_min : float, optional
        Lower bound on the law's denominator ``H1`` [N/Pa], > 0; default ``0.25*model.F1``.
        ``H1 = F1 - B1*xd - K1*x`` is the model's pressure-to-force gain; with set C it is
        about ``F1`` in the working range (``x >= 0``, ``|xd| <= 0.5 m/s`` gives
        ``H1 >= 0.91*F1``) but it crosses zero at ``x = -12.6 mm`` (at rest) and is
        negative below, where inverting it would give huge or wrong-signed pressures.
        Clamping at a quarter of ``F1`` caps the law's gain at 4x its nominal ``1/F1`` and
        only acts outside the model's range (below about ``x = -9.5 mm`` at rest).
        Each clamped sample increments ``flags["h1_clamped"]``.
    friction : FrictionModel, optional
        The model's friction (:mod:`pm_mujoco.core.friction`), added to ``H0`` along the
        reference; default None (none, the seed's law).
    name : str, optional
        Default ``"NDOBC"``, or ``"NDOBC without observer"``.

    Notes
    -----
    ``compute()`` ignores ``t_s`` except for checking it is finite: the observer steps by
    ``dt_s``, so call ``compute()`` exactly once per control period. The observer's model
    term ``H1*P_applied`` uses the unclamped ``H1`` (it predicts the plant); only the law's
    denominator is clamped.
    """

    law = staticmethod(ndobc_law)
    EVENTS = ("h1_clamped",)

    def __init__(
        self,
        model: MuscleParams | None = None,
        *,
        Kp: float,
        K: float,
        c1: float | None = None,
        c2: float | None = None,
        dt_s: float = 0.01,
        use_observer: bool = True,
        pressure_limits_pa: tuple[float, float] = DEFAULT_PRESSURE_LIMITS_PA,
        h1_min: float | None = None,
        h1_at_reference: bool = False,
        friction: FrictionModel | None = None,
        name: str | None = None,
    ) -> None:
        if model is None:
            model = muscle_set("C")
        if not isinstance(model, MuscleParams):
            raise ParameterError("model", f"must be a MuscleParams, got {type(model).__name__}")
        if not isinstance(use_observer, bool):
            raise ParameterError("use_observer", f"must be a bool, got {use_observer!r}")
        if not isinstance(h1_at_reference, bool):
            raise ParameterError("h1_at_reference", f"must be a bool, got {h1_at_reference!r}")
        if friction is not None and not isinstance(friction, FrictionModel):
            raise ParameterError("friction", f"must be a FrictionModel or None, got {friction!r}")
        if name is None:
            name = "NDOBC" if use_observer else "NDOBC without observer"
        super().__init__(dt_s=dt_s, pressure_limits_pa=pressure_limits_pa, name=name)
        self._model = model
        Kp = check_range("Kp", Kp, 0.0, unit="N/m")
        K = check_range("K", K, 0.0, unit="N*s/m")
        m = model.mass_kg
        c1_v = c2_v = math.nan
        if use_observer or c1 is not None:
            if c1 is None:
                raise ParameterError("c1", "required when use_observer=True (N/m, > 0)")
            c1_v = check_range("c1", c1, 0.0, low_open=True, unit="N/m")
        if use_observer or c2 is not None:
            if c2 is None:
                raise ParameterError("c2", "required when use_observer=True (N*s/m, > 0)")
            c2_v = check_range("c2", c2, 0.0, low_open=True, unit="N*s/m")
            ratio = c2_v * self.dt_s / m
            if not ratio < 2.0:
                raise ParameterError(
                    "c2",
                    f"the forward-Euler observer is stable only for c2*dt_s/M < 2 "
                    f"(over-damped below 1), i.e. c2 < {2.0 * m / self.dt_s:g} N*s/m at "
                    f"dt_s={self.dt_s:g} s, M={m:g} kg; got c2={c2_v!r} (c2*dt_s/M = {ratio:.3g})",
                )
        if h1_min is None:
            h1_min = H1_MIN_FRACTION_OF_F1 * model.F1
        h1_min = check_range("h1_min", h1_min, 0.0, low_open=True, unit="N/Pa")
        self._params = NDOBCParams(
            M=m,
            B0=model.B0,
            B1=model.B1,
            K0=model.K0,
            K1=model.K1,
            F1=model.F1,
            mg_minus_f0=model.weight_n - model.F0,
            Kp=Kp,
            K=K,
            c1=c1_v,
            c2=c2_v,
            beta=model.K0 + Kp,
            h1_min=h1_min,
            dt_s=self.dt_s,
            use_observer=use_observer,
            h1_at_reference=h1_at_reference,
            friction=friction,
        )
        self.reset()

    def initial_state(self) -> NDOBCState | NoObserverState:
        """Not started, ``z`` NaN (set to ``-rho`` at the first sample), ``w_hat = 0``.

        Without observer only ``started``: the observer's memory would be unused.
        """
        if not self._params.use_observer:
            return NoObserverState(False)
        return NDOBCState(False, math.nan, 0.0, 0.0, 0.0)

    @staticmethod
    def estimate_of(params: NDOBCParams, state: NDOBCState):
        """``w_hat`` [N] (0 before the first sample); NaN without observer."""
        return state.w_hat if params.use_observer else math.nan

    # -- configuration ------------------------------------------------------------------
    @property
    def model(self) -> MuscleParams:
        """The controller's PM model."""
        return self._model

    @property
    def friction(self) -> FrictionModel | None:
        """The model's friction (None: none)."""
        return self._params.friction

    @property
    def use_observer(self) -> bool:
        """Whether the disturbance observer is active."""
        return self._params.use_observer

    @property
    def Kp(self) -> float:
        """Position gain [N/m]."""
        return self._params.Kp

    @property
    def K(self) -> float:
        """Velocity gain [N*s/m]."""
        return self._params.K

    @property
    def c1(self) -> float:
        """Observer gain on ``x1 = e`` [N/m] (``nan`` if not given without observer)."""
        return self._params.c1

    @property
    def c2(self) -> float:
        """Observer gain on ``x2 = ed + e`` [N*s/m] (``nan`` if not given without observer)."""
        return self._params.c2

    @property
    def beta(self) -> float:
        """``K0 + Kp`` [N/m]."""
        return self._params.beta

    @property
    def h1_min(self) -> float:
        """Lower bound on the law's denominator ``H1`` [N/Pa]."""
        return self._params.h1_min

    @property
    def observer_time_constant_s(self) -> float:
        """Continuous-time time constant of the estimate, ``M/c2`` [s] (``nan`` without)."""
        return self._params.M / self._params.c2

    # -- state ----------------------------------------------------------------------------
    @property
    def observer_state(self) -> float:
        """The observer's ``z`` [N] after the latest sample; ``nan`` before the first one."""
        return getattr(self._state, "z", math.nan)

    # -- helpers for analysis and tests --------------------------------------------------
    def law_pressure_pa(
        self,
        x_m: float,
        xd_m_per_s: float,
        xr_m: float,
        xrd_m_per_s: float,
        xrdd_m_per_s2: float,
        w_hat_n: float = 0.0,
    ) -> float:
        """Unclamped eq. 24 with the unclamped ``H1`` [Pa]; no state change, no flags."""
        ed = xd_m_per_s - xrd_m_per_s
        h0, h1 = h0_h1(self._params, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2)
        return (h0 - self._params.K * ed - w_hat_n) / h1

    def general_zdot(
        self,
        x_m: float,
        xd_m_per_s: float,
        xr_m: float,
        xrd_m_per_s: float,
        xrdd_m_per_s2: float,
        w_hat_n: float,
        pressure_pa: float,
    ) -> float:
        """Eq. 17, ``dz/dt`` [N/s], at a state with estimate ``w_hat_n`` and pressure ``pressure_pa``.

        Pure function of its arguments and the controller's configuration (requires
        ``c1``, ``c2``); this is what ``compute()`` integrates.
        """
        g = self._params
        m = g.M
        x1 = x_m - xr_m
        ed = xd_m_per_s - xrd_m_per_s
        x2 = ed + x1
        h0, h1 = h0_h1(self._params, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2)
        a2 = ((g.B0 - g.beta - m) * x1 - (g.B0 - m) * x2 - h0 + h1 * pressure_pa) / m
        return -g.c1 * ed - g.c2 * (a2 + w_hat_n / m)

    def eq25_zdot(self, e_m: float, ed_m_per_s: float) -> float:
        """:func:`eq25_zdot` with this controller's model and gains [N/s]."""
        g = self._params
        return eq25_zdot(e_m, ed_m_per_s, mass_kg=g.M, B0=g.B0, K=g.K, beta=g.beta, c1=g.c1, c2=g.c2)
