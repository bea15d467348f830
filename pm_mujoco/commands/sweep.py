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
RMS and max error, and the worst corner. Definitions: :mod:`pm_mujoco.sweep`.

Exit codes: 0 success (failed runs are results, not errors), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..sweep import SweepConfig, plot_distributions, plot_worst_trajectories, run_sweep
from . import prepare_out

__all__ = ["add_parser", "run"]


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
    from controllers.presets import CONTROLLER_KINDS, NDOBC_PRESETS

    p = subparsers.add_parser(
        "sweep",
        help="robustness sweep: corners, Monte Carlo and friction grid for every controller",
        description=(
            "Run every controller against the 64 corners of the +-SPREAD box of the six Table 1 "
            "coefficients, a seeded Monte Carlo sample of that box and a Coulomb x viscous friction "
            "grid, on each reference, in the batched closed loop. Prints per controller and reference "
            "the worst case, median and 95th percentile of RMS and max error and the worst corner; "
            "writes JSON, CSV and plots to --out."
        ),
    )
    p.add_argument(
        "--controllers",
        type=_names,
        default=None,
        metavar="K1,K2",
        help=f"controller kinds (default all: {','.join(CONTROLLER_KINDS)})",
    )
    p.add_argument("--preset", choices=tuple(NDOBC_PRESETS), default="100hz", help="NDOBC gains (default 100hz)")
    p.add_argument("--references", type=_names, default=("step", "sine"), metavar="R1,R2", help="default step,sine")
    p.add_argument("--spread", type=float, default=0.1, help="half-width of the coefficient box (default 0.1)")
    p.add_argument("--monte-carlo", type=int, default=100, metavar="N", help="Monte Carlo samples (default 100)")
    p.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (default 0)")
    p.add_argument(
        "--coulomb",
        type=_floats,
        default=(0.0, 1.0, 2.0, 5.0, 10.0),
        metavar="N,..",
        help="friction grid [N]",
    )
    p.add_argument("--viscous", type=_floats, default=(0.0, 5.0, 20.0), metavar="NS/M,..", help="friction grid [N*s/m]")
    p.add_argument("--duration", type=float, default=10.0, metavar="S", help="run length [s] (default 10)")
    p.add_argument("--rate", type=float, default=100.0, metavar="HZ", help="control rate [Hz] (default 100)")
    p.add_argument("--t-start", type=float, default=1.0, metavar="S", help="metrics window start [s] (default 1)")
    p.add_argument("--chunk-size", type=int, default=256, metavar="N", help="plants per task (default 256)")
    p.add_argument(
        "--nthread",
        type=int,
        default=None,
        help="threads per batched loop (default min(2, CPUs); 1 with --dask-workers)",
    )
    p.add_argument("--out", type=Path, default=Path("results/sweep"), metavar="DIR", help="default results/sweep")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG files")
    progress = p.add_mutually_exclusive_group()
    progress.add_argument("--progress", dest="progress", action="store_true", default=None, help="progress bar")
    progress.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    dask = p.add_mutually_exclusive_group()
    dask.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:8786)")
    dask.add_argument("--dask-workers", type=int, metavar="N", help="run on a local Dask cluster of N workers")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Execute ``pm-mujoco sweep``; returns the exit code."""
    kwargs = {}
    if args.controllers is not None:
        kwargs["controllers"] = args.controllers
    config = SweepConfig(
        preset=args.preset,
        references=args.references,
        spread=args.spread,
        n_monte_carlo=args.monte_carlo,
        seed=args.seed,
        coulomb_grid_n=args.coulomb,
        viscous_grid_ns_per_m=args.viscous,
        duration_s=args.duration,
        control_rate_hz=args.rate,
        t_start_s=args.t_start,
        chunk_size=args.chunk_size,
        # A local Dask cluster has one single-threaded process per worker.
        nthread=1 if args.nthread is None and args.dask_workers is not None else args.nthread,
        **kwargs,
    )
    if args.t_start + 1.0 / args.rate > args.duration + 1e-12:
        raise ValueError(f"--duration {args.duration:g} s leaves fewer than 2 samples at t >= --t-start")
    prepare_out(args.out)
    progress = sys.stderr.isatty() if args.progress is None else args.progress

    if args.scheduler is None and args.dask_workers is None:
        result = run_sweep(config, progress=progress)
    else:
        from ..distributed import dask_client

        if args.dask_workers is not None and args.dask_workers < 1:
            raise ValueError(f"--dask-workers: must be >= 1, got {args.dask_workers}")
        try:
            client = dask_client(args.scheduler) if args.scheduler else dask_client(n_workers=args.dask_workers)
        except ImportError as exc:
            raise ValueError(str(exc)) from None
        with client:
            result = run_sweep(config, executor=client.get_executor(), progress=progress)

    files = [result.to_json(args.out / "summary.json"), result.to_csv(args.out / "runs.csv")]
    if not args.no_plots:
        files.append(plot_distributions(result, args.out / "distributions.png"))
        files.append(plot_worst_trajectories(result, args.out / "worst_trajectories.png"))
    n_runs = result.rms_mm.size
    sys.stdout.write(
        f"sweep: {len(result.cases)} plants x {len(result.controller_names)} controllers x "
        f"{len(result.references)} references = {n_runs} runs of {config.duration_s:g} s "
        f"({config.control_rate_hz:g} Hz, metrics over t >= {config.t_start_s:g} s; errors in mm)\n"
    )
    sys.stdout.write(result.format_table() + "\n")
    sys.stdout.write("wrote " + ", ".join(str(f) for f in files) + "\n")
    return 0
