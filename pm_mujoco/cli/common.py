"""Subcommands of the ``pm-mujoco`` CLI, one module each (see :mod:`pm_mujoco.cli`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = [
    "add_friction_argument",
    "add_muscle_arguments",
    "friction_from_args",
    "muscle_arg",
    "prepare_out",
    "resume_mismatch",
]


def muscle_arg(text: str):
    """argparse type of ``--plant``/``--model``: ``C``, ``C1``, ``C2`` or a muscle JSON file.

    Returns a :class:`pm_mujoco.core.muscle_files.MuscleSpec`; a bad value is one argparse error
    line (exit 2) naming the flag and, for a file, the key.
    """
    from pm_mujoco.core.muscle_files import resolve_muscle

    try:
        return resolve_muscle(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_muscle_arguments(parser: argparse.ArgumentParser, *, plant: bool = True, model: bool = True) -> None:
    """Add ``--plant`` (the simulated muscle) and ``--model`` (the controller's), both default C."""
    if plant:
        parser.add_argument(
            "--plant",
            type=muscle_arg,
            default="C",
            metavar="{C,C1,C2,FILE.json}",
            help="plant muscle: a seed set or a muscle JSON file (default C)",
        )
    if model:
        parser.add_argument(
            "--model",
            type=muscle_arg,
            default="C",
            metavar="{C,C1,C2,FILE.json}",
            help="the controller's model of the muscle: a seed set or a muscle JSON file (default C)",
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


def friction_from_args(args: argparse.Namespace, kind: str | None = None, *, strict: bool = False):
    """The friction model ``--friction-comp`` asks for, from ``--model``; ``None`` without the flag.

    With ``kind`` (a controller kind without a model along the reference: ``pid-plain``,
    ``constant``, ``adrc``) it is ``None`` too, so a run of several kinds gives it to those that
    have one (:data:`controllers.presets.FRICTION_KINDS`); with ``strict`` such a kind is an
    error naming the flag instead.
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
    model = getattr(args, "model", None)
    return FrictionModel() if model is None else FrictionModel.from_spec(model)


def resume_mismatch(exc, out: Path, job: str, flags: dict[str, str]) -> str:
    """The one-line error for a ``--resume`` whose settings differ from the checkpoint's.

    Parameters
    ----------
    exc : pm_mujoco.jobs.checkpoint.CheckpointError
        The mismatch (``setting``, ``stored``, ``current``).
    out : Path
        The checkpoint folder.
    job : str
        What ran there, e.g. ``"sweep"`` or ``"comparison"``.
    flags : dict of str to str
        The CLI flag of each setting, by its key in the checkpoint (e.g. ``"sweep.seed"``).
    """
    old, new = json.dumps(exc.stored), json.dumps(exc.current)
    setting = exc.setting or ""
    flag = flags.get(setting.split("[")[0])
    if flag and setting in flags:
        what = f"with {flag} {old}, not {new}"
    elif flag:  # one element of a list
        what = f"with a different {flag} (`{setting}` is {old} there, {new} now)"
    else:
        what = f"with a different `{setting}` ({old} there, {new} now)"
    return f"--resume: the {job} in {str(out)!r} was run {what}; drop --resume to start over, or choose another --out"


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
