"""``pm-mujoco compare``: every controller on every suite task and plant set, via dm_control.

Runs NDOBC, NDOBC without observer, PID and the constant gravity-holding pressure (all built
on set C with :func:`controllers.make_controller`'s defaults) through each task of
:mod:`pm_mujoco.suite` on plants C, C1 and C2; prints a table (return, RMS and max error in
mm) and writes ``compare.png``, ``compare.csv`` and ``compare.md`` to ``--out``. See
:mod:`pm_mujoco.compare` for the definitions.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from pathlib import Path

from . import prepare_out

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``compare`` and its options (cheap: dm_control is only imported by :func:`run`)."""
    from controllers import CONTROLLER_KINDS

    from ..model import BACKENDS

    parser = subparsers.add_parser(
        "compare",
        help="compare the controllers on every suite task and plant (dm_control environment)",
        description=(
            "Run NDOBC, NDOBC without observer, PID and a constant gravity-holding pressure (all built "
            "on set C with their default gains) through every pm_mujoco.suite task on plants C, C1 and "
            "C2; print a table (return, RMS and max error in mm over t >= 1 s) and write compare.png, "
            "compare.csv and compare.md to --out."
        ),
    )
    parser.add_argument(
        "--controllers",
        nargs="+",
        choices=CONTROLLER_KINDS,
        default=list(CONTROLLER_KINDS),
        metavar="KIND",
        help=f"controller kinds (default: all of {', '.join(CONTROLLER_KINDS)})",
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
        default=["C", "C1", "C2"],
        metavar="SET",
        help="plant coefficient sets, of C, C1, C2 (default: all three)",
    )
    parser.add_argument("--duration", type=float, default=10.0, metavar="S", help="episode length [s] (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random_steps targets (default 0)")
    parser.add_argument("--backend", choices=BACKENDS, default="native", help="force path (default native)")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/compare"),
        metavar="DIR",
        help="output directory for compare.png/.csv/.md (default results/compare)",
    )
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG")
    parser.add_argument(
        "--verify",
        action="store_true",
        help="also run the direct closed loop and report max |x_env - x_direct| (exit 1 if > 1e-9 m)",
    )
    parser.add_argument("--quiet", action="store_true", help="print only the table")
    parser.set_defaults(run=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Execute ``compare``; returns the exit code."""
    with warnings.catch_warnings():
        # dm_control probes GLFW at import; headless, that only warns (nothing here renders).
        warnings.filterwarnings("ignore", message=".*DISPLAY environment variable is missing")
        from ..compare import (
            TASKS,
            VERIFY_TOLERANCE_M,
            format_table,
            plot_episodes,
            run_comparison,
            write_csv,
            write_markdown,
        )

    if not (math.isfinite(args.duration) and 0.0 < args.duration <= 1000.0):
        raise ValueError(f"Parameter `--duration`: must be in (0, 1000] s, got {args.duration!r}")
    out: Path = args.out
    prepare_out(out)

    t0 = time.perf_counter()
    episodes = run_comparison(
        args.controllers,
        TASKS if args.tasks is None else args.tasks,
        args.plants,
        duration_s=args.duration,
        seed=args.seed,
        backend=args.backend,
        verify=args.verify,
        progress=not args.quiet,
    )
    wall = time.perf_counter() - t0
    print(format_table(episodes))
    files = [write_csv(episodes, out / "compare.csv")]
    files.append(write_markdown(episodes, out / "compare.md", title="Controller comparison (pm_mujoco.suite)"))
    if not args.no_plot:
        files.append(plot_episodes(episodes, out / "compare.png"))
    if not args.quiet:
        print(f"\n{len(episodes)} episodes of {args.duration:g} s in {wall:.1f} s; wrote " + ", ".join(map(str, files)))
    if args.verify:
        worst = max(ep.direct_max_dx_m for ep in episodes)
        print(f"env vs direct rollout: max |dx| = {worst:.3g} m (tolerance {VERIFY_TOLERANCE_M:g} m)")
        if not worst <= VERIFY_TOLERANCE_M:
            return 1
    return 0
