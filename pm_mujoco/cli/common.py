"""Subcommands of the ``pm-mujoco`` CLI, one module each (see :mod:`pm_mujoco.cli`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pm_mujoco.core.errors import ParameterError

__all__ = [
    "PARAMETER_FLAGS",
    "add_muscle_arguments",
    "add_physics_argument",
    "flag_message",
    "muscle_arg",
    "muscle_spec",
    "prepare_out",
]

#: The parameter a library check names (:class:`~pm_mujoco.core.errors.ParameterError`) -> the
#: flag that sets it: the one table with which every subcommand's error names its flag.
PARAMETER_FLAGS = {
    "control_rate_hz": "--rate",
    "rate_hz": "--rate",
    "duration_s": "--duration",
    "t_start_s": "--t-start",
    "seed": "--seed",
    "spread": "--spread",
    "n_monte_carlo": "--monte-carlo",
    "nthread": "--nthread",
    "chunk_size": "--chunk-size",
    "formats": "--formats",
    "fps": "--fps",
    "coulomb_friction_n": "--coulomb",
    "viscous_friction_ns_per_m": "--viscous",
    "mass_kg": "--mass",
    "band_m": "--band",
    "position_noise_std_m": "--noise",
    "encoder_resolution_m": "--encoder",
    "pressure_noise_std_pa": "--pressure-noise",
    "valve_time_constant_s": "--valve-lag",
    "position_delay_s": "--position-delay",
    "max_position_delay_s": "--max-position-delay",
}

#: The metavar of every flag naming a muscle.
MUSCLE_METAVAR = "{C,C1,C2,FILE.json}"


def muscle_spec(value, flag: str = "--model"):
    """The muscle a ``--plant``/``--model`` value names: the resolver of every subcommand.

    :func:`pm_mujoco.core.muscle_files.resolve_muscle` (``C``, ``C1``, ``C2`` or a muscle JSON
    file), with its error naming ``flag``. :func:`muscle_arg` is the same as an argparse type;
    a subcommand whose ``--model`` may come from a checkpoint (``--resume``) calls this once
    the value is known.

    Returns
    -------
    pm_mujoco.core.muscle_files.MuscleSpec

    Raises
    ------
    ValueError
        One line naming ``flag`` and, for a file, the key.
    """
    from pm_mujoco.core.muscle_files import resolve_muscle

    try:
        return resolve_muscle(value)
    except ValueError as exc:
        raise ValueError(f"{flag}: {exc}") from None


def muscle_arg(text: str):
    """argparse type of ``--plant``/``--model``: :func:`muscle_spec` (a bad value is one argparse
    error line, exit 2, naming the flag and, for a file, the key)."""
    from pm_mujoco.core.muscle_files import resolve_muscle

    try:
        return resolve_muscle(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_muscle_arguments(
    parser: argparse.ArgumentParser, *, plant: bool = True, model: bool = True, resolve: bool = True
) -> None:
    """Add ``--plant`` (the simulated muscle) and ``--model`` (the controller's), both default C.

    With ``resolve`` (default) the values are :class:`~pm_mujoco.core.muscle_files.MuscleSpec`
    (:func:`muscle_arg`); without, the text as given or ``None`` when left out (a ``--resume``
    then takes the checkpoint's), to be resolved by :func:`muscle_spec`.
    """
    options = {"type": muscle_arg, "default": "C"} if resolve else {"default": None}
    if plant:
        parser.add_argument(
            "--plant",
            metavar=MUSCLE_METAVAR,
            help="plant muscle: a seed set or a muscle JSON file (default C)",
            **options,
        )
    if model:
        parser.add_argument(
            "--model",
            metavar=MUSCLE_METAVAR,
            help="the controller's model of the muscle: a seed set or a muscle JSON file (default C)",
            **options,
        )


def add_physics_argument(parser: argparse.ArgumentParser, default: str | None = "seed") -> None:
    """Add ``--physics {seed,realistic}`` (default ``seed``): the plant's physics profile.

    ``realistic`` is :func:`pm_mujoco.core.physics.physics_profile`'s: a pressure regulator,
    ISO 6358 valve and chamber, and the muscle force's hysteresis; it replaces any valve lag
    (``--valve-lag``, the rig's included). A resumable command passes ``default=None`` to
    tell a flag left out (then the checkpoint's, else ``seed``) from one given.
    """
    from pm_mujoco.core.physics import PHYSICS_PROFILES

    parser.add_argument(
        "--physics",
        choices=PHYSICS_PROFILES,
        default=default,
        help="plant physics: seed (the seed's model, default) or realistic (regulated valve and chamber, "
        "force hysteresis; replaces the valve lag)",
    )


def flag_message(exc: Exception, flags: dict[str, str] | None = None) -> str:
    """The message of ``exc`` as the command line prints it: a
    :class:`~pm_mujoco.core.errors.ParameterError` whose parameter a flag sets names the flag
    (``"--rate: must be in (0, 10000] Hz, got -1.0"``), any other error is its message.

    Parameters
    ----------
    exc : Exception
    flags : dict of str to str, optional
        More parameter names and their flags, before :data:`PARAMETER_FLAGS` (e.g. a
        subcommand's ``{"Kp": "--gain Kp"}``). An element ``name[i]`` is named ``flag[i]``.
    """
    if not isinstance(exc, ParameterError):
        return str(exc)
    table = {**PARAMETER_FLAGS, **(flags or {})}
    base, bracket, index = exc.name.partition("[")
    flag = table.get(exc.name) or table.get(base)
    if flag is None:
        return str(exc)
    return exc.renamed(flag if exc.name in table else f"{flag}{bracket}{index}")


def prepare_out(out: Path, flag: str = "--out") -> Path:
    """Create the output folder up front, so a bad path fails before any work is done.

    Raises
    ------
    ValueError
        One line naming ``flag`` and the path when the folder cannot be created or written.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".pm-mujoco-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"{flag} {str(out)!r}: cannot create or write the directory ({exc.strerror or exc})") from None
    return out
