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
"""

from __future__ import annotations

from pm_mujoco.core.arrays import where
from pm_mujoco.core.params import MuscleParams

__all__ = ["DEFLATING", "INFLATING", "damping_mode", "inverse_model_pressure", "muscle_force", "muscle_gain_bias"]

INFLATING = 1
DEFLATING = -1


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


def muscle_gain_bias(params: MuscleParams, x_m: float, xd_m_per_s: float, mode: int = INFLATING) -> tuple[float, float]:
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
    if mode == DEFLATING:
        b0, b1 = params.deflation_B0, params.deflation_B1
    else:
        b0, b1 = params.B0, params.B1
    gain = params.F1 + (-params.K1) * x_m + (-b1) * xd_m_per_s
    bias = params.F0 + (-params.K0) * x_m + (-b0) * xd_m_per_s
    return gain, bias


def muscle_force(
    params: MuscleParams,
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


def inverse_model_pressure(params: MuscleParams, xr_m, xrd_m_per_s, xrdd_m_per_s2):
    """The pressure that makes ``params``' mass follow a reference without friction [Pa].

    Eq. 1-5 solved for ``P`` along ``xr(t)`` (inflation damping)::

        P = (M*xrdd + B0*xrd + K0*xr + M*g - F0) / (F1 - B1*xrd - K1*xr)

    It is eq. 24 with zero tracking error and no disturbance estimate; at rest it is
    :meth:`MuscleParams.holding_pressure_pa`. Floats or arrays of N lanes.

    Parameters
    ----------
    params : MuscleParams
        The model (a controller's model: set C by default).
    xr_m, xrd_m_per_s, xrdd_m_per_s2 : float or ndarray
        Reference position [m], velocity [m/s] and acceleration [m/s^2].
    """
    numerator = (
        params.mass_kg * xrdd_m_per_s2 + params.B0 * xrd_m_per_s + params.K0 * xr_m + params.weight_n - params.F0
    )
    return numerator / (params.F1 - params.B1 * xrd_m_per_s - params.K1 * xr_m)
