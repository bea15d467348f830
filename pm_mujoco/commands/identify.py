"""``pm-mujoco identify``: fit a muscle's coefficients and Coulomb friction to a rig log.

Examples
--------
::

    pm-mujoco identify rig.csv --out results/my_muscle
    pm-mujoco identify rig.csv --out fit --columns t=time,x=pos,p=pressure --mass 0.5 --json

Reads a CSV with the columns ``t_s,x_m,p_pa`` (others through ``--columns``), fits eq. 1-5
with Coulomb friction (:mod:`pm_mujoco.identify`) and writes ``DIR/muscle.json``,
``DIR/report.md`` and ``DIR/fit.png``. Exit codes: 0 success, 2 a bad argument or a log that
cannot be identified (one line on stderr naming the problem).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import prepare_out

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``identify`` subcommand."""
    from ..params import MASS_KG

    p = subparsers.add_parser(
        "identify",
        help="fit the six coefficients and Coulomb friction to a rig log (CSV)",
        description=(
            "Fit the seed's eq. 1-5 (F0, F1, K0, K1, B0, B1) and the Coulomb friction to a logged rig run: "
            "equation-error least squares for a start, then output-error refinement by simulation. The first "
            "70 %% of the log is fitted, the rest held out for validation. Writes DIR/muscle.json, "
            "DIR/report.md and DIR/fit.png. Viscous friction is folded into B0."
        ),
    )
    p.add_argument("log", type=Path, metavar="LOG.csv", help="the log: a CSV with a header row")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--columns",
        default=None,
        metavar="t=NAME,x=NAME,p=NAME",
        help="column names of time [s], position [m] and pressure [Pa] (default t_s, x_m, p_pa)",
    )
    p.add_argument(
        "--mass", type=float, default=MASS_KG, metavar="KG", help=f"moving mass [kg], known (default {MASS_KG})"
    )
    p.add_argument(
        "--pressure",
        choices=("hold", "linear"),
        default="hold",
        help=(
            "the logged pressure between samples: held (a logged valve command, the simulator) or linearly "
            "interpolated (a sampled chamber pressure); default hold"
        ),
    )
    p.add_argument(
        "--position-delay",
        type=float,
        default=0.0,
        metavar="S",
        help=(
            "known delay of the logged position behind the pressure [s], in [0, 1], taken out before the fit "
            "(excite --rig: 0.01); default 0"
        ),
    )
    p.add_argument("--json", action="store_true", help='print {"muscle": {...}, "validation_rms_mm": ...}')
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Execute ``pm-mujoco identify``; returns the exit code."""
    from ..identify import MAX_POSITION_DELAY_S, identify
    from ..identify_report import result_summary, write_identification
    from ..params import check_range
    from ..rig_log import parse_columns, read_log

    try:
        mass = check_range("mass_kg", args.mass, 0.0, 100.0, low_open=True, unit="kg")
    except ValueError as exc:
        raise ValueError(str(exc).replace("Parameter `mass_kg`", "--mass")) from None
    try:
        delay = check_range("position_delay_s", args.position_delay, 0.0, MAX_POSITION_DELAY_S, unit="s")
    except ValueError as exc:
        raise ValueError(str(exc).replace("Parameter `position_delay_s`", "--position-delay")) from None
    columns = parse_columns(args.columns)
    log = read_log(args.log, columns)
    out = prepare_out(args.out)
    try:
        result = identify(log, mass_kg=mass, pressure=args.pressure, position_delay_s=delay)
    except ValueError as exc:
        raise ValueError(f"log {str(args.log)!r}: {exc}") from None
    files = write_identification(result, out, source=str(args.log))
    if args.json:
        sys.stdout.write(json.dumps(result_summary(result), allow_nan=False) + "\n")
    else:
        params = result.parameters()
        text = ", ".join(f"{k} {v:.5g}" for k, v in params.items())
        sys.stdout.write(
            f"identified {text}\n  held-out validation RMS {result.validation_rms_mm:.4g} mm; "
            f"wrote {files['muscle']}, {files['report']}, {files['figure']}\n"
        )
    return 0
