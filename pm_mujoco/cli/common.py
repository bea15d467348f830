"""Subcommands of the ``pm-mujoco`` CLI, one module each (see :mod:`pm_mujoco.cli`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pm_mujoco.core.errors import ParameterError

__all__ = [
    "CONTROLLER_METAVAR",
    "PARAMETER_FLAGS",
    "add_controller_argument",
    "add_friction_argument",
    "add_muscle_arguments",
    "add_physics_argument",
    "controller_arg",
    "flag_message",
    "friction_from_args",
    "muscle_arg",
    "muscle_spec",
    "note_one_lane_plugins",
    "prepare_out",
    "refuse_linearised_physics",
]

#: The parameter a library check names (:class:`~pm_mujoco.core.errors.ParameterError`) -> the
#: flag that sets it: the one table with which every subcommand's error names its flag.
PARAMETER_FLAGS = {
    "control_rate_hz": "--rate",
    "method": "--method",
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
    "friction": "--friction-comp",
    "physics": "--physics",
    "friction_comp": "--friction-comp",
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


#: The metavar of every flag naming a controller: a built-in kind or a plug-in.
CONTROLLER_METAVAR = "{ndobc,ndobc-no-observer,pid,pid-plain,constant,adrc,FILE.py:FACTORY}"


def controller_arg(text: str) -> str:
    """argparse type of ``--controller``: a built-in kind or a plug-in spec (``FILE.py:FACTORY``,
    ``package.module:FACTORY``; :mod:`controllers.plugin`). A plug-in's file is imported here,
    so a bad spec is one argparse error line (exit 2) before any work is done."""
    from controllers.presets import check_controller

    try:
        return check_controller(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("Parameter `controller`: ")) from None


def add_controller_argument(parser: argparse.ArgumentParser, default: str = "ndobc") -> None:
    """Add ``--controller``: one built-in kind or a plug-in ``FILE.py:FACTORY`` (:func:`controller_arg`)."""
    parser.add_argument(
        "--controller",
        type=controller_arg,
        default=default,
        metavar=CONTROLLER_METAVAR,
        help=f"controller: a built-in kind or a plug-in FILE.py:FACTORY (default {default})",
    )


def note_one_lane_plugins(kinds, command: str) -> None:
    """Say on stderr which plug-ins have no law function, so run one lane at a time (slower)."""
    import sys

    from controllers import make_controller
    from controllers.plugin import has_law, is_plugin_spec

    for kind in kinds or ():
        if is_plugin_spec(kind) and not has_law(make_controller(kind)):
            sys.stderr.write(
                f"pm-mujoco {command}: note: {kind} overrides compute() and has no law function, "
                "so it runs one lane at a time (slower than the batched built-ins)\n"
            )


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
    """Add ``--physics {seed,realistic,chamber,hysteresis}`` (default ``seed``): the plant's physics profile.

    The choices are :data:`pm_mujoco.core.physics.PHYSICS_PROFILES` (resolved by
    :func:`~pm_mujoco.core.physics.physics_profile`): ``realistic`` is a pressure regulator,
    ISO 6358 valve and chamber, and the muscle force's hysteresis; ``chamber`` and
    ``hysteresis`` are each part alone. A chamber replaces any valve lag (``--valve-lag``, the
    rig's included); the hysteresis alone takes none (it is refused with one). A resumable
    command passes ``default=None`` to tell a flag left out (then the checkpoint's, else
    ``seed``) from one given.
    """
    from pm_mujoco.core.physics import PHYSICS_PROFILES

    parser.add_argument(
        "--physics",
        choices=PHYSICS_PROFILES,
        default=default,
        help="plant physics: seed (the seed's model, default), realistic (regulated valve and chamber, "
        "force hysteresis; replaces the valve lag), chamber or hysteresis (that part alone; hysteresis takes "
        "no valve lag)",
    )


def refuse_linearised_physics(args: argparse.Namespace, command: str) -> None:
    """Refuse a ``--physics`` other than ``seed`` for a command whose results are radii of the linearised loop
    without the simulator (``tune``).

    The simulator-free period map of :mod:`pm_mujoco.design.linear_loop` holds the position,
    velocity, valve pressure, sensor memory and controller states, not the chamber's pressure,
    the regulator's integral or the hysteresis operators; so the radius would be that of another
    plant. (``margins`` takes the profiles: it linearises through the simulator with those states,
    :func:`pm_mujoco.design.stability.lane_spectral_radii`.) ``ValueError`` in one line naming the
    flag and the reason.
    """
    physics = getattr(args, "physics", None)
    if physics not in (None, "seed"):
        raise ValueError(
            f"--physics {physics}: {command} works on the spectral radius of the linearised loop, whose state has "
            "no chamber pressure, regulator integral or hysteresis operators (and a hysteresis has no derivative "
            "at a hold); only --physics seed"
        )


def add_friction_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--friction-comp``: friction in the controller's model (off by default)."""
    parser.add_argument(
        "--friction-comp",
        action="store_true",
        help="put friction in the controller's model: Coulomb with a smooth sign of the reference velocity "
        "(width 1 mm/s) plus viscous, from the controller's model (a --model file's coulomb_n and "
        "viscous_ns_per_m where given, else set C's 2 N and 5 N*s/m); NDOBC, the fair PID and the rig "
        "estimator (default off: the paper's controllers)",
    )


def friction_from_args(args: argparse.Namespace, kind: str | None = None, *, strict: bool = False, spec=None):
    """The friction model ``--friction-comp`` asks for; ``None`` without the flag.

    Its values are those of the controller's model (:meth:`pm_mujoco.core.friction.FrictionModel.from_spec`):
    ``spec`` (a :class:`~pm_mujoco.core.muscle_files.MuscleSpec`), else ``args.model`` (a spec or the
    text of ``--model``), else set C's. With ``kind`` (a controller kind without a model along
    the reference: ``pid-plain``, ``constant``, ``adrc``) it is ``None`` too, so a run of several
    kinds gives it to those that have one (:data:`controllers.presets.FRICTION_KINDS`); with
    ``strict`` such a kind is an error naming the flag instead.
    """
    from controllers.presets import FRICTION_KINDS
    from pm_mujoco.core.friction import FrictionModel

    if not getattr(args, "friction_comp", False):
        return None
    if kind is not None and kind not in FRICTION_KINDS:
        if strict:
            raise ValueError(
                f"--friction-comp: only for {', '.join(FRICTION_KINDS)} (controllers with a model along the "
                f"reference), not {kind!r}"
            )
        return None
    if spec is None:
        spec = getattr(args, "model", None)
        if isinstance(spec, str):
            spec = muscle_spec(spec, "--model")
    return FrictionModel() if spec is None else FrictionModel.from_spec(spec)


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
