"""Arithmetic that runs unchanged on one lane (Python floats) or on N lanes (numpy arrays).

The control laws (:mod:`controllers`), the force law (:mod:`pm_mujoco.core.force_law`) and the
closed-loop engine (:mod:`pm_mujoco.sim.engine`) are each written once, as plain arithmetic on
their inputs. ``+ - * /`` and comparisons already work on both kinds of value; the only
operations that differ are the element-wise choice, the clamp and ``tanh``, given here. With Python
floats they stay in pure Python (no numpy scalar enters the hot path); with arrays they are
numpy's ``where``. numpy's element-wise float64 arithmetic rounds exactly as Python's
floats do, so lane ``i`` of an array computation equals the scalar computation of lane
``i`` to the bit.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["clip", "tanh", "where"]

_ndarray = np.ndarray
_np_where = np.where
_math_tanh = math.tanh


def where(condition, if_true, if_false):
    """``if_true`` where ``condition`` holds, else ``if_false``.

    Parameters
    ----------
    condition : bool or numpy.ndarray of bool
        A Python (or numpy) bool for one lane, a bool array for N lanes.
    if_true, if_false : float or numpy.ndarray
        The two choices; arrays must broadcast against ``condition``.

    Returns
    -------
    float or numpy.ndarray
        One of the two values for a scalar condition (no copy, no numpy call), else
        ``numpy.where(condition, if_true, if_false)``.
    """
    if type(condition) is _ndarray:
        return _np_where(condition, if_true, if_false)
    return if_true if condition else if_false


def clip(value, low, high):
    """``value`` clamped to ``[low, high]``, picked as ``min(max(value, low), high)`` picks.

    ``low`` is taken where ``low > value``, then ``high`` where ``high < value``; NaN stays
    NaN. Works on floats and on arrays (per-lane limits allowed).
    """
    value = where(low > value, low, value)
    return where(high < value, high, value)


def tanh(value):
    """The hyperbolic tangent of a float (``math.tanh``) or of each element of an array.

    numpy's ``tanh`` rounds differently from ``math.tanh`` in the last bit for about a quarter
    of all arguments, so on arrays ``math.tanh`` is applied element by element: lane ``i`` of
    an array computation then equals the scalar computation of lane ``i`` to the bit.

    Parameters
    ----------
    value : float or numpy.ndarray
        One lane (a Python float) or N lanes (a float array).

    Returns
    -------
    float or numpy.ndarray
        ``tanh(value)``; an array of the input's shape for an array.
    """
    if type(value) is _ndarray:
        flat = np.fromiter(map(_math_tanh, value.ravel().tolist()), dtype=float, count=value.size)
        return flat.reshape(value.shape)
    return _math_tanh(value)
