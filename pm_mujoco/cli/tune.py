"""``pm-mujoco tune``: design a controller's gains by the project's tuning procedure.

Examples
--------
::

    pm-mujoco tune --controller ndobc --out results/tune_ndobc        # designed, 10-30 s
    pm-mujoco tune --controller pid --model C1 --out results/tune_pid_c1
    pm-mujoco tune --controller ndobc --method search --out results/s  # the search: the shipped 100hz preset
    pm-mujoco rollout --gains results/tune_ndobc/gains.json           # use the result

By default (``--method design``, for ndobc, pid, pid-plain and adrc in the ideal loop and for
ndobc and pid on a rig profile; :func:`pm_mujoco.jobs.tune.default_method`) the gains are
derived from the model (:mod:`pm_mujoco.design.gain_design`, with ``--rig``
:mod:`pm_mujoco.design.rig_design`: pole placement on the sampled loop, a small bandwidth
sweep, the same verification; nothing is checkpointed). ``--method search`` (the default for
plug-ins and with ``--resume``) runs :func:`pm_mujoco.design.tuning.tune` (Nelder-Mead, batched
engine, minutes) from the controller's documented start
(:data:`pm_mujoco.jobs.tune.TUNING_SETUPS`). Either way the gains are for the controller's
model ``--model`` at ``--rate``, and ``tune`` writes ``gains.json``
(:mod:`pm_mujoco.design.gains_file`: the gains with units, the model, the rate, the radius
limit used) and ``report.md`` (radius limit, distinct rejected candidates, the 64-corner
verification table for the sine and the step) to ``--out``, and the same verification as a
figure, ``verification.png``. ``--friction-comp`` tunes the controller with friction in its
model (:mod:`pm_mujoco.core.friction`, from ``--model``); ``gains.json`` records it, and a run
with the file must use the same (``--friction-comp`` again).

The uncertainty box (the corners of the radius check and of the verification) is ``--box PCT``
[%] per coefficient when given; else, for a ``--model`` muscle file with ``ci95_relative``
(written by ``pm-mujoco identify``), each coefficient's 95 % confidence half-width x 3, at least
+-2 % (:func:`pm_mujoco.jobs.tune.tuning_box`); else +-10 % (set C, C1, C2). ``report.md`` and
``gains.json`` (``tuning.box``) give the box used per coefficient.

The three files are always written: the gains that meet the margin, or, when no candidate
passes the verification under any radius limit, the best effort
(:func:`pm_mujoco.design.tuning.tune`, step 6): ``gains.json`` then says ``"verdict": "best
effort"`` (``rollout --gains`` uses it with a warning) and ``report.md`` lists the failing
corners and by how much.

The search saves every radius, cost and verification to ``--out`` as soon as it is computed
(``manifest.json``, ``chunks/``; :mod:`pm_mujoco.jobs.tune`). Ctrl-C (SIGINT) or SIGTERM
stops within a control period, keeps what was computed and prints how to resume;
``--resume`` continues in the same ``--out`` and writes the same ``gains.json`` and
``report.md`` as an uninterrupted run. With ``--resume`` the settings default to those of
the interrupted tuning; a setting given that differs is refused.

``--physics`` takes only ``seed``: every candidate is judged by the spectral radius of the
linearised loop, whose state has no chamber, regulator or hysteresis
(:func:`pm_mujoco.cli.common.refuse_linearised_physics`); a tuned gain set is checked on the
realistic plant by ``rollout --gains ... --physics realistic``.

Exit codes: 0 the gains meet the margin, 3 best effort (no candidate passed the verification
under any radius limit; the files are written), 2 bad arguments (or a ``--resume`` that does
not match), 130 stopped by SIGINT, 143 stopped by SIGTERM.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from controllers.plugin import is_plugin_spec
from pm_mujoco.cli.common import (
    add_friction_argument,
    add_muscle_arguments,
    add_physics_argument,
    muscle_spec,
    prepare_out,
    refuse_linearised_physics,
)
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.rig_profile import add_rig_arguments, rig_flags_given, rig_from_args
from pm_mujoco.jobs.checkpoint import atomic_write_bytes
from pm_mujoco.jobs.runner import ResumableJob, Setting

__all__ = ["add_parser", "run"]

#: The settings of a tuning (argparse dest, flag, key in the checkpoint's ``tune`` config, default)
#: and its checkpoint.
JOB = ResumableJob(
    "tune",
    kind="tune",
    noun="tuning",
    settings=(
        Setting("controller", "--controller", "controller", None),
        Setting("model", "--model", "model", "C"),
        Setting("rate", "--rate", "control_rate_hz", 100.0),
        Setting("max_evaluations", "--max-evaluations", "max_evaluations", None),
        Setting("rig_profile", "--rig", "rig_profile", None),
        Setting("box_pct", "--box", "box_pct", None),
    ),
)


def _tunable(text: str) -> str:
    """argparse type of tune's ``--controller``: a tuned kind; a plug-in is refused in one line."""
    from pm_mujoco.jobs.tune import setup_for

    try:
        setup_for(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("Parameter `controller`: ")) from None
    return text


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``tune`` subcommand."""
    from pm_mujoco.jobs.tune import TUNING_SETUPS

    p = subparsers.add_parser(
        "tune",
        help="design a controller's gains by the project's tuning procedure (gains.json, report.md, verification.png)",
        description=(
            "Tune a controller's gains for the model: stable with a margin on the 64 corners of the box about "
            "the model, best worst-case sine RMS over the model and its x0.9/x1.1 sets, verified by rollouts on "
            "all corners. By design (pole placement and a small bandwidth sweep, seconds; the default for ndobc, "
            "pid, pid-plain, adrc in the ideal loop) or by the Nelder-Mead search of pm_mujoco.design.tuning "
            "(--method search, minutes; the default on a rig and for plug-ins). Writes --out/gains.json (for "
            "rollout/compare/sweep --gains), --out/report.md and --out/verification.png. The search saves each "
            "computation in --out at once; "
            "Ctrl-C or SIGTERM stops (exit 130 or 143) and --resume continues with the same result. The files are "
            "always written: exit 0 when the gains meet the margin, exit 3 for a best effort (no candidate passed; "
            "report.md lists the failing corners)."
        ),
    )
    p.add_argument(
        "--controller",
        type=_tunable,
        default=None,
        metavar="{" + ",".join(TUNING_SETUPS) + ",FILE.py:FACTORY}",
        help="controller to tune (required)",
    )
    add_muscle_arguments(p, plant=False, resolve=False)
    p.add_argument("--rate", type=float, default=None, metavar="HZ", help="control rate [Hz] (default 100)")
    p.add_argument(
        "--max-evaluations",
        type=int,
        default=None,
        metavar="N",
        help=(
            "the search's Nelder-Mead budget per radius limit (default 100, the shipped gains' budget; smaller is "
            "quicker); --method search only"
        ),
    )
    p.add_argument(
        "--box",
        dest="box_pct",
        type=float,
        default=None,
        metavar="PCT",
        help=(
            "uncertainty box: +-PCT %% on every coefficient, in (0, 50] (default: from a --model muscle file's "
            "ci95_relative x 3, at least +-2 %%; else +-10 %%)"
        ),
    )
    p.add_argument(
        "--method",
        choices=("search", "design"),
        default=None,
        help=(
            "design: pole placement from the model (the default for ndobc, pid, pid-plain, adrc in the ideal "
            "loop, ndobc and pid on --rig); search: Nelder-Mead (the default for plug-ins and with --resume)"
        ),
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output and checkpoint folder")
    p.add_argument(
        "--resume",
        action="store_true",
        help=(
            "continue the interrupted tuning in --out: computed steps are loaded, the others run; "
            "settings left out are taken from it, settings given must match it"
        ),
    )
    p.add_argument("--verbose", action="store_true", help="one line per evaluation and verification on stderr")
    progress = p.add_mutually_exclusive_group()
    progress.add_argument("--progress", dest="progress", action="store_true", default=None, help="progress counter")
    progress.add_argument("--no-progress", dest="progress", action="store_false", help="no progress counter")
    add_rig_arguments(p)
    add_friction_argument(p)
    add_physics_argument(p)  # seed only: the tuning's radii are of the linearised loop (refuse_linearised_physics)
    p.set_defaults(run=run)
    return p


def _friction(args: argparse.Namespace, spec, kind: str):
    """``--friction-comp``'s friction model from the ``--model`` muscle ``spec`` (its file's friction, else
    set C's); with ``--resume`` and no flag, the interrupted tuning's; ``None`` without."""
    from controllers.presets import FRICTION_KINDS
    from pm_mujoco.core.friction import FrictionModel, friction_model

    if args.friction_comp:
        if kind not in FRICTION_KINDS:
            raise ValueError(f"--friction-comp: {kind} has no model along the reference (ndobc, pid only)")
        return FrictionModel.from_spec(spec)
    if args.resume:
        stored = JOB.stored(args.out).get("friction")
        if stored is not None:
            return friction_model(**stored)
    return None


def _rig_profile_arg(args: argparse.Namespace):
    """The rig flags as the ``rig_profile`` setting: ``None`` if none is given (the setting is
    then the default or the checkpoint's), else the profile's fields (``{}`` for the ideal loop)."""
    if not rig_flags_given(args):
        return None
    rig = rig_from_args(args)
    return {} if rig.is_ideal else rig.as_dict()


def _settings(args: argparse.Namespace) -> dict:
    """The tuning's settings from the flags; with ``--resume`` those left out come from ``--out``."""
    args.rig_profile = _rig_profile_arg(args)
    if not args.resume and args.controller is None:
        raise ValueError("--controller: required (e.g. ndobc or pid), unless --resume")
    settings = JOB.settings(args, args.out)
    stored = JOB.stored(args.out) if args.resume else settings
    if args.rig_profile is not None and args.rig_profile != stored["rig_profile"]:
        there, now = (_profile_text(p) for p in (stored["rig_profile"], args.rig_profile))
        raise ValueError(
            f"--rig: the tuning in {str(args.out)!r} was run on {there}, the flags give {now}; leave the rig "
            "flags out to resume it, or drop --resume to start over"
        )
    return settings


def _profile_text(profile: dict) -> str:
    """A ``rig_profile`` setting in words (``{}``: the ideal loop)."""
    if not profile:
        return "the ideal loop"
    return "the rig profile " + ", ".join(f"{k}={v}" for k, v in sorted(profile.items()))


def _method(args: argparse.Namespace, kind: str, rig, settings: dict) -> str:
    """``--method``, else :func:`~pm_mujoco.jobs.tune.default_method` (``search`` with ``--resume``:
    only the search is checkpointed); the design refuses ``--resume`` and ``--max-evaluations``."""
    from pm_mujoco.jobs.tune import default_method

    method = args.method or ("search" if args.resume else default_method(kind, rig))
    if method == "design" and args.resume:
        raise ValueError("--resume: only the search (--method search) is checkpointed; a design takes seconds")
    if method == "design" and settings["max_evaluations"] is not None:
        raise ValueError(
            f"--max-evaluations: the search's budget; {kind} is designed (--method design, the default in the ideal "
            "loop): add --method search to search"
        )
    return method


def run(args: argparse.Namespace) -> int:
    """Execute ``pm-mujoco tune``; returns the exit code."""
    refuse_linearised_physics(args, "tune")
    from pm_mujoco.core.params import PlantConfig, check_range
    from pm_mujoco.core.rig_profile import Rig
    from pm_mujoco.design.gains_file import write_gains
    from pm_mujoco.jobs.tune import (
        BEST_EFFORT_EXIT,
        TUNING_SETUPS,
        gains_json,
        report_markdown,
        run_tuning,
        setup_for,
        tuning_box,
        verification_figure,
    )
    from pm_mujoco.sim.rollout import control_substeps

    settings = _settings(args)
    kind = settings["controller"]
    if kind not in TUNING_SETUPS and not is_plugin_spec(kind):
        raise ValueError(f"--controller: must be one of {', '.join(TUNING_SETUPS)} or a plug-in, got {kind!r}")
    rig = Rig(**settings["rig_profile"]) if settings["rig_profile"] else None
    try:
        setup = setup_for(kind, rig)
    except ParameterError as exc:
        raise ValueError(exc.renamed("--rig")) from None
    spec = muscle_spec(settings["model"], "--model")  # a file's friction: only with --friction-comp (the model's)
    model_name, model = spec.label, spec.muscle
    friction = _friction(args, spec, kind)
    try:
        box = tuning_box(spec.ci95_relative, settings["box_pct"])
    except ParameterError as exc:
        raise ValueError(exc.renamed("--box")) from None
    rate = check_range("control_rate_hz", settings["control_rate_hz"], 0.0, 1.0e4, low_open=True, unit="Hz")
    control_substeps(rate, PlantConfig().timestep_s)
    budget = settings["max_evaluations"]
    budget = setup.max_evaluations if budget is None else budget
    if not 1 <= budget <= 10_000:
        raise ValueError(f"--max-evaluations: must be in [1, 10000], got {budget}")
    method = _method(args, kind, rig, settings)
    out: Path = args.out
    prepare_out(out)
    if not args.resume:  # a new tuning: no result of an earlier one may stand next to its checkpoint
        for name in ("gains.json", "report.md", "verification.png"):
            (out / name).unlink(missing_ok=True)
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    log = (lambda line: sys.stderr.write(line + "\n")) if args.verbose else None

    t0 = time.perf_counter()
    with JOB.session(out, resume=args.resume) as session:
        result, _memo = run_tuning(
            kind,
            model_name=model_name,
            model=model,
            control_rate_hz=rate,
            max_evaluations=budget,
            out=out,
            resume=args.resume,
            stop=session.stop,
            log=log,
            progress=progress,
            rig=rig,
            friction=friction,
            box=box,
            method=method,
        )
    if session.exit_code is not None:
        return session.exit_code
    wall = time.perf_counter() - t0
    where = {
        "model_name": model_name,
        "control_rate_hz": rate,
        "rig": rig,
        "friction": friction,
        "box": box,
        "method": method,
    }
    files = [write_gains(out / "gains.json", gains_json(result, kind, model=model, **where))]
    report = report_markdown(result, kind, max_evaluations=budget, **where)
    files.append(atomic_write_bytes(out / "report.md", report.encode()))
    files.append(verification_figure(result, kind, model_name=model_name, path=out / "verification.png", rig=rig))
    sys.stdout.write(result.summary() + "\n")
    sys.stdout.write(f"tuned in {wall:.1f} s; wrote " + ", ".join(str(f) for f in files) + "\n")
    if not result.meets_margin:
        limits = (
            f"the design's radius limit {result.radius_limit:.2f}"
            if method == "design"
            else (f"radius limits {tuple(setup.radius_limits)}")
        )
        sys.stderr.write(
            f"pm-mujoco tune: best effort: no candidate passed the verification under {limits}; "
            f"{len(result.failures)} checks fail (see {out / 'report.md'}); exit {BEST_EFFORT_EXIT}\n"
        )
        return BEST_EFFORT_EXIT
    return 0
