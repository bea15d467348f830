"""Muscle files: one pneumatic muscle in a small JSON file (SI units), and the one resolver.

The file holds the six Table 1 coefficients of eq. 1-5 and, optionally, the rest of what a
rig needs::

    {"F0": -103.36, "F1": 7.1975e-4, "K0": 15010.0, "K1": -0.05703, "B0": 52.08, "B1": -1.245e-4,
     "mass_kg": 0.829, "coulomb_n": 2.0, "viscous_ns_per_m": 5.0}

=====================  ==============  =====================================================
key                    unit            meaning (where it goes)
=====================  ==============  =====================================================
``F0`` .. ``B1``       SI (Table 1)    required; :class:`~pm_mujoco.core.params.MuscleParams`
``B0d``, ``B1d``       N*s/m, N*s/(m*Pa)  optional deflation damping (``MuscleParams``; needs
                                       the ``hook`` force path in a plant)
``mass_kg``            kg              optional moving mass (``MuscleParams.mass_kg``)
``coulomb_n``          N               optional Coulomb friction
                                       (``PlantConfig.coulomb_friction_n``)
``viscous_ns_per_m``   N*s/m           optional viscous friction
                                       (``PlantConfig.viscous_friction_ns_per_m``)
``name``               text            optional label
``ci95_relative``      1 (fraction)    optional: per coefficient ``F0`` .. ``B1``, the
                                       half-width of its 95 % confidence interval over
                                       its value's magnitude (``1.96 * sigma / |value|``,
                                       written by ``pm-mujoco identify``; ``pm-mujoco tune``
                                       takes its uncertainty box from it)
=====================  ==============  =====================================================

Any other key is refused, naming the key. Every value is checked as ``MuscleParams`` and
``PlantConfig`` check it, and the message names the file and the key.

:func:`resolve_muscle` turns a command-line spec (``"C"``, ``"C1"``, ``"C2"`` or a path to such
a file) into a :class:`MuscleSpec`; every command that takes ``--plant`` or ``--model`` goes
through it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import COEFFICIENT_NAMES, MuscleParams, PlantConfig, check_range, muscle_set

__all__ = [
    "CI_KEY",
    "FILE_KEYS",
    "SET_NAMES",
    "MuscleSpec",
    "load_muscle",
    "muscle_from_dict",
    "muscle_to_dict",
    "resolve_muscle",
    "save_muscle",
]

#: The seed's named sets accepted wherever a muscle file is.
SET_NAMES = ("C", "C1", "C2")

#: Optional keys of a muscle file beside the six coefficients, with their unit.
_OPTIONAL = {
    "B0d": "N*s/m",
    "B1d": "N*s/(m*Pa)",
    "mass_kg": "kg",
    "coulomb_n": "N",
    "viscous_ns_per_m": "N*s/m",
}
#: The key of the coefficients' relative 95 % confidence half-widths.
CI_KEY = "ci95_relative"
#: Every key a muscle file may hold.
FILE_KEYS = (*COEFFICIENT_NAMES, *_OPTIONAL, "name", CI_KEY)


@dataclass(frozen=True)
class MuscleSpec:
    """A resolved muscle: its coefficients, the friction its file gives (if any), and a label.

    Attributes
    ----------
    muscle : MuscleParams
        The coefficients (and mass).
    coulomb_n : float or None
        Coulomb friction [N] from the file; ``None`` when the file (or set) gives none.
    viscous_ns_per_m : float or None
        Viscous friction [N*s/m] from the file; ``None`` when none is given.
    label : str
        ``"C"``, ``"C1"``, ``"C2"``, or the file's ``name`` (else its path).
    path : str or None
        The file it came from (``None`` for a named set).
    ci95_relative : dict of str to float or None
        The file's ``ci95_relative``: each coefficient's 95 % confidence half-width over its
        magnitude (``None`` when the file gives none).
    """

    muscle: MuscleParams
    coulomb_n: float | None = None
    viscous_ns_per_m: float | None = None
    label: str = "C"
    path: str | None = None
    ci95_relative: dict | None = None

    def plant_config(
        self, coulomb_n: float | None = None, viscous_ns_per_m: float | None = None, **settings
    ) -> PlantConfig:
        """A :class:`PlantConfig` of this muscle.

        Friction comes from the arguments if given, else from the file, else the
        ``PlantConfig`` defaults (2 N, 5 N*s/m). ``settings`` are further ``PlantConfig`` fields.
        """
        coulomb = coulomb_n if coulomb_n is not None else self.coulomb_n
        viscous = viscous_ns_per_m if viscous_ns_per_m is not None else self.viscous_ns_per_m
        if coulomb is not None:
            settings["coulomb_friction_n"] = coulomb
        if viscous is not None:
            settings["viscous_friction_ns_per_m"] = viscous
        return PlantConfig(muscle=self.muscle, **settings)


def _number(source: str, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{source}: key `{key}` must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{source}: key `{key}` must be finite, got {value!r}")
    return float(value)


def muscle_from_dict(data: dict, source: str = "muscle") -> MuscleSpec:
    """Validate a muscle file's content and return its :class:`MuscleSpec`.

    Parameters
    ----------
    data : dict
        The parsed JSON object (keys: :data:`FILE_KEYS`).
    source : str
        What to call it in error messages (e.g. the file name).

    Raises
    ------
    ValueError
        One line naming ``source`` and the key: a missing coefficient, an unknown key, a
        value that is not a finite number, or out of its range.
    """
    if not isinstance(data, dict):
        raise ValueError(f"{source}: must be a JSON object of coefficients, got {type(data).__name__}")
    unknown = [k for k in data if k not in FILE_KEYS]
    if unknown:
        raise ValueError(f"{source}: unknown key `{unknown[0]}`; expected {', '.join(FILE_KEYS)}")
    missing = [k for k in COEFFICIENT_NAMES if k not in data]
    if missing:
        raise ValueError(f"{source}: missing key `{missing[0]}` (required: {', '.join(COEFFICIENT_NAMES)}, SI units)")
    values = {k: _number(source, k, data[k]) for k in (*COEFFICIENT_NAMES, *_OPTIONAL) if k in data}
    muscle_keys = {k: v for k, v in values.items() if k in (*COEFFICIENT_NAMES, "B0d", "B1d", "mass_kg")}
    try:
        muscle = MuscleParams(**muscle_keys)
        coulomb = values.get("coulomb_n")
        viscous = values.get("viscous_ns_per_m")
        if coulomb is not None:
            check_range("coulomb_n", coulomb, 0.0, 100.0, unit="N")
        if viscous is not None:
            check_range("viscous_ns_per_m", viscous, 0.0, 1000.0, unit="N*s/m")
    except ParameterError as exc:
        raise ValueError(f"{source}: {exc.renamed(f'key `{exc.name}`')}") from None
    name = data.get("name")
    if name is not None and not isinstance(name, str):
        raise ValueError(f"{source}: key `name` must be a string, got {name!r}")
    ci = _ci_of(source, data[CI_KEY]) if CI_KEY in data else None
    return MuscleSpec(muscle, coulomb, viscous, label=name or source, path=None, ci95_relative=ci)


def _ci_of(source: str, value) -> dict[str, float]:
    """A file's ``ci95_relative``: exactly the six coefficients, each a finite number >= 0."""
    if not isinstance(value, dict) or set(value) != set(COEFFICIENT_NAMES):
        raise ValueError(
            f"{source}: key `{CI_KEY}` must be an object with exactly the keys {', '.join(COEFFICIENT_NAMES)}"
        )
    out = {}
    for name in COEFFICIENT_NAMES:
        v = _number(source, f"{CI_KEY}.{name}", value[name])
        if v < 0.0:
            raise ValueError(f"{source}: key `{CI_KEY}.{name}` must be >= 0, got {v!r}")
        out[name] = v
    return out


def muscle_to_dict(
    muscle: MuscleParams,
    *,
    coulomb_n: float | None = None,
    viscous_ns_per_m: float | None = None,
    name: str | None = None,
    ci95_relative: dict | None = None,
) -> dict:
    """The content of a muscle file (plain floats, SI units); the inverse of :func:`muscle_from_dict`."""
    data: dict = {k: float(getattr(muscle, k)) for k in COEFFICIENT_NAMES}
    if muscle.B0d is not None:
        data["B0d"] = float(muscle.B0d)
    if muscle.B1d is not None:
        data["B1d"] = float(muscle.B1d)
    data["mass_kg"] = float(muscle.mass_kg)
    if coulomb_n is not None:
        data["coulomb_n"] = float(coulomb_n)
    if viscous_ns_per_m is not None:
        data["viscous_ns_per_m"] = float(viscous_ns_per_m)
    if name is not None:
        data["name"] = str(name)
    if ci95_relative is not None:
        data[CI_KEY] = {k: float(ci95_relative[k]) for k in COEFFICIENT_NAMES}
    return data


def load_muscle(path: str | Path) -> MuscleSpec:
    """Read and validate a muscle file.

    Raises
    ------
    ValueError
        The file cannot be read, is not JSON, or fails :func:`muscle_from_dict`.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"muscle file {str(path)!r}: cannot read it ({exc.strerror or exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"muscle file {str(path)!r}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    spec = muscle_from_dict(data, source=f"muscle file {str(path)!r}")
    label = data.get("name") or str(path)
    return dataclasses.replace(spec, label=label, path=str(path))


def save_muscle(
    path: str | Path,
    muscle: MuscleParams,
    *,
    coulomb_n: float | None = None,
    viscous_ns_per_m: float | None = None,
    name: str | None = None,
    ci95_relative: dict | None = None,
) -> Path:
    """Write a muscle file (``repr`` precision, so it reads back bit for bit)."""
    path = Path(path)
    data = muscle_to_dict(
        muscle, coulomb_n=coulomb_n, viscous_ns_per_m=viscous_ns_per_m, name=name, ci95_relative=ci95_relative
    )
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


def resolve_muscle(spec) -> MuscleSpec:
    """A muscle from ``"C"``, ``"C1"``, ``"C2"``, a path to a muscle file, or a ``MuscleParams``.

    Raises
    ------
    ValueError
        Neither a set name nor a readable, valid muscle file.
    """
    if isinstance(spec, MuscleSpec):
        return spec
    if isinstance(spec, MuscleParams):
        return MuscleSpec(spec, label="custom")
    if isinstance(spec, Path):
        return load_muscle(spec)
    if not isinstance(spec, str):
        raise ValueError(f"muscle: must be one of {', '.join(SET_NAMES)} or a path to a muscle JSON file, got {spec!r}")
    if spec in SET_NAMES:
        return MuscleSpec(muscle_set(spec), label=spec)
    if not Path(spec).is_file():
        raise ValueError(f"must be one of {', '.join(SET_NAMES)} or a muscle JSON file, got {spec!r} (no such file)")
    return load_muscle(spec)
