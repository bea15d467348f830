"""Named gain sets and a factory for every controller of the comparison.

``paper``
    The seed's gains ``K = 700 N*s/m``, ``Kp = 500 N/m``. The seed gives no observer gains;
    we use ``c1 = 10 N/m``, ``c2 = 60 N*s/m`` (observer time constant ``M/c2`` = 13.8 ms). These
    gains are unstable under a 100 Hz zero-order hold (their continuous closed-loop poles are
    -21 and -886 rad/s) and stable at 1 kHz: see :mod:`pm_mujoco.design.stability`.
``100hz``
    Gains designed for a 100 Hz zero-order hold: exactly what ``pm-mujoco tune --controller ndobc``
    writes to ``gains.json`` on its defaults (model C, ideal loop, ``--method design``: pole placement
    on the sampled loop and a small bandwidth sweep, :mod:`pm_mujoco.design.gain_design`; the sweep's
    choice is ``w`` = 225 rad/s, damping 0.42, observer 250 rad/s). Worst spectral radius 0.7993 over
    the 64 corners of the +-10 % box (limit 0.80), then the best worst-case sine RMS over C/C1/C2,
    verified by rollouts with friction on all 64 corners, sine and step, with the safety stop
    checked at every physics step (tests/test_gain_design.py pins the preset to the command's
    output to the bit).
``PID_GAINS``
    PID gains, exactly what ``pm-mujoco tune --controller pid`` writes on its defaults (the same
    design; ``w`` = 140 rad/s, damping 0.25, integral pole 70 rad/s; worst radius 0.9476, limit 0.95).
    ``pid`` puts them around the inverse-model feedforward NDOBC has (the fair comparison);
    ``pid-plain`` around a constant holding-pressure bias (the first version's PID). About a constant
    reference the two laws are the same, so the design places the same poles for both, and
    ``pm-mujoco tune --controller pid-plain`` (ranking by its own cost) writes the same gains.
``rig``
    Gains for the rig profile (:data:`pm_mujoco.core.rig_profile.RIG`): each controller behind the
    estimator of :mod:`controllers.estimator` (:class:`controllers.estimated.Estimated`), with
    the rig's delay and valve lag known to it. NDOBC evaluates eq. 24's ``H1`` on the
    reference and takes the estimator's disturbance estimate; the PIDs take the estimator's
    position and velocity only (``pid-plain`` on the rig uses the ``pid`` rig gains). The rig PID's
    gains are what ``pm-mujoco tune --controller pid --rig`` designs on model C
    (:mod:`pm_mujoco.design.rig_design`), with and without ``--friction-comp``: they meet the radius
    margin and pass the verification on the +-10 % box. The rig NDOBC's are the result of a
    Nelder-Mead search on the worst 64-corner sine RMS on the rig with no safety stop allowed on any
    corner (sine and step; ``scripts/design_rig_presets.py --robust``), then refined on the sine
    over C, C1 and C2 while keeping every corner free of safety stops, with a 0.5 s soft start
    (0.3 s let the hardest corner dip into the lower end stop; the PIDs keep 0.3 s). Both
    estimators have the stiffness term (``stiffness_rate``, :mod:`controllers.estimator`): with
    friction in the model it takes the NDOBC's worst +-10 % corner from 2.01 mm and a safety stop
    to 0.24 mm. With friction in
    the controller's model the rig NDOBC takes :data:`RIG_FRICTION_PRESETS` instead: the gains
    ``pm-mujoco tune --controller ndobc --rig --friction-comp`` designs
    (:mod:`pm_mujoco.design.rig_design`), which meet the radius margin on that box. Without a
    friction model those gains track C1 at 0.1547 mm, above the rig's 0.15 mm floor, and the searched
    gains at 0.1463 mm (the designs measured around them are in the docstring of
    :mod:`pm_mujoco.design.rig_design`), so the searched gains stay the preset there.
``ADRC_RIG_GAINS``
    ADRC's ``rig`` preset (it measures the position only and has no estimator in front): the
    best point of the fixed grid of ``scripts/design_adrc_rig.py`` (``w_cl`` 12-60 rad/s,
    ``k_eso`` 2-6, ``b0`` = 2.35506e-3 (m/s^2)/Pa) with no safety stop on C, C1, C2, sine and step,
    on the rig with the seed's and with the realistic physics, ranked by the worst sine RMS. Every
    ``w_cl`` from 50 rad/s up stops; ``ADRC_GAINS`` (70 rad/s) do too. The preset tracks the
    sine poorly (4.3 mm worst RMS: pyadrc takes no reference derivatives and 40 rad/s is all
    the delay and the lag leave); it is the rig's survival design, not a tuned one.
"""

from __future__ import annotations

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.friction import FrictionModel, as_friction_model
from pm_mujoco.core.params import MuscleParams, check_finite, check_range

from .base import Controller
from .constant import ConstantPressure
from .estimated import Estimated
from .names import CONTROLLER_KINDS
from .ndobc import NDOBC
from .pid import PID
from .plugin import is_plugin_spec, load_factory, make_plugin

__all__ = [
    "ADRC_RIG_GAINS",
    "CONTROLLER_KINDS",
    "FRICTION_KINDS",
    "NDOBC_PRESETS",
    "PID_GAINS",
    "PRESETS",
    "RIG_FRICTION_PRESETS",
    "RIG_PRESETS",
    "check_controller",
    "make_controller",
    "rig_gains",
]

#: NDOBC gains: Kp [N/m], K [N*s/m], c1 [N/m], c2 [N*s/m].
NDOBC_PRESETS: dict[str, dict[str, float]] = {
    "paper": {"Kp": 500.0, "K": 700.0, "c1": 10.0, "c2": 60.0},
    # pm-mujoco tune --controller ndobc (model C, ideal loop, the design): its gains.json to the bit
    "100hz": {"Kp": 1449.691885482481, "K": 109.36913819817862, "c1": 10.0, "c2": 70.86242702622317},
}

#: PID gains kp [Pa/m], ki [Pa/(m*s)], kd [Pa*s/m] for 100 Hz: what ``pm-mujoco tune --controller pid``
#: (and ``--controller pid-plain``) writes to gains.json on model C, to the bit.
PID_GAINS: dict[str, float] = {"kp": 5516363.938862542, "ki": 389418600.63663435, "kd": 56324.83915397169}

#: Rig presets: the inner law's gains plus the estimator's bandwidths [rad/s], the share of the
#: valve-lag lead and the soft-start time [s] (:class:`controllers.estimated.Estimated`).
RIG_PRESETS: dict[str, dict[str, float]] = {
    "ndobc": {
        "Kp": 2650.0,
        "K": 66.265,
        "bandwidth_rad_s": 150.612,
        "disturbance_bandwidth_rad_s": 163.58,
        "valve_compensation": 0.48739,
        "start_blend_s": 0.5,
        "stiffness_rate": 1.0e4,
    },
    # pm-mujoco tune --controller pid --rig (model C, the rig design; with --friction-comp too):
    # its gains.json to the bit
    "pid": {
        "kp": 1422657.4277683145,
        "ki": 57518581.83839763,
        "kd": 33683.81144239465,
        "bandwidth_rad_s": 250.0,
        "disturbance_bandwidth_rad_s": 160.0,
        "valve_compensation": 0.6075269605956133,
        "start_blend_s": 0.3,
        "stiffness_rate": 100000.0,
    },
}

#: The rig NDOBC's gains with friction in the controller's model (``friction`` given to
#: :func:`make_controller`): exactly what ``pm-mujoco tune --controller ndobc --rig --friction-comp``
#: writes to gains.json on model C (the rig design, :mod:`pm_mujoco.design.rig_design`), to the bit
#: (tests/test_rig_design.py). The rig PID keeps :data:`RIG_PRESETS`' gains with friction too: its
#: design is the same with and without a friction model.
RIG_FRICTION_PRESETS: dict[str, dict[str, float]] = {
    "ndobc": {
        "Kp": 1457.9819909063624,
        "K": 58.383375358139965,
        "bandwidth_rad_s": 150.0,
        "disturbance_bandwidth_rad_s": 250.0,
        "valve_compensation": 0.6622234818833043,
        "start_blend_s": 0.5,
        "stiffness_rate": 10000.0,
    },
}

#: ADRC's ``rig`` preset: w_cl [rad/s], k_eso [1], b0 [(m/s^2)/Pa] (``scripts/design_adrc_rig.py``).
ADRC_RIG_GAINS: dict[str, float] = {"w_cl": 40.0, "k_eso": 6.0, "b0": 2.35506e-3}

#: Preset names (``rig`` puts NDOBC and the PIDs behind the rig estimator and gives ADRC
#: :data:`ADRC_RIG_GAINS`; ADRC measures the position only and has no estimator in front).
PRESETS = ("paper", "100hz", "rig")

#: The kinds whose model takes a friction model (``friction`` of :func:`make_controller`); the others
#: (``pid-plain``: a constant bias; ``constant``; ``adrc``: no muscle model) have no model along the reference.
FRICTION_KINDS = ("ndobc", "ndobc-no-observer", "pid")

#: The rig gains that configure the estimator (:class:`controllers.estimated.Estimated`), not the law;
#: ``stiffness_rate`` [1/(m^2*s)] is the estimator's stiffness term (0: none).
_ESTIMATOR_KEYS = (
    "bandwidth_rad_s",
    "disturbance_bandwidth_rad_s",
    "valve_compensation",
    "start_blend_s",
    "stiffness_rate",
)


def make_controller(
    kind: str,
    *,
    preset: str = "100hz",
    control_rate_hz: float = 100.0,
    model: MuscleParams | None = None,
    pressure_limits_pa: tuple[float, float] = (0.0, 6.0e5),
    gains: dict[str, float] | None = None,
    rig=None,
    friction: FrictionModel | bool | None = None,
    name: str | None = None,
    gains_source: str | None = None,
) -> Controller:
    """Build a controller by name: the one factory of every controller the package runs.

    Parameters
    ----------
    kind : {"ndobc", "ndobc-no-observer", "pid", "pid-plain", "constant", "adrc"} or str
        ``pid`` has the inverse-model feedforward, ``pid-plain`` a constant bias. A spec
        ``FILE.py:FACTORY`` or ``package.module:FACTORY`` builds a plug-in
        (:mod:`controllers.plugin`; ``preset`` does not apply, ``gains`` are its
        ``TUNABLE_GAINS``).
        ``constant`` holds the pressure that balances gravity at ``x = 0`` on ``model``;
        ``adrc`` is pyadrc's discrete ADRC (:mod:`controllers.adrc`, gains ``ADRC_GAINS``; ``ADRC_RIG_GAINS``
        with the ``rig`` preset).
    preset : {"paper", "100hz", "rig"}
        Gain set. ``paper`` and ``100hz`` choose the NDOBC gains (the PIDs have one set,
        :data:`PID_GAINS`); ``rig`` builds the controller behind the rig estimator with
        :func:`rig_gains` (:data:`RIG_PRESETS`, or :data:`RIG_FRICTION_PRESETS` with ``friction``).
    control_rate_hz : float
        Controller rate [Hz]; sets ``dt_s``.
    model : MuscleParams, optional
        The controller's model of the muscle (default set C).
    pressure_limits_pa : (float, float)
        Output limits [Pa]; should equal the plant's supply limits.
    gains : dict, optional
        Overrides: NDOBC ``Kp``, ``K``, ``c1``, ``c2``; PID ``kp``, ``ki``, ``kd``; ADRC
        ``w_cl``, ``k_eso``, ``b0``; with the
        ``rig`` preset also the estimator's keys of :data:`RIG_PRESETS`.
    rig : pm_mujoco.core.rig_profile.Rig, optional
        The rig the ``rig`` preset is built for: its delay and valve lag are known to the
        estimator. Default :data:`pm_mujoco.core.rig_profile.RIG`. Ignored by the other presets.
    friction : FrictionModel or bool, optional
        Friction in the controller's model (:mod:`pm_mujoco.core.friction`): ``Fc*tanh(xrd/v_s) +
        c*xrd`` along the reference, in NDOBC's ``H0`` and the fair PID's feedforward. ``True``
        takes set C's plant friction (2 N, 5 N*s/m) with ``v_s`` = 1 mm/s; ``None``/``False``
        (default): none, the paper's controllers. Only for :data:`FRICTION_KINDS`. The default
        name then ends in ``" + friction model"``.
    name : str, optional
        The controller's name (default e.g. ``"NDOBC (100hz)"``, ``"PID"``, ``"NDOBC (rig)"``).
    gains_source : str, optional
        Where ``gains`` come from (e.g. ``"gains file"``, a file's name). Without ``name``, the
        default name then gives it in place of the preset: ``"NDOBC (gains file)"``.

    Raises
    ------
    ValueError
        Unknown kind, preset or gain name; a friction model for a kind without a model.
    """
    controller = _build(kind, preset, control_rate_hz, model, pressure_limits_pa, gains, rig, name, friction)
    if name is None and gains_source is not None:
        controller.name = f"{controller.name.split(' (')[0]} ({gains_source})" + _suffix(
            getattr(controller, "friction", None)
        )
    return controller


def _build(kind, preset, control_rate_hz, model, pressure_limits_pa, gains, rig, name, friction) -> Controller:
    """:func:`make_controller` but for ``gains_source``."""
    friction = _friction(friction, kind)
    if is_plugin_spec(kind):
        rate = check_range("control_rate_hz", control_rate_hz, 0.0, 1.0e4, low_open=True, unit="Hz")
        controller = make_plugin(
            kind, gains, dt_s=1.0 / rate, model=model or MuscleParams(), pressure_limits_pa=pressure_limits_pa, rig=rig
        )
        if name is not None:
            controller.name = name
        return controller
    if kind not in CONTROLLER_KINDS:
        raise ParameterError("kind", f"must be one of {', '.join(CONTROLLER_KINDS)} or FILE.py:FACTORY, got {kind!r}")
    rate = check_range("control_rate_hz", control_rate_hz, 0.0, 1.0e4, low_open=True, unit="Hz")
    dt = 1.0 / rate
    model = model or MuscleParams()
    gains = dict(gains or {})
    if preset not in PRESETS:
        raise ParameterError("preset", f"must be one of {', '.join(PRESETS)}, got {preset!r}")
    if preset == "rig" and kind not in ("constant", "adrc"):
        return _rig_controller(kind, dt, model, pressure_limits_pa, gains, rig, name, friction)
    if kind in ("ndobc", "ndobc-no-observer"):
        if preset not in NDOBC_PRESETS:
            raise ParameterError("preset", f"must be one of {', '.join(NDOBC_PRESETS)}, got {preset!r}")
        values = _merge(NDOBC_PRESETS[preset], gains, "NDOBC")
        observer = kind == "ndobc"
        if name is None:
            name = (f"NDOBC ({preset})" if observer else f"NDOBC without observer ({preset})") + _suffix(friction)
        return NDOBC(
            model,
            dt_s=dt,
            use_observer=observer,
            pressure_limits_pa=pressure_limits_pa,
            friction=friction,
            name=name,
            **values,
        )
    if kind in ("pid", "pid-plain"):
        values = _merge(PID_GAINS, gains, "PID")
        feedforward, default = ("model", "PID" + _suffix(friction)) if kind == "pid" else ("constant", "PID plain")
        return PID(
            dt_s=dt,
            pressure_limits_pa=pressure_limits_pa,
            model=model,
            feedforward=feedforward,
            friction=friction,
            name=name or default,
            **values,
        )
    if kind == "adrc":
        from .adrc import ADRC, ADRC_GAINS

        values = _merge(ADRC_RIG_GAINS if preset == "rig" else ADRC_GAINS, gains, "ADRC")
        return ADRC(dt_s=dt, pressure_limits_pa=pressure_limits_pa, model=model, name=name or "ADRC", **values)
    if gains:
        raise ParameterError("gains", "the constant controller takes no gains")
    return ConstantPressure.holding(model, dt_s=dt, pressure_limits_pa=pressure_limits_pa, name=name or "constant")


def _suffix(friction: FrictionModel | None) -> str:
    """What a default controller name gets with a friction model."""
    return "" if friction is None else " + friction model"


def _friction(friction, kind: str) -> FrictionModel | None:
    """``make_controller``'s ``friction`` as a :class:`FrictionModel` or None (checked against ``kind``)."""
    if not isinstance(friction, (bool, FrictionModel)) and friction is not None:
        raise ParameterError("friction", f"must be a FrictionModel, a bool or None, got {friction!r}")
    friction = as_friction_model(friction)
    if friction is None:
        return None
    if kind not in FRICTION_KINDS:
        raise ParameterError(
            "friction",
            f"only for {', '.join(FRICTION_KINDS)} (controllers with a model along the reference), not {kind!r}",
        )
    return friction


def _rig_controller(kind, dt, model, limits, gains, rig, name=None, friction=None) -> Estimated:
    """``kind`` behind the rig estimator, with :func:`rig_gains` (see :func:`make_controller`)."""
    from pm_mujoco.core.rig_profile import RIG, Rig

    rig = RIG if rig is None else rig
    if not isinstance(rig, Rig):
        raise ParameterError("rig", f"must be a pm_mujoco.core.rig_profile.Rig or None, got {rig!r}")
    family = _rig_family(kind)
    values = _merge(rig_gains(kind, friction=friction is not None), gains, f"rig {family.upper()}")
    estimator = {key: values.pop(key) for key in _ESTIMATOR_KEYS if key in values}
    if family == "ndobc":
        observer = kind == "ndobc"
        inner = NDOBC(
            model,
            dt_s=dt,
            use_observer=False,
            h1_at_reference=True,
            pressure_limits_pa=limits,
            friction=friction,
            **values,
        )
        default = "NDOBC (rig)" if observer else "NDOBC without observer (rig)"
    else:
        feedforward = "model" if kind == "pid" else "constant"
        inner = PID(
            dt_s=dt, pressure_limits_pa=limits, model=model, feedforward=feedforward, friction=friction, **values
        )
        default = "PID (rig)" if kind == "pid" else "PID plain (rig)"
        observer = False
    return Estimated(
        inner,
        delay_samples=rig.delay_samples,
        valve_time_constant_s=rig.valve_time_constant_s,
        use_disturbance=observer,
        name=name or default + _suffix(friction),
        **estimator,
    )


def rig_gains(kind: str, *, friction: bool = False) -> dict[str, float]:
    """The ``rig`` preset's gains of ``kind`` (a copy): :data:`RIG_FRICTION_PRESETS` where it has the
    kind and ``friction`` (friction in the controller's model) is set, else :data:`RIG_PRESETS`.

    Parameters
    ----------
    kind : {"ndobc", "ndobc-no-observer", "pid", "pid-plain"}
        The NDOBC kinds share the NDOBC gains, the PIDs the PID gains.
    friction : bool
        Whether the controller has a friction model.

    Raises
    ------
    ValueError
        A kind without a rig estimator (``constant``, ``adrc``, a plug-in).
    """
    family = _rig_family(kind)
    table = RIG_FRICTION_PRESETS if friction and family in RIG_FRICTION_PRESETS else RIG_PRESETS
    return dict(table[family])


#: The kinds with a rig estimator in front (:func:`rig_gains`).
_RIG_KINDS = ("ndobc", "ndobc-no-observer", "pid", "pid-plain")


def _rig_family(kind: str) -> str:
    """``"ndobc"`` or ``"pid"``: whose rig gains ``kind`` runs (the NDOBC kinds share one set, the PIDs one)."""
    if kind not in _RIG_KINDS:
        raise ParameterError("kind", f"must be one of {', '.join(_RIG_KINDS)}, got {kind!r}")
    return "ndobc" if kind.startswith("ndobc") else "pid"


def _merge(base: dict[str, float], overrides: dict[str, float], label: str) -> dict[str, float]:
    unknown = set(overrides) - set(base)
    if unknown:
        raise ParameterError("gains", f"unknown {label} gain(s) {sorted(unknown)}; expected {sorted(base)}")
    return {**base, **{k: check_finite(k, v) for k, v in overrides.items()}}


def check_controller(kind: str, name: str = "controller") -> str:
    """``kind`` if it is a built-in kind or a loadable plug-in spec; else one line naming ``name``.

    A plug-in's file or module is imported and its factory looked up (not called), so a bad
    spec fails before any work is done.

    Raises
    ------
    ValueError
        :class:`~controllers.plugin.PluginError` for a bad plug-in spec, a
        :class:`~pm_mujoco.core.errors.ParameterError` for an unknown kind.
    """
    if is_plugin_spec(kind):
        load_factory(kind)
        return kind
    if kind not in CONTROLLER_KINDS:
        raise ParameterError(name, f"must be one of {', '.join(CONTROLLER_KINDS)} or FILE.py:FACTORY, got {kind!r}")
    return kind
