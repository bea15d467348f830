"""Gains that searches gave and the project shipped before the design replaced them: on set C,
``100hz``, ``PID_GAINS`` and ``ADRC_GAINS``, and the rig NDOBC preset (imported by the tests that
compare with them or were recorded with them), and the rig PID preset."""

from __future__ import annotations

from controllers.presets import RIG_PRESETS

__all__ = ["FORMER_RIG_NDOBC_GAINS", "FORMER_RIG_PID_GAINS", "SEARCHED_GAINS"]

#: NDOBC ``Kp`` [N/m], ``K`` [N*s/m], ``c1`` [N/m], ``c2`` [N*s/m]; PID ``kp`` [Pa/m], ``ki`` [Pa/(m*s)],
#: ``kd`` [Pa*s/m]; ADRC ``w_cl`` [rad/s], ``k_eso`` [1], ``b0`` [(m/s^2)/Pa].
SEARCHED_GAINS: dict[str, dict[str, float]] = {
    "ndobc": {"Kp": 760.248, "K": 110.461, "c1": 10.0, "c2": 75.6224},
    "pid": {"kp": 5.01208e6, "ki": 3.92752e8, "kd": 5.73581e4},
    "adrc": {"w_cl": 71.1608, "k_eso": 3.95406, "b0": 2.35506e-3},
}

#: The rig NDOBC preset before the estimator's stiffness term: the search's gains (still the preset's)
#: with the term off. The slow-mode and stiffness-term studies compare with it.
FORMER_RIG_NDOBC_GAINS = {**RIG_PRESETS["ndobc"], "stiffness_rate": 0.0}

#: The rig PID preset the search gave (``scripts/design_rig_presets.py --robust``) before the rig design
#: with the estimator's stiffness term replaced it; its estimator had no term.
FORMER_RIG_PID_GAINS = {
    "kp": 1.7359e6,
    "ki": 4.6859e7,
    "kd": 1.7761e4,
    "bandwidth_rad_s": 161.0,
    "disturbance_bandwidth_rad_s": 268.09,
    "valve_compensation": 0.5008,
    "start_blend_s": 0.3,
    "stiffness_rate": 0.0,
}
