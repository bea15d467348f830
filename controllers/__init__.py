"""Pneumatic-muscle controllers: pure Python, no MuJoCo.

Each maps (time, measured state, reference) to a commanded gauge pressure [Pa] once per
control period; see :class:`Controller` for the calling protocol (``compute`` then
``notify_applied``) and :mod:`controllers.ndobc` for the observer's exact timing.
"""

from __future__ import annotations

from .adrc import ADRC, ADRC_GAINS
from .base import DEFAULT_PRESSURE_LIMITS_PA, Controller
from .constant import ConstantPressure
from .ndobc import NDOBC, eq25_zdot
from .pid import PID
from .presets import CONTROLLER_KINDS, NDOBC_PRESETS, PID_GAINS, check_controller, make_controller

__all__ = [
    "ADRC",
    "ADRC_GAINS",
    "CONTROLLER_KINDS",
    "DEFAULT_PRESSURE_LIMITS_PA",
    "NDOBC",
    "NDOBC_PRESETS",
    "PID",
    "PID_GAINS",
    "ConstantPressure",
    "Controller",
    "check_controller",
    "eq25_zdot",
    "make_controller",
]
