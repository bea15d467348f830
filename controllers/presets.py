"""Named gain sets and a factory for every controller of the comparison.

``paper``
    The seed's gains ``K = 700 N*s/m``, ``Kp = 500 N/m``. The seed gives no observer gains;
    we use ``c1 = 10 N/m``, ``c2 = 60 N*s/m`` (observer time constant ``M/c2`` = 13.8 ms). These
    gains are unstable under a 100 Hz zero-order hold (their continuous closed-loop poles are
    -21 and -886 rad/s) and stable at 1 kHz: see :mod:`pm_mujoco.stability`.
``100hz``
    Gains designed for a 100 Hz zero-order hold by ``scripts/design_100hz_preset.py`` with the
    procedure of :mod:`pm_mujoco.tuning` (stable on all 64 corners with a margin, then the
    best worst-case sine RMS over C/C1/C2, then verified by rollouts with friction on all 64
    corners, sine and step, with the safety stop checked at every physics step). Found under
    the radius limit 0.80 (worst corner radius 0.7999). The gains before that safety stop
    (Kp = 775.410, K = 110.454, c2 = 75.5571) reach 49.75 mm inside a hold on the corner
    ``F0- F1- K0+ K1- B0- B1+`` during the sine's start transient, 0.25 mm from the end
    stop, and are rejected now.
``PID_GAINS``
    PID gains from ``scripts/tune_pid.py``, the same procedure (found under the limit 0.95).
"""

from __future__ import annotations

from pm_mujoco.params import MuscleParams, check_finite, check_range

from .base import Controller
from .constant import ConstantPressure
from .ndobc import NDOBC
from .pid import PID

__all__ = ["CONTROLLER_KINDS", "NDOBC_PRESETS", "PID_GAINS", "make_controller"]

#: NDOBC gains: Kp [N/m], K [N*s/m], c1 [N/m], c2 [N*s/m].
NDOBC_PRESETS: dict[str, dict[str, float]] = {
    "paper": {"Kp": 500.0, "K": 700.0, "c1": 10.0, "c2": 60.0},
    "100hz": {"Kp": 760.248, "K": 110.461, "c1": 10.0, "c2": 75.6224},
}

#: PID gains kp [Pa/m], ki [Pa/(m*s)], kd [Pa*s/m], tuned for 100 Hz.
PID_GAINS: dict[str, float] = {"kp": 5.01208e6, "ki": 3.92752e8, "kd": 5.73581e4}

#: Controller kinds known to :func:`make_controller`.
CONTROLLER_KINDS = ("ndobc", "ndobc-no-observer", "pid", "constant", "adrc")


def make_controller(
    kind: str,
    *,
    preset: str = "100hz",
    control_rate_hz: float = 100.0,
    model: MuscleParams | None = None,
    pressure_limits_pa: tuple[float, float] = (0.0, 6.0e5),
    gains: dict[str, float] | None = None,
) -> Controller:
    """Build a controller by name.

    Parameters
    ----------
    kind : {"ndobc", "ndobc-no-observer", "pid", "constant", "adrc"}
        ``constant`` holds the pressure that balances gravity at ``x = 0`` on ``model``;
        ``adrc`` is pyadrc's discrete ADRC (:mod:`controllers.adrc`, gains ``ADRC_GAINS``).
    preset : {"paper", "100hz"}
        NDOBC gain set (ignored by the others).
    control_rate_hz : float
        Controller rate [Hz]; sets ``dt_s``.
    model : MuscleParams, optional
        The controller's model of the muscle (default set C).
    pressure_limits_pa : (float, float)
        Output limits [Pa]; should equal the plant's supply limits.
    gains : dict, optional
        Overrides: NDOBC ``Kp``, ``K``, ``c1``, ``c2``; PID ``kp``, ``ki``, ``kd``; ADRC
        ``w_cl``, ``k_eso``, ``b0``.

    Raises
    ------
    ValueError
        Unknown kind, preset or gain name.
    """
    if kind not in CONTROLLER_KINDS:
        raise ValueError(f"Parameter `kind`: must be one of {', '.join(CONTROLLER_KINDS)}, got {kind!r}")
    rate = check_range("control_rate_hz", control_rate_hz, 0.0, 1.0e4, low_open=True, unit="Hz")
    dt = 1.0 / rate
    model = model or MuscleParams()
    gains = dict(gains or {})
    if kind in ("ndobc", "ndobc-no-observer"):
        if preset not in NDOBC_PRESETS:
            raise ValueError(f"Parameter `preset`: must be one of {', '.join(NDOBC_PRESETS)}, got {preset!r}")
        values = _merge(NDOBC_PRESETS[preset], gains, "NDOBC")
        observer = kind == "ndobc"
        name = f"NDOBC ({preset})" if observer else f"NDOBC without observer ({preset})"
        return NDOBC(model, dt_s=dt, use_observer=observer, pressure_limits_pa=pressure_limits_pa, name=name, **values)
    if kind == "pid":
        values = _merge(PID_GAINS, gains, "PID")
        return PID(dt_s=dt, pressure_limits_pa=pressure_limits_pa, model=model, name="PID", **values)
    if kind == "adrc":
        from .adrc import ADRC, ADRC_GAINS

        values = _merge(ADRC_GAINS, gains, "ADRC")
        return ADRC(dt_s=dt, pressure_limits_pa=pressure_limits_pa, model=model, name="ADRC", **values)
    if gains:
        raise ValueError("Parameter `gains`: the constant controller takes no gains")
    return ConstantPressure.holding(model, dt_s=dt, pressure_limits_pa=pressure_limits_pa, name="constant")


def _merge(base: dict[str, float], overrides: dict[str, float], label: str) -> dict[str, float]:
    unknown = set(overrides) - set(base)
    if unknown:
        raise ValueError(f"Parameter `gains`: unknown {label} gain(s) {sorted(unknown)}; expected {sorted(base)}")
    return {**base, **{k: check_finite(k, v) for k, v in overrides.items()}}
