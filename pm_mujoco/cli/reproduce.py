"""``pm-mujoco reproduce``: the seed's Section 5, headless (see :mod:`pm_mujoco.jobs.reproduce`).

Each finished group of scenarios is saved in ``--out/checkpoint`` at once. Ctrl-C (SIGINT) or
SIGTERM stops within a control period, keeps the finished groups and prints how to resume;
``--resume`` continues in the same ``--out`` and writes the same files as an uninterrupted
job, except ``timing.json`` (wall-clock times). Exit codes: 0 success, 2 bad arguments (or a
``--resume`` that does not match), 130 stopped by SIGINT, 143 stopped by SIGTERM.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pm_mujoco.jobs.runner import ResumableJob, Setting

__all__ = ["add_parser", "run"]

#: The setting of a reproduce job (argparse dest, flag, key in the checkpoint's ``reproduce`` config,
#: default) and its checkpoint.
JOB = ResumableJob(
    "reproduce",
    kind="reproduce",
    noun="reproduce job",
    settings=(Setting("duration", "--duration", "duration_s", 10.0),),
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``reproduce`` and its options."""
    parser = subparsers.add_parser(
        "reproduce",
        help="run every seed scenario and write figures, metrics tables and REPORT.md",
        description=(
            "Run NDOBC (with/without observer) and PID against plants C, C1, C2 on the seed's step and "
            "sine, plus the seed's gains at 100 Hz and 1 kHz, the rig presets on the rig profile and on the "
            "realistic physics, and friction in the controller's model; write Figures 2-10 and extras, a metrics "
            "table (Markdown, CSV, JSON) and REPORT.md into --out. Progress goes to stderr, the report's "
            "path to stdout."
        ),
    )
    parser.add_argument(
        "--out", type=Path, default=Path("results"), metavar="DIR", help="output folder (default: results)"
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="simulated time of every run [s], >= 1.1 (default: 10)",
    )
    parser.add_argument(
        "--formats",
        default="png,svg",
        metavar="LIST",
        help="figure formats, comma-separated, of png, svg, pdf (default: png,svg)",
    )
    from pm_mujoco.jobs.reproduce.scenarios import REALISTIC_PHYSICS

    parser.add_argument(
        "--physics",
        choices=REALISTIC_PHYSICS,
        default="realistic",
        help="the physics profile of the realistic section (default realistic: regulated valve and chamber, "
        "force hysteresis; chamber: without the hysteresis); the paper's sections run on the seed's",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.add_argument("--no-figures", action="store_true", help="write the tables and REPORT.md only (quicker)")
    parser.add_argument(
        "--no-margins",
        action="store_true",
        help="leave out the robustness margins of the presets (about a minute on 2 cores)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help=(
            "continue the interrupted job in --out: the finished groups of scenarios in --out/checkpoint are "
            "loaded, the others run (--duration defaults to the interrupted job's and must match it)"
        ),
    )
    parser.set_defaults(run=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the job; print the report's path. Bad values raise ValueError (exit 2 in the CLI)."""
    from pm_mujoco.jobs.reproduce import CHECKPOINT_DIR, reproduce

    checkpoint = args.out / CHECKPOINT_DIR
    duration = float(JOB.settings(args, checkpoint)["duration_s"])
    with JOB.session(args.out, resume=args.resume, checkpoint=checkpoint) as session:
        summary = reproduce(
            args.out,
            duration,
            formats=args.formats,
            quiet=args.quiet,
            resume=args.resume,
            stop=session.stop,
            figures=not args.no_figures,
            margins=not args.no_margins,
            physics=args.physics,
        )
    if session.exit_code is not None:
        return session.exit_code
    sys.stdout.write(f"{summary.report}\n")
    return 0
