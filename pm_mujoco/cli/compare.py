"""``pm-mujoco compare``: every controller on every suite task and plant set, via dm_control.

Runs NDOBC, NDOBC without observer, PID and the constant gravity-holding pressure (all built
on set C with :func:`controllers.make_controller`'s defaults) through each task of
:mod:`pm_mujoco.envs.suite` on plants C, C1 and C2; prints a table (return, RMS and max error in
mm) and writes ``compare.png``, ``compare.csv`` and ``compare.md`` to ``--out``. See
:mod:`pm_mujoco.jobs.compare` for the definitions.

Each finished episode is saved to ``--out`` at once (``manifest.json``, ``chunks/``,
:mod:`pm_mujoco.jobs.checkpoint`). Ctrl-C (SIGINT) or SIGTERM stops within an environment step,
keeps the finished episodes and prints how to resume; ``--resume`` continues in the same
``--out`` (settings left out are those of the interrupted comparison, settings given must
match them) and writes the same ``compare.csv`` and ``compare.md`` as an uninterrupted run.

Exit codes: 0 success, 1 ``--verify`` found a deviation, 2 bad arguments (or a ``--resume``
that does not match), 130 stopped by SIGINT, 143 stopped by SIGTERM.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from pathlib import Path

from pm_mujoco.cli.common import (
    add_friction_argument,
    add_muscle_arguments,
    add_physics_argument,
    controller_arg,
    muscle_spec,
    prepare_out,
)
from pm_mujoco.core.rig_profile import add_rig_arguments, rig_from_args
from pm_mujoco.jobs.runner import ResumableJob, Setting

__all__ = ["add_parser", "run"]

#: The settings of a comparison (argparse dest, flag, run_comparison argument, default; the
#: lists of controllers, tasks and plants default to all, known in :func:`run`) and its checkpoint.
JOB = ResumableJob(
    "compare",
    kind="compare",
    noun="comparison",
    settings=(
        Setting("controllers", "--controllers", "controllers"),
        Setting("tasks", "--tasks", "tasks"),
        Setting("plants", "--plants", "plants"),
        Setting("duration", "--duration", "duration_s", 10.0),
        Setting("seed", "--seed", "seed", 0),
        Setting("backend", "--backend", "backend", "native"),
        Setting("verify", "--verify", "verify", False),
        Setting("model", "--model", "model", "C"),
    ),
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``compare`` and its options (cheap: dm_control is only imported by :func:`run`)."""
    from controllers import CONTROLLER_KINDS
    from pm_mujoco.sim.model import BACKENDS

    parser = subparsers.add_parser(
        "compare",
        help="compare the controllers on every suite task and plant (dm_control environment)",
        description=(
            "Run NDOBC, NDOBC without observer, PID, a constant gravity-holding pressure and pyadrc's ADRC (all built "
            "on set C with their default gains) through every pm_mujoco.envs.suite task on plants C, C1 and "
            "C2; print a table (return, RMS and max error in mm over t >= 1 s) and write compare.png, "
            "compare.csv and compare.md to --out."
        ),
    )
    parser.add_argument(
        "--controllers",
        "--controller",
        nargs="+",
        type=controller_arg,
        default=None,
        metavar="KIND",
        help=f"controller kinds or plug-ins FILE.py:FACTORY (default: all of {', '.join(CONTROLLER_KINDS)})",
    )
    parser.add_argument(
        "--tasks",
        nargs="+",
        default=None,
        metavar="TASK",
        help="suite tasks (default: all registered: step, sine, random_steps, chirp)",
    )
    parser.add_argument(
        "--plants",
        nargs="+",
        default=None,
        metavar="SET",
        help="plant coefficient sets, of C, C1, C2, or muscle JSON files (default: C C1 C2)",
    )
    add_muscle_arguments(parser, plant=False, resolve=False)
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="episode length [s] (default 10)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the random_steps targets (default 0)")
    parser.add_argument("--backend", choices=BACKENDS, default=None, help="force path (default native)")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/compare"),
        metavar="DIR",
        help="output directory for compare.png/.csv/.md (default results/compare)",
    )
    parser.add_argument(
        "--gains",
        nargs="+",
        default=None,
        metavar="FILE.json",
        help="gains files of `pm-mujoco tune`, one per controller, instead of its default gains "
        "(passed to the suite tasks as task_kwargs gains_file)",
    )
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG")
    parser.add_argument(
        "--verify",
        action="store_true",
        default=None,
        help="also run the direct closed loop and report max |x_env - x_direct| (exit 1 if > 1e-9 m)",
    )
    parser.add_argument("--quiet", action="store_true", help="print only the table")
    parser.add_argument(
        "--resume",
        action="store_true",
        help=(
            "continue the interrupted comparison in --out: finished episodes are loaded, the others run; "
            "settings left out are taken from it, settings given must match it"
        ),
    )
    add_friction_argument(parser)
    add_rig_arguments(parser)
    add_physics_argument(parser, default=None)
    parser.set_defaults(run=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Execute ``compare``; returns the exit code."""
    with warnings.catch_warnings():
        # dm_control probes GLFW at import; headless, that only warns (nothing here renders).
        warnings.filterwarnings("ignore", message=".*DISPLAY environment variable is missing")
        from pm_mujoco.jobs.compare import (
            PLANTS,
            TASKS,
            VERIFY_TOLERANCE_M,
            checked_gains_files,
            format_table,
            plot_episodes,
            run_comparison,
            write_csv,
            write_markdown,
        )
    from controllers import CONTROLLER_KINDS

    defaults = {"controllers": list(CONTROLLER_KINDS), "tasks": list(TASKS), "plants": list(PLANTS)}
    settings = JOB.settings(args, args.out, defaults)
    duration = settings["duration_s"]
    if not (math.isfinite(duration) and 0.0 < duration <= 1000.0):
        raise ValueError(f"--duration: must be in (0, 1000] s, got {duration!r}")
    out: Path = args.out
    gains_files = args.gains
    if gains_files is None and args.resume:  # those of the interrupted comparison
        gains_files = JOB.stored(out).get("task_kwargs", {}).get("gains_file")
    task_kwargs = {} if gains_files is None else {"gains_file": [str(p) for p in gains_files]}
    rig = rig_from_args(args)
    if not rig.is_ideal:  # the suite tasks on the rig profile, every controller with its rig preset
        task_kwargs["rig"] = rig
    physics = args.physics
    if physics is None and args.resume:  # that of the interrupted comparison
        physics = JOB.stored(out).get("task_kwargs", {}).get("physics")
    if physics not in (None, "seed"):  # the seed's physics stays out of the settings: old checkpoints resume
        task_kwargs["physics"] = physics
    spec = muscle_spec(settings["model"], "--model")
    model = spec.muscle
    for plant in settings["plants"]:
        muscle_spec(plant, "--plants")
    friction = None
    if args.friction_comp:  # the friction of the controllers' model (its file's, else set C's)
        from pm_mujoco.core.friction import FrictionModel

        friction = FrictionModel.from_spec(spec)
    elif args.resume:  # that of the interrupted comparison
        stored = JOB.stored(out).get("task_kwargs", {}).get("friction_comp")
        if stored is not None:
            from pm_mujoco.core.friction import as_friction_model

            friction = as_friction_model(stored, "--friction-comp")
    if friction is not None:
        task_kwargs["friction_comp"] = friction
    if args.gains is not None:
        checked_gains_files(
            task_kwargs["gains_file"], settings["controllers"], flag="--gains", rig=rig, model=model, friction=friction
        )
    prepare_out(out)

    t0 = time.perf_counter()
    with JOB.session(out, resume=args.resume) as session:
        episodes = run_comparison(
            settings["controllers"],
            settings["tasks"],
            settings["plants"],
            duration_s=duration,
            seed=settings["seed"],
            backend=settings["backend"],
            verify=settings["verify"],
            task_kwargs=task_kwargs,
            progress=not args.quiet,
            checkpoint=out,
            resume=args.resume,
            stop=session.stop,
            model=settings["model"],
        )
        wall = time.perf_counter() - t0
        print(format_table(episodes))
        files = [write_csv(episodes, out / "compare.csv")]
        title = "Controller comparison (pm_mujoco.envs.suite)"
        files.append(write_markdown(episodes, out / "compare.md", title=title))
        if not args.no_plot:  # a signal after the last episode: the tables are written, the plot skipped
            session.check()
            files.append(plot_episodes(episodes, out / "compare.png"))
    if session.exit_code is not None:
        return session.exit_code
    if not args.quiet:
        print(f"\n{len(episodes)} episodes of {duration:g} s in {wall:.1f} s; wrote " + ", ".join(map(str, files)))
    if settings["verify"]:
        worst = max(ep.direct_max_dx_m for ep in episodes)
        print(f"env vs direct rollout: max |dx| = {worst:.3g} m (tolerance {VERIFY_TOLERANCE_M:g} m)")
        if not worst <= VERIFY_TOLERANCE_M:
            return 1
    return 0
