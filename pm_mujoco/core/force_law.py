"""The muscle force of the seed's model (eq. 1-5), once, with no MuJoCo import.

    f = F(P) - K(P)*x - B(P)*xd
      = P*(F1 - K1*x - B1*xd) + (F0 - K0*x - B0*xd)           [N]

with ``P`` [Pa], ``x`` [m] (contraction, up positive) and ``xd`` [m/s]. ``f`` is the force
the muscle exerts on the mass, positive up.

Inflation vs. deflation damping
-------------------------------
The seed (eq. 3-4) uses ``B0i, B1i`` while the muscle inflates and ``B0d, B1d`` while it
deflates. The rule used throughout this package: the muscle is *inflating* while the
applied pressure rises (dP/dt > 0) and *deflating* while it falls (dP/dt < 0); while the
pressure is constant it keeps the last mode, and it starts inflating. With the pressure
held by a zero-order hold, "rises" means the latest pressure update was an increase.

Two evaluation orders
---------------------
:func:`muscle_force` evaluates the law as ``gain*P + bias`` in the order of MuJoCo's affine
actuator, so that the plant's Python hook and its native actuator agree to the last bit.
Models that integrate the law at one pressure over several states (RK4 stages, a hold)
evaluate it as ``F(P) - K(P)*x - B(P)*xd`` with the curves of :func:`muscle_curves` taken
once (:func:`curve_force`). The two agree to rounding (a few ulp of the terms), not to the bit.

The static balance ``F(P) - K(P)*x = M*g`` (no friction) is solved here too: for the pressure
at a position (:func:`holding_pressure`) and for the position at a pressure
(:func:`equilibrium_position`).

``params`` is a :class:`~pm_mujoco.core.params.MuscleParams`, a :class:`Coefficients`, or any
object with the coefficients as attributes (e.g. a named tuple of coefficient arrays, one
element per lane); every function works on floats and on numpy arrays.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pm_mujoco.core.arrays import where

__all__ = [
    "DEFLATING",
    "INFLATING",
    "Coefficients",
    "curve_force",
    "damping_mode",
    "equilibrium_position",
    "holding_pressure",
    "inverse_model_pressure",
    "muscle_curves",
    "muscle_force",
    "muscle_gain_bias",
]

INFLATING = 1
DEFLATING = -1


class Coefficients(NamedTuple):
    """The six coefficients of the law without a mass, e.g. read back from an MJCF actuator.

    ``F0`` [N], ``F1`` [N/Pa], ``K0`` [N/m], ``K1`` [N/(m*Pa)], ``B0`` [N*s/m], ``B1``
    [N*s/(m*Pa)]; floats or arrays. Inflation and deflation share ``B0``, ``B1``.
    """

    F0: object
    F1: object
    K0: object
    K1: object
    B0: object
    B1: object

    @classmethod
    def from_affine(cls, gainprm, biasprm) -> Coefficients:
        """The coefficients of a MuJoCo affine actuator ``gain*ctrl + bias``.

        ``gainprm[:3] = (F1, -K1, -B1)``, ``biasprm[:3] = (F0, -K0, -B0)`` (negation is exact).
        """
        return cls(
            F0=float(biasprm[0]),
            F1=float(gainprm[0]),
            K0=-float(biasprm[1]),
            K1=-float(gainprm[1]),
            B0=-float(biasprm[2]),
            B1=-float(gainprm[2]),
        )

    @property
    def deflation_B0(self):
        """Damping offset while deflating [N*s/m]: ``B0``."""
        return self.B0

    @property
    def deflation_B1(self):
        """Damping per pressure while deflating [N*s/(m*Pa)]: ``B1``."""
        return self.B1


def damping_mode(pressure_change_pa: float, previous_mode: int = INFLATING) -> int:
    """Pick the damping set from the sign of the latest pressure change.

    Parameters
    ----------
    pressure_change_pa : float
        New pressure minus old pressure [Pa] (or dP/dt [Pa/s]; only the sign matters).
    previous_mode : int
        The mode to keep when the change is zero: ``INFLATING`` (1) or ``DEFLATING`` (-1).

    Returns
    -------
    int
        ``INFLATING`` or ``DEFLATING``.
    """
    if pressure_change_pa > 0.0:
        return INFLATING
    if pressure_change_pa < 0.0:
        return DEFLATING
    return previous_mode


def _damping(params, mode: int):
    """``(B0, B1)`` of the damping set ``mode``."""
    if mode == DEFLATING:
        return params.deflation_B0, params.deflation_B1
    return params.B0, params.B1


def muscle_gain_bias(params, x_m: float, xd_m_per_s: float, mode: int = INFLATING) -> tuple[float, float]:
    """The force law split as ``f = gain*P + bias``.

    Returns
    -------
    gain : float
        ``F1 - K1*x - B1*xd`` [N/Pa].
    bias : float
        ``F0 - K0*x - B0*xd`` [N].

    Notes
    -----
    The operations are ordered as MuJoCo's affine actuator evaluates
    ``prm[0] + prm[1]*length + prm[2]*velocity``, so that the Python hook and the native
    actuator agree to the last bit.
    """
    b0, b1 = _damping(params, mode)
    gain = params.F1 + (-params.K1) * x_m + (-b1) * xd_m_per_s
    bias = params.F0 + (-params.K0) * x_m + (-b0) * xd_m_per_s
    return gain, bias


def muscle_force(
    params,
    pressure_pa: float,
    x_m: float,
    xd_m_per_s: float,
    mode: int = INFLATING,
    tension_only: bool = False,
) -> float:
    """Muscle force on the mass, ``F(P) - K(P)*x - B(P)*xd`` [N], positive up.

    Parameters
    ----------
    params : MuscleParams
        Coefficients (seed Table 1 in SI units).
    pressure_pa : float
        Applied gauge pressure [Pa].
    x_m : float
        Contraction [m], positive up.
    xd_m_per_s : float
        Contraction velocity [m/s].
    mode : int
        ``INFLATING`` (default) or ``DEFLATING``: which damping set to use.
    tension_only : bool or ndarray of bool
        Clip the force at 0 N (a muscle can only pull).

    Returns
    -------
    float or ndarray
        The force [N]. Every argument may also be an array of N lanes (``params`` then a
        named tuple of coefficient arrays): the same arithmetic, element by element.
    """
    gain, bias = muscle_gain_bias(params, x_m, xd_m_per_s, mode)
    force = gain * pressure_pa + bias
    if tension_only is False:
        return force
    return where(tension_only & (force < 0.0), 0.0, force)


def muscle_curves(params, pressure_pa, mode: int = INFLATING) -> tuple:
    """The pressure-dependent coefficients of the law at ``pressure_pa`` [Pa].

    Returns
    -------
    F, K, B : float or ndarray
        ``F(P) = F0 + F1*P`` [N], ``K(P) = K0 + K1*P`` [N/m] and ``B(P) = B0 + B1*P`` [N*s/m]
        (the damping set of ``mode``).
    """
    b0, b1 = _damping(params, mode)
    return params.F0 + params.F1 * pressure_pa, params.K0 + params.K1 * pressure_pa, b0 + b1 * pressure_pa


def curve_force(curves: tuple, x_m, xd_m_per_s):
    """Muscle force ``F(P) - K(P)*x - B(P)*xd`` [N] from ``curves = muscle_curves(params, P)``.

    The order for a model that holds ``P`` over several states (see the module docstring).
    """
    f, k, b = curves
    return f - k * x_m - b * xd_m_per_s


def holding_pressure(params, x_m):
    """The pressure that holds the mass at rest at contraction ``x_m`` without friction [Pa].

    Solves ``F(P) - K(P)*x = M*g``: ``P = (M*g - F0 + K0*x) / (F1 - K1*x)``. NaN where
    ``F1 - K1*x <= 0`` (no pressure holds the mass there). ``params`` needs ``weight_n``.
    """
    gain = params.F1 - params.K1 * x_m
    ok = gain > 0.0
    return where(ok, (params.weight_n - params.F0 + params.K0 * x_m) / where(ok, gain, 1.0), math.nan)


def equilibrium_position(params, pressure_pa):
    """Where ``pressure_pa`` holds the mass at rest without friction [m].

    Solves ``F(P) - K(P)*x = M*g``: ``x = (F(P) - M*g) / K(P)``. NaN where ``K(P) <= 0``
    (no stable equilibrium). ``params`` needs ``weight_n``.
    """
    f, k, _ = muscle_curves(params, pressure_pa)
    ok = k > 0.0
    return where(ok, (f - params.weight_n) / where(ok, k, 1.0), math.nan)


def inverse_model_pressure(params, xr_m, xrd_m_per_s, xrdd_m_per_s2, extra_force_n=None):
    """The pressure that makes ``params``' mass follow a reference [Pa], without friction by default.

    Eq. 1-5 solved for ``P`` along ``xr(t)`` (inflation damping)::

        P = (M*xrdd + B0*xrd + K0*xr + M*g - F0 [+ f_extra]) / (F1 - B1*xrd - K1*xr)

    It is eq. 24 with zero tracking error and no disturbance estimate; at rest it is
    :meth:`MuscleParams.holding_pressure_pa`. Floats or arrays of N lanes.

    Parameters
    ----------
    params : MuscleParams
        The model (a controller's model: set C by default); it needs ``mass_kg`` and ``weight_n``.
    xr_m, xrd_m_per_s, xrdd_m_per_s2 : float or ndarray
        Reference position [m], velocity [m/s] and acceleration [m/s^2].
    extra_force_n : float or ndarray, optional
        A further force the muscle must supply along the reference [N], added to the numerator:
        the model's friction, :func:`pm_mujoco.core.friction.friction_force`. Default None (none).
    """
    numerator = (
        params.mass_kg * xrdd_m_per_s2 + params.B0 * xrd_m_per_s + params.K0 * xr_m + params.weight_n - params.F0
    )
    if extra_force_n is not None:
        numerator = numerator + extra_force_n
    return numerator / (params.F1 - params.B1 * xrd_m_per_s - params.K1 * xr_m)
