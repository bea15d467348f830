"""The suite tasks' per-step reward, in [0, 1], of the true tracking error ``e = x - xr``.

Three rewards, chosen by the task keyword ``reward`` (:data:`REWARDS`, the first the default).
Each is built from ``dm_control.utils.rewards.tolerance`` terms whose value at the margin is
0.1.

``"running_rms"`` (default)
    A wide term of the error now, a narrow term of the error now, and a narrow term of the
    error's running RMS::

        r = 0.3  * tolerance(|e|, bounds=(0, 0), margin=5 mm, sigmoid="long_tail")
          + 0.35 * tolerance(|e|, bounds=(0, 0.02 mm), margin=0.03 mm, sigmoid="gaussian")
          + 0.35 * tolerance(rms, bounds=(0, 0), margin=0.05 mm, sigmoid="gaussian")

    That is ``"two_scale"`` with half of its narrow weight moved onto the running RMS.
    ``rms`` is the exponentially weighted RMS of the past errors (:class:`RunningMeanSquare`),
    counted once per control step after the step: with ``d = exp(-dt / 0.3 s)``,
    ``m_k = d * m_(k-1) + (1 - d) * min(|e_k|, 0.2 mm)^2`` and ``w_k = d * w_(k-1) + (1 - d)`` from
    ``m_0 = w_0 = 0``, ``rms_k = sqrt(m_k / w_k)`` (the weights normalised, so that the first
    steps' RMS is that of the errors so far).

    - The wide term is never flat, so an agent that starts 15 mm away is still guided (0.012
      at 15 mm, 0.5 at 1.7 mm, 0.92 at 0.5 mm).
    - The narrow term of the error now pays at once for every step within about 0.05 mm; an
      agent at a few tenths of a millimetre earns it where its error crosses zero, more often
      the smaller its error, which is what it learns from.
    - The narrow term of the running RMS ranks sub-millimetre controllers: 0.72 at an RMS of
      0.019 mm, 0.23 at 0.040 mm, 0.1 at 0.05 mm. No reward of the error now can rank them
      by much: any such reward, if it does not grow with the error, is a mixture of
      thresholds, so it separates two episodes by at most the largest difference, over all
      thresholds, of the steps each spends beyond it. On the sine (plant C) that is 40 of 1000
      steps for NDOBC against the fair PID, whose RMS is twice NDOBC's: the PID loses on short
      friction spikes at the sine's turning points, and between them it is often closer than
      NDOBC. The running RMS spreads each spike over the following 0.3 s.
    - The error is clipped at 0.2 mm (4 margins, where the RMS term is ~1e-16) before it
      enters the mean square, so that the 15 mm start transient is forgotten within about
      0.5 s.
    - The task observes the running RMS (the observation ``tracking_rms``), so that the
      reward is a function of what the agent sees and the task stays Markov.

``"two_scale"``
    Both terms of the error now: the wide term above plus
    ``0.7 * tolerance(|e|, bounds=(0, 0.02 mm), margin=0.03 mm, sigmoid="gaussian")``.
    It separates NDOBC from the fair PID on the sine by 25.5 of 1000 (the bound above is 40).

``"legacy"``
    ``tolerance(|e|, bounds=(0, 0.5 mm), margin=5 mm, sigmoid="gaussian")``, the reward of
    pm-mujoco 0.1. It pays the full reward anywhere within 0.5 mm, so NDOBC, the fair PID and
    the plain PID all return ~997-998 of 1000 on the sine (RMS 0.019, 0.040 and 0.235 mm), and
    an agent has no reason to go below 0.5 mm.

The task keyword ``pressure_rate_weight`` ``w`` (default 0, in [0, 1]) multiplies any of them
by ``1 - w * (1 - tolerance(|dP/dt|, bounds=(0, 0), margin=1 MPa/s, sigmoid="gaussian"))``
(:func:`pressure_rate_factor`), with ``dP/dt`` the change of the applied command over the
control step: a small ``w`` (e.g. 0.1) discourages chattering and keeps the reward in [0, 1].
"""

from __future__ import annotations

import math

import numpy as np
from dm_control.utils import rewards

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import check_range

__all__ = [
    "PRESSURE_RATE_MARGIN_PA_PER_S",
    "REWARDS",
    "REWARD_BOUND_M",
    "REWARD_MARGIN_M",
    "REWARD_NARROW_BOUND_M",
    "REWARD_NARROW_MARGIN_M",
    "REWARD_NARROW_WEIGHT",
    "REWARD_RMS_CLIP_M",
    "REWARD_RMS_MARGIN_M",
    "REWARD_RMS_TIME_CONSTANT_S",
    "REWARD_RMS_WEIGHT",
    "REWARD_WIDE_MARGIN_M",
    "RunningMeanSquare",
    "check_reward",
    "pressure_rate_factor",
    "tracking_reward",
]

#: The rewards of the task keyword ``reward`` (the first is the default).
REWARDS = ("running_rms", "two_scale", "legacy")
#: ``"running_rms"``, ``"two_scale"``: where the wide term has fallen to 0.1 [m] (no flat part).
REWARD_WIDE_MARGIN_M = 5.0e-3
#: ``"running_rms"``, ``"two_scale"``: weight of the narrow terms (the wide term has the rest).
REWARD_NARROW_WEIGHT = 0.7
#: ``"running_rms"``: the weight of the running RMS's term, taken from the narrow weight.
REWARD_RMS_WEIGHT = 0.35
#: ``"running_rms"``: running RMS where its term has fallen to 0.1 [m] (no flat part).
REWARD_RMS_MARGIN_M = 5.0e-5
#: ``"running_rms"``: time constant of the running mean square [s].
REWARD_RMS_TIME_CONSTANT_S = 0.3
#: ``"running_rms"``: the error is clipped to this magnitude before it enters the mean square [m].
REWARD_RMS_CLIP_M = 2.0e-4
#: ``"two_scale"``: tracking error that still earns the narrow term in full [m].
REWARD_NARROW_BOUND_M = 2.0e-5
#: ``"two_scale"``: distance beyond the narrow bound where the narrow term has fallen to 0.1 [m].
REWARD_NARROW_MARGIN_M = 3.0e-5
#: ``"legacy"``: tracking error that still earns the full reward [m].
REWARD_BOUND_M = 5.0e-4
#: ``"legacy"``: distance beyond the bound where the reward has fallen to 0.1 [m].
REWARD_MARGIN_M = 5.0e-3
#: Pressure rate where the penalty of ``pressure_rate_weight`` reaches 90 % of its weight [Pa/s].
PRESSURE_RATE_MARGIN_PA_PER_S = 1.0e6
_VALUE_AT_MARGIN = 0.1


class RunningMeanSquare:
    """The clipped, exponentially weighted mean square of the tracking error (``"running_rms"``).

    The weights are normalised by their sum so far, so the first step's value is that step's
    (clipped) squared error, and the value is a weighted mean of the steps counted.

    Parameters
    ----------
    dt_s : float
        The control step [s], in (0, 1].
    time_constant_s : float
        Time constant of the exponential weighting [s], > 0.
    clip_m : float
        Errors are clipped to this magnitude [m] before they enter the mean square, > 0.
    """

    def __init__(
        self,
        dt_s: float,
        time_constant_s: float = REWARD_RMS_TIME_CONSTANT_S,
        clip_m: float = REWARD_RMS_CLIP_M,
    ) -> None:
        dt = check_range("dt_s", dt_s, 0.0, 1.0, low_open=True, unit="s")
        tau = check_range("time_constant_s", time_constant_s, 0.0, math.inf, low_open=True, unit="s")
        self.clip_m = check_range("clip_m", clip_m, 0.0, math.inf, low_open=True, unit="m")
        self.decay = math.exp(-dt / tau)
        self._sum_m2 = 0.0
        self._weight = 0.0

    def reset(self) -> None:
        """Forget every error (the episode's start)."""
        self._sum_m2 = 0.0
        self._weight = 0.0

    def update(self, error_m: float) -> float:
        """Count one control step's error [m]; return the running RMS [m]."""
        e = min(abs(float(error_m)), self.clip_m)
        self._sum_m2 = self.decay * self._sum_m2 + (1.0 - self.decay) * e * e
        self._weight = self.decay * self._weight + (1.0 - self.decay)
        return self.rms_m

    @property
    def rms_m(self) -> float:
        """The running RMS [m] (0 before the first step)."""
        return math.sqrt(self._sum_m2 / self._weight) if self._weight > 0.0 else 0.0


def check_reward(reward: str) -> str:
    """``reward`` if it names one of :data:`REWARDS`, else a :class:`ParameterError` naming ``reward``."""
    if reward not in REWARDS:
        raise ParameterError("reward", f"must be one of {', '.join(REWARDS)}, got {reward!r}")
    return reward


def _tolerance(value, bound: float, margin: float, sigmoid: str):
    v = _VALUE_AT_MARGIN
    return rewards.tolerance(value, bounds=(0.0, bound), margin=margin, sigmoid=sigmoid, value_at_margin=v)


def tracking_reward(error_m, reward: str = REWARDS[0], running_rms_m=None):
    """The per-step reward in [0, 1] (see the module docstring).

    Parameters
    ----------
    error_m : float or array_like
        Tracking error ``x - xr`` [m] (its magnitude is used).
    reward : {"running_rms", "two_scale", "legacy"}
        Which reward (:data:`REWARDS`).
    running_rms_m : float or array_like, optional
        The running RMS of the error [m] (:class:`RunningMeanSquare`), after this step's error;
        required by ``"running_rms"`` and only used by it.

    Returns
    -------
    float or ndarray
        Of the broadcast shape of ``error_m`` (and ``running_rms_m``).
    """
    check_reward(reward)
    error = np.abs(error_m)
    if reward == "legacy":
        return _tolerance(error, REWARD_BOUND_M, REWARD_MARGIN_M, "gaussian")
    wide = _tolerance(error, 0.0, REWARD_WIDE_MARGIN_M, "long_tail")
    narrow = _tolerance(error, REWARD_NARROW_BOUND_M, REWARD_NARROW_MARGIN_M, "gaussian")
    if reward == "two_scale":
        return (1.0 - REWARD_NARROW_WEIGHT) * wide + REWARD_NARROW_WEIGHT * narrow
    if running_rms_m is None:
        raise ParameterError("running_rms_m", "is required by the reward 'running_rms' (a running RMS in m, >= 0)")
    rms = np.asarray(running_rms_m, dtype=float)
    if not np.all(rms >= 0.0):
        raise ParameterError("running_rms_m", f"must be >= 0 m, got {running_rms_m!r}")
    of_rms = _tolerance(rms, 0.0, REWARD_RMS_MARGIN_M, "gaussian")
    now_weight = REWARD_NARROW_WEIGHT - REWARD_RMS_WEIGHT
    return (1.0 - REWARD_NARROW_WEIGHT) * wide + now_weight * narrow + REWARD_RMS_WEIGHT * of_rms


def pressure_rate_factor(rate_pa_per_s: float, weight: float) -> float:
    """``1 - weight * (1 - tolerance(|dP/dt|, margin=PRESSURE_RATE_MARGIN_PA_PER_S))``, in [1 - weight, 1].

    Parameters
    ----------
    rate_pa_per_s : float
        The applied command's change over the control step, per second [Pa/s].
    weight : float
        The penalty's weight, in [0, 1] (0: the factor is 1).
    """
    if weight == 0.0:
        return 1.0
    calm = _tolerance(abs(rate_pa_per_s), 0.0, PRESSURE_RATE_MARGIN_PA_PER_S, "gaussian")
    return 1.0 - weight * (1.0 - float(calm))
