"""``pm-mujoco sweep``: every controller over the +-10 % corners, a Monte Carlo sample and a friction grid.

Examples
--------
::

    pm-mujoco sweep                                    # everything, 10 s runs, results/sweep/
    pm-mujoco sweep --controllers ndobc,pid --monte-carlo 500 --seed 3
    pm-mujoco sweep --dask-workers 4                   # a local Dask cluster (extra `distributed`)
    pm-mujoco sweep --scheduler tcp://host:8786        # an existing Dask cluster

Writes ``summary.json`` (configuration, summary, every run), ``runs.csv``,
``distributions.png`` and ``worst_trajectories.png`` to ``--out``, and prints the summary
table (mm): per controller and reference the worst case, median and 95th percentile of the
RMS and max error, and the worst corner. Definitions: :mod:`pm_mujoco.jobs.sweep`.

Each finished task is saved to ``--out`` as it arrives (``manifest.json`` and
``chunks/<task>.npz``, :mod:`pm_mujoco.jobs.checkpoint`). Ctrl-C (SIGINT) or SIGTERM stops the
sweep within a control period of the task in progress, keeps the finished tasks and prints
how to resume; ``--resume`` continues in the same ``--out`` and gives exactly the result of
an uninterrupted run. With ``--resume`` the settings default to those of the interrupted
sweep; a setting given that differs from them is refused.

Exit codes: 0 success (failed runs are results, not errors), 2 bad arguments (or a
``--resume`` that does not match), 130 stopped by SIGINT, 143 stopped by SIGTERM.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from pm_mujoco.cli.common import (
    add_friction_argument,
    add_muscle_arguments,
    add_physics_argument,
    friction_from_args,
    note_one_lane_plugins,
    prepare_out,
)
from pm_mujoco.core.rig_profile import add_rig_arguments, rig_from_args
from pm_mujoco.jobs.checkpoint import Interrupted
from pm_mujoco.jobs.runner import ResumableJob, Setting
from pm_mujoco.jobs.sweep import SweepConfig, plot_distributions, plot_worst_trajectories, run_sweep

__all__ = ["add_parser", "run"]

#: The sweep's settings (argparse dest, flag, SweepConfig field, default) and its checkpoint.
JOB = ResumableJob(
    "sweep",
    kind="sweep",
    noun="sweep",
    settings=(
        Setting("controllers", "--controllers", "controllers", None),
        Setting("preset", "--preset", "preset", "100hz"),
        Setting("references", "--references", "references", ("step", "sine")),
        Setting("spread", "--spread", "spread", 0.1),
        Setting("monte_carlo", "--monte-carlo", "n_monte_carlo", 100),
        Setting("seed", "--seed", "seed", 0),
        Setting("coulomb", "--coulomb", "coulomb_grid_n", (0.0, 1.0, 2.0, 5.0, 10.0)),
        Setting("viscous", "--viscous", "viscous_grid_ns_per_m", (0.0, 5.0, 20.0)),
        Setting("duration", "--duration", "duration_s", 10.0),
        Setting("rate", "--rate", "control_rate_hz", 100.0),
        Setting("t_start", "--t-start", "t_start_s", 1.0),
        Setting("chunk_size", "--chunk-size", "chunk_size", 64),
    ),
)


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"must be comma-separated finite numbers, got {text!r}")
    return values


def _names(text: str) -> tuple[str, ...]:
    values = tuple(v.strip() for v in text.split(",") if v.strip())
    if not values:
        raise argparse.ArgumentTypeError(f"must be comma-separated names, got {text!r}")
    return values


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``sweep`` subcommand."""
    from controllers.presets import CONTROLLER_KINDS, PRESETS

    p = subparsers.add_parser(
        "sweep",
        help="robustness sweep: corners, Monte Carlo and friction grid for every controller",
        description=(
            "Run every controller against the 64 corners of the +-SPREAD box of the six Table 1 "
            "coefficients, a seeded Monte Carlo sample of that box and a Coulomb x viscous friction "
            "grid, on each reference, in the batched closed loop. Prints per controller and reference "
            "the worst case, median and 95th percentile of RMS and max error and the worst corner; "
            "writes JSON, CSV and plots to --out. Each finished task is saved in --out at once; Ctrl-C or "
            "SIGTERM stops the sweep (exit 130 or 143) and --resume continues it, with the same result as "
            "an uninterrupted run."
        ),
    )
    p.add_argument(
        "--controllers",
        "--controller",
        type=_names,
        default=None,
        metavar="K1,K2",
        help=f"controller kinds or plug-ins FILE.py:FACTORY (default all: {','.join(CONTROLLER_KINDS)})",
    )
    p.add_argument(
        "--preset", choices=PRESETS, default=None, help="gain set (default rig with a rig profile, else 100hz)"
    )
    p.add_argument("--references", type=_names, default=None, metavar="R1,R2", help="default step,sine")
    p.add_argument("--spread", type=float, default=None, help="half-width of the coefficient box (default 0.1)")
    p.add_argument("--monte-carlo", type=int, default=None, metavar="N", help="Monte Carlo samples (default 100)")
    p.add_argument("--seed", type=int, default=None, help="Monte Carlo seed (default 0)")
    p.add_argument(
        "--coulomb",
        type=_floats,
        default=None,
        metavar="N,..",
        help="friction grid [N] (default 0,1,2,5,10)",
    )
    p.add_argument(
        "--viscous", type=_floats, default=None, metavar="NS/M,..", help="friction grid [N*s/m] (default 0,5,20)"
    )
    p.add_argument("--duration", type=float, default=None, metavar="S", help="run length [s] (default 10)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ", help="control rate [Hz] (default 100)")
    p.add_argument("--t-start", type=float, default=None, metavar="S", help="metrics window start [s] (default 1)")
    p.add_argument(
        "--chunk-size", type=int, default=None, metavar="N", help="plants per task and checkpoint chunk (default 64)"
    )
    p.add_argument(
        "--nthread",
        type=int,
        default=None,
        help="threads per batched loop (default min(2, CPUs); 1 with --dask-workers)",
    )
    p.add_argument(
        "--gains",
        type=Path,
        action="append",
        default=None,
        metavar="FILE.json",
        help="gains of one controller from a gains.json of `pm-mujoco tune` instead of its preset (repeatable)",
    )
    p.add_argument("--out", type=Path, default=Path("results/sweep"), metavar="DIR", help="default results/sweep")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG files")
    p.add_argument(
        "--resume",
        action="store_true",
        help=(
            "continue the interrupted sweep in --out: finished tasks are loaded, the others run; "
            "settings left out are taken from it, settings given must match it"
        ),
    )
    progress = p.add_mutually_exclusive_group()
    progress.add_argument("--progress", dest="progress", action="store_true", default=None, help="progress bar")
    progress.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    dask = p.add_mutually_exclusive_group()
    dask.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:8786)")
    dask.add_argument("--dask-workers", type=int, metavar="N", help="run on a local Dask cluster of N workers")
    add_muscle_arguments(p)
    add_friction_argument(p)
    add_rig_arguments(p)
    add_physics_argument(p, default=None)
    p.set_defaults(run=run)
    return p


def _friction(args: argparse.Namespace):
    """``--friction-comp``'s friction model; with ``--resume`` and no flag, the interrupted sweep's."""
    friction = friction_from_args(args)
    if friction is None and args.resume:
        stored = JOB.stored(args.out).get("friction")
        if stored is not None:
            from pm_mujoco.core.friction import friction_model

            friction = friction_model(**stored)
    return friction


def _file_gains(args: argparse.Namespace, settings: dict, rig=None, friction=None) -> dict | None:
    """Gains by controller kind from ``--gains`` files (checked against the sweep); with ``--resume``
    and no ``--gains``, those of the interrupted sweep."""
    from controllers import CONTROLLER_KINDS
    from pm_mujoco.design.gains_file import check_gains_files

    if not args.gains:
        if args.resume:
            return JOB.stored(args.out).get("gains")
        return None
    _files, gains = check_gains_files(
        args.gains,
        settings["controllers"] or CONTROLLER_KINDS,
        control_rate_hz=settings["control_rate_hz"],
        model=args.model.muscle,
        rig=rig,
        preset=settings.get("preset"),
        job="swept",
        friction=friction,
    )
    return gains


def run(args: argparse.Namespace) -> int:
    """Execute ``pm-mujoco sweep``; returns the exit code."""
    settings = JOB.settings(args, args.out)
    rig = rig_from_args(args)
    if not rig.is_ideal and args.preset is None:
        settings["preset"] = "rig"
    plant, model = args.plant, args.model
    note_one_lane_plugins(settings.get("controllers"), "sweep")
    friction = _friction(args)
    physics = args.physics
    if physics is None:  # left out: that of the interrupted sweep, else the seed's
        physics = JOB.stored(args.out).get("physics", "seed") if args.resume else "seed"
    config = SweepConfig(
        **settings,
        rig=None if rig.is_ideal else rig,
        physics=physics,
        base_plant=plant.plant_config(),
        model=None if model.label == "C" else model.muscle,
        gains=_file_gains(args, settings, rig, friction),
        friction=friction,
        # A local Dask cluster has one single-threaded process per worker.
        nthread=1 if args.nthread is None and args.dask_workers is not None else args.nthread,
    )
    if config.t_start_s + 1.0 / config.control_rate_hz > config.duration_s + 1e-12:
        raise ValueError(f"--duration {config.duration_s:g} s leaves fewer than 2 samples at t >= --t-start")
    if args.dask_workers is not None and args.dask_workers < 1:
        raise ValueError(f"--dask-workers: must be >= 1, got {args.dask_workers}")
    prepare_out(args.out)
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    options = {"progress": progress, "checkpoint": args.out, "resume": args.resume}

    if args.scheduler is not None:
        resume_flags = ["--scheduler", args.scheduler]
    elif args.dask_workers is not None:
        resume_flags = ["--dask-workers", str(args.dask_workers)]
    else:
        resume_flags = []

    with JOB.session(args.out, resume=args.resume, resume_flags=resume_flags) as session:
        stop = session.stop
        if args.scheduler is None and args.dask_workers is None:
            result = run_sweep(config, stop=stop, **options)
        else:
            from pm_mujoco.jobs.distributed import dask_client

            try:
                client = dask_client(args.scheduler) if args.scheduler else dask_client(n_workers=args.dask_workers)
            except ImportError as exc:
                raise ValueError(str(exc)) from None
            with client:
                try:
                    executor = client.get_executor()
                    result = run_sweep(config, executor=executor, stop=stop, broadcast=client.run, **options)
                except Interrupted as exc:  # report before the cluster takes its time to close
                    return session.report(exc)

        files = [result.to_json(args.out / "summary.json"), result.to_csv(args.out / "runs.csv")]
        if not args.no_plots:
            session.check()  # a signal after the last task: the results are written, the plots skipped
            files.append(plot_distributions(result, args.out / "distributions.png"))
            files.append(plot_worst_trajectories(result, args.out / "worst_trajectories.png"))
    if session.exit_code is not None:
        return session.exit_code
    n_runs = result.rms_mm.size
    sys.stdout.write(
        f"sweep: {len(result.cases)} plants x {len(result.controller_names)} controllers x "
        f"{len(result.references)} references = {n_runs} runs of {config.duration_s:g} s "
        f"({config.control_rate_hz:g} Hz, metrics over t >= {config.t_start_s:g} s; errors in mm)\n"
    )
    sys.stdout.write(result.format_table() + "\n")
    sys.stdout.write("wrote " + ", ".join(str(f) for f in files) + "\n")
    return 0
