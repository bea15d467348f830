"""The seed's nonlinear-disturbance-observer based controller (NDOBC, eq. 9-25).

Errors ``e = x - xr`` [m], ``ed = xd - xrd`` [m/s]; gains ``Kp`` [N/m], ``K`` [N*s/m];
``beta = K0 + Kp`` [N/m]. All coefficients are the *controller's* model (default set C)::

    H0 = M*xrdd + B0*xrd + K0*xr + (M*g - F0) - Kp*e        [N]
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

from pm_mujoco.params import MuscleParams, check_range, muscle_set

from .base import DEFAULT_PRESSURE_LIMITS_PA, Controller, raise_non_finite

__all__ = ["NDOBC", "eq25_zdot"]

_isfinite = math.isfinite

#: Default lower bound on the law's denominator H1, as a fraction of the model's F1.
H1_MIN_FRACTION_OF_F1 = 0.25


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
    h1_min : float, optional
        Lower bound on the law's denominator ``H1`` [N/Pa], > 0; default ``0.25*model.F1``.
        ``H1 = F1 - B1*xd - K1*x`` is the model's pressure-to-force gain; with set C it is
        about ``F1`` in the working range (``x >= 0``, ``|xd| <= 0.5 m/s`` gives
        ``H1 >= 0.91*F1``) but it crosses zero at ``x = -12.6 mm`` (at rest) and is
        negative below, where inverting it would give huge or wrong-signed pressures.
        Clamping at a quarter of ``F1`` caps the law's gain at 4x its nominal ``1/F1`` and
        only acts outside the model's range (below about ``x = -9.5 mm`` at rest).
        Each clamped sample increments ``flags["h1_clamped"]``.
    name : str, optional
        Default ``"NDOBC"``, or ``"NDOBC w/o NDO"`` without observer.

    Notes
    -----
    ``compute()`` ignores ``t_s`` except for checking it is finite: the observer steps by
    ``dt_s``, so call ``compute()`` exactly once per control period. The observer's model
    term ``H1*P_applied`` uses the unclamped ``H1`` (it predicts the plant); only the law's
    denominator is clamped.
    """

    _STATE_ATTRS = ("_started", "_z", "_w_hat", "_zd_base", "_zd_gain", "_applied_pa", "_last_command_pa")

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
        name: str | None = None,
    ) -> None:
        if model is None:
            model = muscle_set("C")
        if not isinstance(model, MuscleParams):
            raise ValueError(f"Parameter `model`: must be a MuscleParams, got {type(model).__name__}")
        if not isinstance(use_observer, bool):
            raise ValueError(f"Parameter `use_observer`: must be a bool, got {use_observer!r}")
        if name is None:
            name = "NDOBC" if use_observer else "NDOBC w/o NDO"
        super().__init__(dt_s=dt_s, pressure_limits_pa=pressure_limits_pa, name=name)
        if not use_observer:  # the observer's memory is unused (z stays nan): not state
            self._STATE_ATTRS = ("_started", "_applied_pa", "_last_command_pa")
        self._model = model
        self._use_observer = use_observer
        self._Kp = check_range("Kp", Kp, 0.0, unit="N/m")
        self._K = check_range("K", K, 0.0, unit="N*s/m")
        m = model.mass_kg
        if use_observer or c1 is not None:
            if c1 is None:
                raise ValueError("Parameter `c1`: required when use_observer=True (N/m, > 0)")
            self._c1 = check_range("c1", c1, 0.0, low_open=True, unit="N/m")
        else:
            self._c1 = math.nan
        if use_observer or c2 is not None:
            if c2 is None:
                raise ValueError("Parameter `c2`: required when use_observer=True (N*s/m, > 0)")
            self._c2 = check_range("c2", c2, 0.0, low_open=True, unit="N*s/m")
            ratio = self._c2 * self._dt_s / m
            if not ratio < 2.0:
                raise ValueError(
                    f"Parameter `c2`: the forward-Euler observer is stable only for c2*dt_s/M < 2 "
                    f"(over-damped below 1), i.e. c2 < {2.0 * m / self._dt_s:g} N*s/m at "
                    f"dt_s={self._dt_s:g} s, M={m:g} kg; got c2={self._c2!r} (c2*dt_s/M = {ratio:.3g})"
                )
        else:
            self._c2 = math.nan
        if h1_min is None:
            h1_min = H1_MIN_FRACTION_OF_F1 * model.F1
        self._h1_min = check_range("h1_min", h1_min, 0.0, low_open=True, unit="N/Pa")
        self._beta = model.K0 + self._Kp
        # Cached plain floats for the hot path.
        self._M = m
        self._B0 = model.B0
        self._B1 = model.B1
        self._K0 = model.K0
        self._K1 = model.K1
        self._F1 = model.F1
        self._mg_minus_f0 = model.weight_n - model.F0
        self.flags["h1_clamped"] = 0
        self.reset()

    # -- configuration ------------------------------------------------------------------
    @property
    def model(self) -> MuscleParams:
        """The controller's PM model."""
        return self._model

    @property
    def use_observer(self) -> bool:
        """Whether the disturbance observer is active."""
        return self._use_observer

    @property
    def Kp(self) -> float:
        """Position gain [N/m]."""
        return self._Kp

    @property
    def K(self) -> float:
        """Velocity gain [N*s/m]."""
        return self._K

    @property
    def c1(self) -> float:
        """Observer gain on ``x1 = e`` [N/m] (``nan`` if not given without observer)."""
        return self._c1

    @property
    def c2(self) -> float:
        """Observer gain on ``x2 = ed + e`` [N*s/m] (``nan`` if not given without observer)."""
        return self._c2

    @property
    def beta(self) -> float:
        """``K0 + Kp`` [N/m]."""
        return self._beta

    @property
    def h1_min(self) -> float:
        """Lower bound on the law's denominator ``H1`` [N/Pa]."""
        return self._h1_min

    @property
    def observer_time_constant_s(self) -> float:
        """Continuous-time time constant of the estimate, ``M/c2`` [s] (``nan`` without)."""
        return self._M / self._c2

    # -- state ----------------------------------------------------------------------------
    @property
    def disturbance_estimate_n(self) -> float:
        """The latest ``w_hat`` [N] (0 before the first sample); ``nan`` without observer."""
        return self._w_hat if self._use_observer else math.nan

    @property
    def observer_state(self) -> float:
        """The observer's ``z`` [N] after the latest sample; ``nan`` before the first one."""
        return self._z

    def reset(self) -> None:
        """Clear the observer and the counters; the next sample re-initialises ``z``."""
        super().reset()
        self._started = False
        self._z = math.nan
        self._w_hat = 0.0
        self._zd_base = 0.0
        self._zd_gain = 0.0

    # -- the law ---------------------------------------------------------------------------
    def compute(
        self,
        t_s: float,
        x_m: float,
        xd_m_per_s: float,
        xr_m: float,
        xrd_m_per_s: float,
        xrdd_m_per_s2: float,
    ) -> float:
        """Eq. 24 pressure for one sample [Pa], clamped; see :meth:`Controller.compute`."""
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
        m = self._M
        e = x - xr
        ed = xd - xrd
        h0 = m * xrdd + self._B0 * xrd + self._K0 * xr + self._mg_minus_f0 - self._Kp * e
        h1 = self._F1 - self._B1 * xd - self._K1 * x
        if self._use_observer:
            c1 = self._c1
            c2 = self._c2
            x2 = ed + e
            rho = c1 * e + c2 * x2
            if self._started:
                z = self._z + self._dt_s * (self._zd_base + self._zd_gain * self._applied_pa)
            else:
                z = -rho
            w_hat = z + rho
            self._z = z
            self._w_hat = w_hat
            # zd_k = zd_base + zd_gain * P_applied_k, finished at the next sample.
            self._zd_base = -c1 * ed - (c2 / m) * (
                (self._B0 - self._beta - m) * e - (self._B0 - m) * x2 - h0 + w_hat
            )
            self._zd_gain = -(c2 / m) * h1
        else:
            w_hat = 0.0
        self._started = True
        den = h1
        if den < self._h1_min:
            den = self._h1_min
            self.flags["h1_clamped"] += 1
        return self._finish((h0 - self._K * ed - w_hat) / den)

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
        h0, h1 = self._h0_h1(x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2)
        return (h0 - self._K * ed - w_hat_n) / h1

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
        m = self._M
        x1 = x_m - xr_m
        ed = xd_m_per_s - xrd_m_per_s
        x2 = ed + x1
        h0, h1 = self._h0_h1(x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2)
        a2 = ((self._B0 - self._beta - m) * x1 - (self._B0 - m) * x2 - h0 + h1 * pressure_pa) / m
        return -self._c1 * ed - self._c2 * (a2 + w_hat_n / m)

    def eq25_zdot(self, e_m: float, ed_m_per_s: float) -> float:
        """:func:`eq25_zdot` with this controller's model and gains [N/s]."""
        return eq25_zdot(
            e_m,
            ed_m_per_s,
            mass_kg=self._M,
            B0=self._B0,
            K=self._K,
            beta=self._beta,
            c1=self._c1,
            c2=self._c2,
        )

    def _h0_h1(self, x, xd, xr, xrd, xrdd) -> tuple[float, float]:
        e = x - xr
        h0 = self._M * xrdd + self._B0 * xrd + self._K0 * xr + self._mg_minus_f0 - self._Kp * e
        h1 = self._F1 - self._B1 * xd - self._K1 * x
        return h0, h1
