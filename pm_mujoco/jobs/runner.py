"""A resumable job of the command line, declared once: ``sweep``, ``compare``, ``tune``, ``reproduce``.

Each of these commands saves its work in a checkpoint folder (:mod:`pm_mujoco.jobs.checkpoint`),
stops cleanly on Ctrl-C or SIGTERM and continues with ``--resume``. What that takes on the
command line is the same for all of them, and lives here:

:class:`Setting`
    One setting of the job: its argparse ``dest``, its flag, its key in the checkpoint's
    configuration (``manifest.json``, ``config[kind][key]``) and its default. The flags of a
    resumable job default to ``None``, so that ``--resume`` tells a setting given from one left out.
:class:`ResumableJob`
    The command's table of settings and what follows from it: :meth:`~ResumableJob.settings`
    (the flags given over the defaults, or over the interrupted job's settings with
    ``--resume``), :meth:`~ResumableJob.stored` (the checkpoint's settings, or a one-line
    refusal) and :meth:`~ResumableJob.refusal` (the one line for a ``--resume`` whose settings
    differ, naming the flag).
:class:`JobSession`
    ``with job.session(out) as session:`` -- a :class:`~pm_mujoco.jobs.checkpoint.StopOnSignals`
    (``session.stop``, to pass to the job) for the block; a stop by a signal becomes one line
    on stderr, ``pm-mujoco CMD: interrupted by SIGINT: kept N of M chunks in DIR; resume with:
    pm-mujoco CMD --out DIR --resume``, and ``session.exit_code`` 128 + the signal number (130,
    143); a :class:`~pm_mujoco.jobs.checkpoint.CheckpointError` becomes a ``ValueError`` with
    :meth:`ResumableJob.refusal`'s line (exit 2 in the CLI). A run that starts over on the
    chunks of an unfinished job of the same kind says so on stderr.

Example::

    JOB = ResumableJob("demo", kind="demo", noun="demo", settings=(Setting("seed", "--seed", "seed", 0),))

    def run(args):
        settings = JOB.settings(args, args.out)
        with JOB.session(args.out, resume=args.resume) as session:
            result = run_demo(settings, checkpoint=args.out, resume=args.resume, stop=session.stop)
        if session.exit_code is not None:
            return session.exit_code
        ...
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pm_mujoco.jobs.checkpoint import CheckpointError, Interrupted, StopOnSignals, read_manifest

__all__ = ["JobSession", "ResumableJob", "Setting"]


@dataclass(frozen=True)
class Setting:
    """One setting of a resumable job.

    Attributes
    ----------
    dest : str
        The argparse destination (``args.<dest>``; ``None`` when the flag is left out).
    flag : str
        The flag, e.g. ``"--seed"``: what a refusal names.
    key : str
        The key of the setting in the checkpoint's configuration section of the job.
    default : object
        Its value when the flag is left out and nothing is resumed.
    """

    dest: str
    flag: str
    key: str
    default: Any = None


def _without_parameter(exc: CheckpointError) -> str:
    return str(exc).removeprefix("Parameter `resume`: ")


class ResumableJob:
    """A command's resumable job: its name, the checkpoint kind and its settings table.

    Parameters
    ----------
    command : str
        The subcommand, e.g. ``"sweep"`` (for the messages and the resume command).
    kind : str
        The checkpoint's ``kind``; the job's settings are the section ``config[kind]``.
    noun : str
        What the job is called in a sentence (``"sweep"``, ``"comparison"``, ``"tuning"``).
    settings : sequence of Setting
    """

    def __init__(self, command: str, *, kind: str, noun: str, settings: Sequence[Setting]) -> None:
        self.command = command
        self.kind = kind
        self.noun = noun
        self.table = tuple(settings)

    @property
    def flags(self) -> dict[str, str]:
        """The flag of each setting, by its dotted path in the configuration (``"sweep.seed"``)."""
        return {f"{self.kind}.{s.key}": s.flag for s in self.table}

    def given(self, args: argparse.Namespace) -> dict:
        """The settings whose flags are given, by key."""
        return {s.key: getattr(args, s.dest) for s in self.table if getattr(args, s.dest) is not None}

    def stored(self, directory: str | Path) -> dict:
        """The settings of the job checkpointed in ``directory`` (its configuration section).

        Raises
        ------
        ValueError
            One line naming ``--resume``: no checkpoint, one of another kind, or one written
            without a setting of the table (by an older pm-mujoco).
        """
        try:
            manifest = read_manifest(directory)
        except CheckpointError as exc:
            raise ValueError(f"--resume: {_without_parameter(exc)}") from None
        stored = manifest.get("config", {}).get(self.kind) if manifest.get("kind") == self.kind else None
        if not isinstance(stored, dict):
            raise ValueError(
                f"--resume: {str(directory)!r} holds no {self.noun} checkpoint (kind {manifest.get('kind')!r})"
            )
        missing = [s.key for s in self.table if s.key not in stored]
        if missing:
            raise ValueError(
                f"--resume: the {self.noun} in {str(directory)!r} was written by an older pm-mujoco (no "
                f"`{missing[0]}` in its settings); drop --resume to start over, or choose another --out"
            )
        return stored

    def settings(self, args: argparse.Namespace, directory: str | Path, defaults: Mapping | None = None) -> dict:
        """The job's settings: the flags given over the defaults, or, with ``args.resume``, over
        the settings of the job checkpointed in ``directory``.

        Parameters
        ----------
        args : argparse.Namespace
            With ``resume`` and every :attr:`Setting.dest`.
        directory : str or Path
            The checkpoint folder.
        defaults : mapping, optional
            Defaults by key, over the table's (for defaults known only at run time).
        """
        given = self.given(args)
        if not args.resume:
            return {s.key: s.default for s in self.table} | dict(defaults or {}) | given
        stored = self.stored(directory)
        return {s.key: stored[s.key] for s in self.table} | given

    def refusal(self, exc: CheckpointError, directory: str | Path) -> str:
        """The one line for a ``--resume`` the checkpoint in ``directory`` refuses, naming the flag."""
        if exc.setting is None:  # no checkpoint, another format version, a chunk of another run
            return f"--resume: {_without_parameter(exc)}"
        old, new = json.dumps(exc.stored), json.dumps(exc.current)
        flags = self.flags
        flag = flags.get(exc.setting.split("[")[0])
        if flag and exc.setting in flags:
            what = f"with {flag} {old}, not {new}"
        elif flag:  # one element of a list
            what = f"with a different {flag} (`{exc.setting}` is {old} there, {new} now)"
        else:
            what = f"with a different `{exc.setting}` ({old} there, {new} now)"
        return (
            f"--resume: the {self.noun} in {str(directory)!r} was run {what}; drop --resume to start over, "
            "or choose another --out"
        )

    def note_discarded(self, directory: str | Path) -> None:
        """Say so on stderr when a run without ``--resume`` starts over on an unfinished job of this kind."""
        try:
            manifest = read_manifest(directory)
        except CheckpointError:
            return
        kept = len(list((Path(directory) / "chunks").glob("*.npz")))
        total = manifest.get("n_chunks")
        if manifest.get("kind") == self.kind and isinstance(total, int) and 0 < kept < total:
            sys.stderr.write(
                f"pm-mujoco {self.command}: starting over in {directory}: discarding the {kept} of {total} chunks "
                f"of an unfinished {self.noun} there (continue it with --resume instead)\n"
            )

    def session(
        self,
        out: str | Path,
        *,
        resume: bool,
        checkpoint: str | Path | None = None,
        resume_flags: Sequence[str] = (),
    ) -> JobSession:
        """The ``with`` block that runs the job (see :class:`JobSession`).

        Parameters
        ----------
        out : str or Path
            The command's ``--out``.
        resume : bool
            Whether ``--resume`` was given (without it, discarded chunks are noted on stderr).
        checkpoint : str or Path, optional
            The checkpoint folder (default ``out``).
        resume_flags : sequence of str
            Flags the resume command must repeat (e.g. ``["--dask-workers", "2"]``).
        """
        return JobSession(self, Path(out), Path(checkpoint or out), tuple(resume_flags), resume)


class JobSession:
    """A job running under :class:`~pm_mujoco.jobs.checkpoint.StopOnSignals`; build it with
    :meth:`ResumableJob.session`.

    Attributes
    ----------
    stop : StopOnSignals
        To pass to the job (inside the ``with`` block).
    exit_code : int or None
        ``128 + signal number`` once the job was stopped and reported, else ``None``.
    """

    def __init__(self, job: ResumableJob, out: Path, checkpoint: Path, resume_flags: tuple, resume: bool) -> None:
        self.job = job
        self.out = out
        self.checkpoint = checkpoint
        self.resume_flags = resume_flags
        self.resume = resume
        self.stop = StopOnSignals()
        self.exit_code: int | None = None

    def __enter__(self) -> JobSession:
        if not self.resume:
            self.job.note_discarded(self.checkpoint)
        self.stop.__enter__()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.stop.__exit__(exc_type, exc, tb)
        if isinstance(exc, Interrupted):
            self.report(exc)
            return True
        if isinstance(exc, CheckpointError):
            raise ValueError(self.job.refusal(exc, self.checkpoint)) from None
        return False

    def report(self, exc: Interrupted) -> int:
        """Write the interrupt's line to stderr (once) and return its exit code."""
        if self.exit_code is None:
            command = ["pm-mujoco", self.job.command, "--out", str(self.out), "--resume", *self.resume_flags]
            sys.stderr.write(f"pm-mujoco {self.job.command}: {exc}; resume with: {shlex.join(command)}\n")
            sys.stderr.flush()
            self.exit_code = exc.exit_code
        return self.exit_code

    def check(self) -> None:
        """Raise :class:`~pm_mujoco.jobs.checkpoint.Interrupted` if a stop was asked for after the job's
        last chunk (before its slow extras, e.g. plots): every chunk is kept."""
        n = len(list((self.checkpoint / "chunks").glob("*.npz")))
        self.stop.check(kept=n, total=n, directory=self.checkpoint)
