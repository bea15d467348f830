"""Gains files: the ``gains.json`` that ``pm-mujoco tune`` writes and ``--gains FILE`` reads.

A gains file is one JSON object::

    {
      "format": "pm-mujoco gains",
      "version": 1,
      "controller": "ndobc",                       # or "pid", "pid-plain", "adrc"
      "gains": {"Kp": 1449.7, "K": 109.4, "c1": 10.0, "c2": 70.9},
      "units": {"Kp": "N/m", "K": "N*s/m", "c1": "N/m", "c2": "N*s/m"},
      "control_rate_hz": 100.0,                    # the rate the gains were tuned for [Hz]
      "model": {"name": "C", "muscle": {"F0": ..., "F1": ..., ...}},   # the controller's model
      "verdict": "meets the margin",               # or "best effort" (tune found no passing candidate)
      "radius_limit": 0.8,                         # what the tuning found (informative)
      "tuning": {...},
      "rig": {...},                                # only for gains tuned on a rig profile
      "friction": {"coulomb_n": 2.0, "viscous_ns_per_m": 5.0, "width_m_per_s": 0.001}
                                                   # only for gains tuned with friction in the model
    }

The keys read are ``format``, ``version``, ``controller``, ``gains`` (exactly the gain
names of that controller, each a finite number > 0), ``control_rate_hz`` (> 0) and
``model`` (``name`` and ``muscle``, the fields of :class:`~pm_mujoco.core.params.MuscleParams`);
``units`` must match the controller's units when present. Gains tuned on a rig profile
(``pm-mujoco tune --rig``) carry ``rig`` (the fields of :class:`~pm_mujoco.core.rig_profile.Rig`) and
the estimator's keys :data:`RIG_GAIN_UNITS` next to the law's gains (and the estimator's
``stiffness_rate`` >= 0, :data:`RIG_OPTIONAL_GAINS`: 0 where a file lacks it): they build the
controller's ``rig`` variant, and are refused for a run on another profile, as an ideal-loop
file is refused on a rig (:func:`check_gains_match`). Every problem raises a
``ValueError`` naming the file and the key (the CLI exits 2 with that line). A file of
controller ``ndobc`` serves the kinds ``ndobc`` and ``ndobc-no-observer``; ``pid`` serves
``pid``.

Gains tuned with friction in the controller's model (``--friction-comp``,
:mod:`pm_mujoco.core.friction`) carry ``friction``, the fields of
:class:`~pm_mujoco.core.friction.FrictionModel`; a file without the key was tuned without it.
Either way the run must use the same (:func:`check_gains_match`): the friction is part of the
model the gains were designed for.

``verdict`` (optional; ``pm-mujoco tune`` writes it) is ``"meets the margin"`` or ``"best
effort"``: the gains passed the tuning's verification, or no candidate did and these are the
best found (:attr:`GainsFile.best_effort`; ``rollout --gains`` uses them with a warning on
stderr). A file without it is read as meeting the margin (files of older versions).

Gains numbers are written with Python's shortest round-trip repr, so a file read back
gives the tuned floats to the bit.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from controllers.plugin import is_plugin_spec, tunable_gains
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.friction import FrictionModel, friction_model
from pm_mujoco.core.params import MuscleParams

__all__ = [
    "BEST_EFFORT",
    "GAINS_FORMAT",
    "GAINS_VERSION",
    "GAIN_UNITS",
    "RIG_GAIN_UNITS",
    "RIG_OPTIONAL_GAINS",
    "GainsFile",
    "check_gains_files",
    "check_gains_match",
    "gain_units",
    "gains_document",
    "gains_for_kind",
    "load_gains",
    "load_gains_files",
    "write_gains",
]

GAINS_FORMAT = "pm-mujoco gains"
#: The ``verdict`` of a gains file whose tuning met no margin, and the one of one that did.
BEST_EFFORT = "best effort"
_VERDICTS = ("meets the margin", BEST_EFFORT)
GAINS_VERSION = 1

#: The gains of each tunable controller and their units (the keys of ``NDOBC_PRESETS`` / ``PID_GAINS``).
GAIN_UNITS: dict[str, dict[str, str]] = {
    "ndobc": {"Kp": "N/m", "K": "N*s/m", "c1": "N/m", "c2": "N*s/m"},
    "pid": {"kp": "Pa/m", "ki": "Pa/(m*s)", "kd": "Pa*s/m"},
    "pid-plain": {"kp": "Pa/m", "ki": "Pa/(m*s)", "kd": "Pa*s/m"},
    "adrc": {"w_cl": "rad/s", "k_eso": "1", "b0": "(m/s^2)/Pa"},
}

#: The estimator's keys of a rig variant (``controllers.presets.RIG_PRESETS``) and their units.
RIG_GAIN_UNITS: dict[str, str] = {
    "bandwidth_rad_s": "rad/s",
    "disturbance_bandwidth_rad_s": "rad/s",
    "valve_compensation": "1",
    "start_blend_s": "s",
}

#: The law's gains of each rig variant (the NDOBC's observer gains c1, c2 are the estimator's
#: there): with :data:`RIG_GAIN_UNITS`, the keys of ``controllers.presets.RIG_PRESETS``.
_RIG_LAW_GAINS = {"ndobc": ("Kp", "K"), "pid": ("kp", "ki", "kd")}

#: Rig keys a file may lack, with their units, and the value a file without them means: the rig
#: estimator's stiffness term (``controllers.estimator``; 0, none, in files from before it).
RIG_OPTIONAL_GAINS: dict[str, dict[str, tuple[str, float]]] = {
    kind: {"stiffness_rate": ("1/(m^2*s)", 0.0)} for kind in ("ndobc", "pid")
}

#: make_controller kinds served by a file of each controller.
_KINDS = {"ndobc": ("ndobc", "ndobc-no-observer"), "pid": ("pid",), "pid-plain": ("pid-plain",), "adrc": ("adrc",)}


@dataclass(frozen=True)
class GainsFile:
    """A validated gains file.

    Attributes
    ----------
    path : Path
    controller : str
        ``"ndobc"``, ``"pid"``, ``"pid-plain"`` or ``"adrc"``.
    gains : dict of str to float
        In the units of :data:`GAIN_UNITS`.
    control_rate_hz : float
        The control rate the gains were tuned for [Hz].
    model_name : str
        The model's name (``"C"``, ``"C1"``, ``"C2"`` or a muscle file).
    model : MuscleParams
        The controller's model the gains were tuned with.
    rig : pm_mujoco.core.rig_profile.Rig or None
        The rig profile the gains were tuned on (``None``: the ideal loop).
    friction : FrictionModel or None
        The friction in the controller's model the gains were tuned with (``None``: none).
    best_effort : bool
        The file's ``verdict`` is ``"best effort"``: the tuning found no candidate that met the margin.
    """

    path: Path
    controller: str
    gains: dict[str, float]
    control_rate_hz: float
    model_name: str
    model: MuscleParams
    rig: object = None
    friction: FrictionModel | None = None
    best_effort: bool = False

    def best_effort_warning(self) -> str:
        """The one warning line for a best-effort file (``""`` for one that met the margin)."""
        if not self.best_effort:
            return ""
        return (
            f"warning: {str(self.path)!r} holds best-effort gains: their tuning found no candidate that met the "
            "margin on every corner (its report.md lists the failing corners)"
        )

    def kinds(self) -> tuple[str, ...]:
        """The make_controller kinds these gains serve."""
        return _KINDS.get(self.controller, (self.controller,))  # a plug-in serves itself


def gains_document(
    controller: str,
    gains: dict[str, float],
    *,
    control_rate_hz: float,
    model_name: str,
    model: MuscleParams,
    friction: FrictionModel | None = None,
    extra: dict | None = None,
    rig=None,
) -> dict:
    """The JSON object of a gains file (see the module docstring); ``extra`` keys are appended.

    With ``rig`` (a :class:`~pm_mujoco.core.rig_profile.Rig`) the gains also hold :data:`RIG_GAIN_UNITS`
    and the document the profile; with ``friction`` (the model's friction) the document holds it.
    """
    if controller not in GAIN_UNITS and not is_plugin_spec(controller):
        raise ParameterError("controller", f"must be one of {', '.join(GAIN_UNITS)}, got {controller!r}")
    rig = None if rig is None or rig.is_ideal else rig  # the ideal loop: no `rig` section
    units = gain_units(controller, rig is not None)
    return {
        "format": GAINS_FORMAT,
        "version": GAINS_VERSION,
        "controller": controller,
        "gains": {name: float(gains[name]) for name in units},
        "units": dict(units),
        "control_rate_hz": float(control_rate_hz),
        "model": {"name": model_name, "muscle": dataclasses.asdict(model)},
        **(extra or {}),
        **({"rig": rig.as_dict()} if rig is not None else {}),
        **({"friction": friction.to_dict()} if friction is not None else {}),
    }


def gain_units(controller: str, on_rig: bool = False) -> dict[str, str]:
    """The gain names and units of ``controller``'s file, with the estimator's keys on a rig.

    A plug-in (``FILE.py:FACTORY``) has the gains its factory's ``TUNABLE_GAINS`` declares, in the
    units it uses (written as ``"plug-in"``)."""
    if is_plugin_spec(controller):
        return dict.fromkeys(tunable_gains(controller), "plug-in")
    if on_rig and controller == "pid-plain":
        raise ParameterError("controller", "pid-plain has no rig variant (use pid)")
    if on_rig and controller not in _RIG_LAW_GAINS:
        raise ParameterError("controller", f"{controller} has no rig file (its rig preset is not tuned)")
    if not on_rig:
        return dict(GAIN_UNITS[controller])
    law = {name: unit for name, unit in GAIN_UNITS[controller].items() if name in _RIG_LAW_GAINS[controller]}
    optional = {name: unit for name, (unit, _default) in RIG_OPTIONAL_GAINS.get(controller, {}).items()}
    return {**law, **RIG_GAIN_UNITS, **optional}


def write_gains(path: str | Path, document: dict) -> Path:
    """Write ``document`` as indented JSON (atomically: temporary file, then rename)."""
    from pm_mujoco.jobs.checkpoint import atomic_write_bytes

    text = json.dumps(document, indent=2, allow_nan=False) + "\n"
    return atomic_write_bytes(path, text.encode())


def _number(where: str, value, *, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{where}: must be a finite number, got {json.dumps(value)}")
    if positive and not value > 0:
        raise ValueError(f"{where}: must be > 0, got {json.dumps(value)}")
    return float(value)


def load_gains(path: str | Path, flag: str = "Parameter `gains_file`") -> GainsFile:
    """Read and validate a gains file.

    Parameters
    ----------
    path : str or Path
    flag : str
        How the file is named in errors (the CLI passes ``"--gains"``).

    Raises
    ------
    ValueError
        One line: ``"<flag> FILE: key `gains.Kp`: must be > 0, got -1"`` (missing file, not
        JSON, another format, a missing, unknown or bad key).
    """
    path = Path(path)
    head = f"{flag} {str(path)!r}"
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{head}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{head}: cannot read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{head}: not JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{head}: must hold a JSON object, got {type(doc).__name__}")

    def key(name: str) -> str:
        return f"{head}: key `{name}`"

    for name in ("format", "version", "controller", "gains", "control_rate_hz", "model"):
        if name not in doc:
            raise ValueError(f"{key(name)}: missing (a gains file is written by `pm-mujoco tune`)")
    if doc["format"] != GAINS_FORMAT:
        raise ValueError(f"{key('format')}: must be {GAINS_FORMAT!r}, got {json.dumps(doc['format'])}")
    if doc["version"] != GAINS_VERSION:
        raise ValueError(
            f"{key('version')}: this pm-mujoco reads version {GAINS_VERSION}, got {json.dumps(doc['version'])}"
        )
    controller = doc["controller"]
    if controller not in GAIN_UNITS and not is_plugin_spec(controller):
        raise ValueError(f"{key('controller')}: must be one of {', '.join(GAIN_UNITS)}, got {json.dumps(controller)}")
    rig = _rig_of(key("rig"), doc["rig"]) if "rig" in doc else None
    try:
        units = gain_units(controller, rig is not None)
    except ValueError:
        raise ValueError(f"{key('rig')}: a {controller} file cannot be for a rig profile (no rig variant)") from None
    gains = doc["gains"]
    if not isinstance(gains, dict):
        raise ValueError(f"{key('gains')}: must be an object of {', '.join(units)}, got {json.dumps(gains)}")
    for name in gains:
        if name not in units:
            raise ValueError(f"{key('gains.' + name)}: not a {controller} gain; expected {', '.join(units)}")
    values = {}
    optional = RIG_OPTIONAL_GAINS.get(controller, {}) if rig is not None else {}
    for name in units:
        if name in optional:
            value = gains.get(name, optional[name][1])
            values[name] = _number(key(f"gains.{name}"), value, positive=False)
            if values[name] < 0.0:
                raise ValueError(f"{key('gains.' + name)}: must be >= 0, got {json.dumps(value)}")
            continue
        if name not in gains:
            raise ValueError(f"{key('gains.' + name)}: missing")
        values[name] = _number(key(f"gains.{name}"), gains[name], positive=True)
    if "units" in doc:
        given = doc["units"]
        if not isinstance(given, dict):
            raise ValueError(f"{key('units')}: must be an object, got {json.dumps(given)}")
        for name, unit in given.items():
            if units.get(name) != unit:
                raise ValueError(
                    f"{key('units.' + name)}: must be {json.dumps(units.get(name))}, got {json.dumps(unit)}"
                )
    rate = _number(key("control_rate_hz"), doc["control_rate_hz"], positive=True)
    model = doc["model"]
    if (
        not isinstance(model, dict)
        or not isinstance(model.get("name"), str)
        or not isinstance(model.get("muscle"), dict)
    ):
        raise ValueError(f"{key('model')}: must be an object with a string `name` and an object `muscle`")
    fields = {f.name for f in dataclasses.fields(MuscleParams)}
    for name, value in model["muscle"].items():
        if name not in fields:
            raise ValueError(
                f"{key('model.muscle.' + name)}: not a muscle coefficient; expected {', '.join(sorted(fields))}"
            )
        if value is not None:
            _number(key(f"model.muscle.{name}"), value, positive=False)
    try:
        params = MuscleParams(**model["muscle"])
    except ValueError as exc:
        raise ValueError(f"{key('model.muscle')}: {exc}") from None
    friction = _friction_of(key("friction"), doc["friction"]) if "friction" in doc else None
    verdict = doc.get("verdict", _VERDICTS[0])
    if verdict not in _VERDICTS:
        allowed = ", ".join(map(json.dumps, _VERDICTS))
        raise ValueError(f"{key('verdict')}: must be one of {allowed}, got {json.dumps(verdict)}")
    return GainsFile(path, controller, values, rate, model["name"], params, rig, friction, verdict == BEST_EFFORT)


def _friction_of(head: str, value) -> FrictionModel:
    """The :class:`~pm_mujoco.core.friction.FrictionModel` of a file's ``friction`` object."""
    fields = FrictionModel._fields
    if not isinstance(value, dict) or set(value) != set(fields):
        raise ValueError(f"{head}: must be an object with exactly {', '.join(fields)}, got {json.dumps(value)}")
    numbers = [_number(f"{head[:-1]}.{name}`", value[name], positive=False) for name in fields]
    try:
        return friction_model(*numbers)
    except ValueError as exc:
        raise ValueError(f"{head}: {exc}") from None


def _rig_of(head: str, value):
    """The :class:`~pm_mujoco.core.rig_profile.Rig` of a file's ``rig`` object (errors name ``head``)."""
    from pm_mujoco.core.rig_profile import Rig

    fields = {f.name for f in dataclasses.fields(Rig)}
    if not isinstance(value, dict):
        raise ValueError(f"{head}: must be an object with the fields of a rig profile, got {json.dumps(value)}")
    unknown = sorted(set(value) - fields)
    if unknown:
        raise ValueError(f"{head}: unknown field {unknown[0]!r}; expected {', '.join(sorted(fields))}")
    try:
        rig = Rig(**value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{head}: {exc}") from None
    if rig.is_ideal:
        raise ValueError(f"{head}: describes the ideal loop; a file for the ideal loop has no `rig` key")
    return rig


def gains_for_kind(files, kind: str, flag: str = "--gains") -> dict[str, float] | None:
    """The gains of ``kind`` from the loaded gains files ``files`` (``None`` if none serves it).

    Raises
    ------
    ValueError
        If two files serve the same kind.
    """
    found = [f for f in files if kind in f.kinds()]
    if len(found) > 1:
        raise ValueError(f"{flag}: {str(found[0].path)!r} and {str(found[1].path)!r} both give {kind} gains")
    return dict(found[0].gains) if found else None


def check_gains_match(
    gains_file: GainsFile,
    *,
    kind: str,
    control_rate_hz: float,
    model: MuscleParams,
    flag: str = "--gains",
    rate_flag: str = "--rate",
    rig=None,
    preset: str | None = None,
    friction: FrictionModel | None = None,
    friction_flag: str = "--friction-comp",
) -> None:
    """Refuse a gains file made for another controller, control rate, model, friction or rig profile.

    ``rig`` is the run's profile (``None`` or an ideal one: the ideal loop); a file tuned on
    a rig serves only a run on that profile (the sensor's seed aside), an ideal-loop file
    only an ideal run. With ``preset`` (the run's ``--preset``), a rig file needs ``"rig"``
    and an ideal-loop file another preset: the file's variant is the controller built.
    ``friction`` is the run's friction model (``None``: none); it must be the file's.

    Raises
    ------
    ValueError
        One line naming ``flag``, the file and what differs.
    """
    head = f"{flag} {str(gains_file.path)!r}"
    if kind not in gains_file.kinds():
        raise ValueError(f"{head}: holds {gains_file.controller} gains, not gains for the controller {kind!r}")
    if float(control_rate_hz) != gains_file.control_rate_hz:
        raise ValueError(
            f"{head}: the gains were tuned for {gains_file.control_rate_hz:g} Hz, the control rate is "
            f"{float(control_rate_hz):g} Hz (use {rate_flag} {gains_file.control_rate_hz:g})"
        )
    if model != gains_file.model:
        raise ValueError(
            f"{head}: the gains were tuned with the model {gains_file.model_name!r}, which is not the "
            "controller's model here"
        )
    if friction != gains_file.friction:
        if gains_file.friction is None:
            raise ValueError(f"{head}: the gains were tuned without friction in the model; drop {friction_flag}")
        if friction is None:
            raise ValueError(f"{head}: the gains were tuned with friction in the model; add {friction_flag}")
        raise ValueError(
            f"{head}: the gains were tuned with the friction model {gains_file.friction.to_dict()}, the run's is "
            f"{friction.to_dict()} (the --model file's coulomb_n, viscous_ns_per_m)"
        )
    run_rig = None if rig is None or rig.is_ideal else rig.replace(sensor_seed=0)
    file_rig = None if gains_file.rig is None else gains_file.rig.replace(sensor_seed=0)
    if run_rig != file_rig:
        tuned = "the ideal loop" if file_rig is None else f"the rig profile {file_rig}"
        here = "the ideal loop" if run_rig is None else f"the rig profile {run_rig}"
        raise ValueError(f"{head}: the gains were tuned on {tuned}, the run is on {here}")
    if preset is not None and (gains_file.rig is not None) != (preset == "rig"):
        variant = "rig variant (--preset rig)" if gains_file.rig is not None else "ideal-loop controller"
        raise ValueError(
            f"--preset {preset}: the gains file {str(gains_file.path)!r} is for the {variant}; leave --preset out"
        )


def check_gains_files(
    value,
    kinds,
    *,
    control_rate_hz: float,
    model: MuscleParams,
    flag: str = "--gains",
    rig=None,
    preset: str | None = None,
    job: str = "run",
    friction: FrictionModel | None = None,
    friction_flag: str = "--friction-comp",
) -> tuple[tuple[GainsFile, ...], dict[str, dict[str, float]]]:
    """Load the gains files ``value`` for a job running the controller ``kinds``, and check each.

    The one check of a job's gains files (``sweep --gains``, ``compare --gains``, the suite's
    ``gains_file``): every file is valid (:func:`load_gains_files`), serves at least one of
    ``kinds``, and matches each kind it serves in rate, model and rig profile
    (:func:`check_gains_match`).

    Parameters
    ----------
    value : None, str, Path or sequence of them
        The files.
    kinds : sequence of str
        The job's controller kinds (``make_controller`` kinds).
    control_rate_hz : float
        The job's control rate [Hz].
    model : MuscleParams
        The controllers' model of the muscle.
    flag : str
        How the files are named in errors.
    rig, preset
        As :func:`check_gains_match`.
    job : str
        What the job does to its controllers, for the message (``"swept"``, ``"compared"``).
    friction, friction_flag
        The friction in the controllers' model (``None``: none) and the flag that sets it, as
        :func:`check_gains_match`; only the kinds with a model along the reference
        (``controllers.presets.FRICTION_KINDS``) get it.

    Returns
    -------
    files : tuple of GainsFile
    gains : dict
        The gains of each kind a file serves, by kind.

    Raises
    ------
    ValueError
        One line naming ``flag`` and the file.
    """
    from controllers.presets import FRICTION_KINDS

    files = load_gains_files(value, flag=flag)
    gains = {}
    for f in files:
        served = [kind for kind in kinds if kind in f.kinds()]
        if not served:
            raise ValueError(f"{flag} {str(f.path)!r}: holds {f.controller} gains, and no such controller is {job}")
        for kind in served:
            check_gains_match(
                f,
                kind=kind,
                control_rate_hz=control_rate_hz,
                model=model,
                flag=flag,
                rig=rig,
                preset=preset,
                friction=friction if kind in FRICTION_KINDS else None,
                friction_flag=friction_flag,
            )
            gains[kind] = dict(f.gains)
    return files, gains


def load_gains_files(value, flag: str = "Parameter `gains_file`") -> tuple[GainsFile, ...]:
    """Gains files from ``None``, one path or a sequence of paths, each validated (:func:`load_gains`).

    Raises
    ------
    ValueError
        A bad file, or two files for the same controller.
    """
    if value is None:
        return ()
    paths = [value] if isinstance(value, (str, Path)) else list(value)
    files = tuple(load_gains(p, flag=flag) for p in paths)
    for kind in ("ndobc", "ndobc-no-observer", "pid", "pid-plain", "adrc"):
        gains_for_kind(files, kind, flag=flag)  # refuses two files for one controller
    return files
