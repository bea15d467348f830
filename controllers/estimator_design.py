"""The estimator's gain design (numpy and scipy, at construction only).

:func:`estimator_gain` places the eigenvalues of the estimation error of
:mod:`controllers.estimator` for the ZOH period: ``(I - L*H)*Phi``, with ``Phi`` the Jacobian
of one prediction step at the operating point and ``H = (1, 0, 0)``. The prediction step is
passed in (:func:`controllers.estimator.predict_hold` at the operating pressure), so this
module knows nothing of the model.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["POLE_SPREAD", "estimator_gain"]

#: Relative spread of the three estimator eigenvalues (distinct, for a well-posed placement).
POLE_SPREAD = (1.0, 1.001, 1.002)


def _one_step_jacobian(step, x_op: float) -> np.ndarray:
    """``Phi``: the Jacobian of one prediction step of ``(x, xd, w)`` at rest at ``x_op`` [3x3].

    ``step(x, xd, w)`` returns ``(x, xd)`` one period later (``w`` is constant).
    """
    base = np.array([x_op, 0.0, 0.0])

    def full_step(v):
        x, xd = step(v[0], v[1], v[2])
        return np.array([x, xd, v[2]])

    phi = np.empty((3, 3))
    for i, h in enumerate((1e-7, 1e-6, 1e-3)):
        d = np.zeros(3)
        d[i] = h
        phi[:, i] = (full_step(base + d) - full_step(base - d)) / (2.0 * h)
    return phi


def estimator_gain(
    step, period_s: float, bandwidth_rad_s: float, x_op_m: float, disturbance_bandwidth_rad_s=None
) -> tuple:
    """Correction gains ``(l1, l2, l3)`` placing the eigenvalues of ``(I - L*H)*Phi``.

    ``step(x, xd, w) -> (x, xd)`` is one prediction over the period ``period_s`` [s] at the
    operating pressure; ``Phi`` is its Jacobian at rest at ``x_op_m`` [m]. The eigenvalues
    are ``exp(-bandwidth_rad_s*T*r)``, ``r`` in :data:`POLE_SPREAD`; with
    ``disturbance_bandwidth_rad_s`` the third is ``exp(-disturbance_bandwidth_rad_s*T*r3)``.
    """
    from scipy.signal import place_poles

    phi = _one_step_jacobian(step, x_op_m)
    period = period_s
    poles = [math.exp(-bandwidth_rad_s * period * r) for r in POLE_SPREAD]
    if disturbance_bandwidth_rad_s is not None:
        poles[2] = math.exp(-disturbance_bandwidth_rad_s * period * POLE_SPREAD[2])
    h_phi = np.array([[1.0, 0.0, 0.0]]) @ phi
    # (I - L H) Phi = Phi - L (H Phi): the dual of placing Phi^T - (H Phi)^T L^T.
    gain = place_poles(phi.T, h_phi.T, poles).gain_matrix
    return tuple(float(v) for v in gain[0])
