"""``pm-mujoco identify``: fit a muscle's coefficients and Coulomb friction to a rig log.

Examples
--------
::

    pm-mujoco identify rig.csv --out results/my_muscle
    pm-mujoco identify rig.csv --out fit --columns t=time,x=pos,p=pressure --mass 0.5 --json
    pm-mujoco identify rig.csv --out fit --pressure linear --position-delay auto

Reads a CSV with the columns ``t_s,x_m,p_pa`` (others through ``--columns``), fits eq. 1-5
with Coulomb friction (:mod:`pm_mujoco.design.identify`) and writes ``DIR/muscle.json``,
``DIR/report.md`` and ``DIR/fit.png`` (and ``DIR/delay.png`` with ``--position-delay auto``).
Exit codes: 0 success, 2 a bad argument or a log that
cannot be identified (one line on stderr naming the problem).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pm_mujoco.cli.common import flag_message, prepare_out

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``identify`` subcommand."""
    from pm_mujoco.core.params import MASS_KG

    p = subparsers.add_parser(
        "identify",
        help="fit the six coefficients and Coulomb friction to a rig log (CSV)",
        description=(
            "Fit the seed's eq. 1-5 (F0, F1, K0, K1, B0, B1) and the Coulomb friction to a logged rig run: "
            "equation-error least squares for a start, then output-error refinement by simulation. The first "
            "70 % of the log is fitted, the rest held out for validation. Writes DIR/muscle.json, "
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
        default="0",
        metavar="S|auto",
        help=(
            "delay of the logged position behind the pressure [s], in [0, 1], taken out before the fit "
            "(excite --rig: 0.01), or 'auto': estimate it on the log's sample grid (a few full fits, see "
            "DIR/report.md and DIR/delay.png); default 0"
        ),
    )
    p.add_argument(
        "--max-position-delay",
        type=float,
        default=None,
        metavar="S",
        help="with --position-delay auto: largest delay searched [s], in (0, 1] (default 0.03)",
    )
    p.add_argument("--json", action="store_true", help='print {"muscle": {...}, "validation_rms_mm": ...}')
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Execute ``pm-mujoco identify``; returns the exit code."""
    from pm_mujoco.core.params import check_range
    from pm_mujoco.design.identify import MAX_POSITION_DELAY_S, identify
    from pm_mujoco.design.identify_report import result_summary, write_identification
    from pm_mujoco.design.logs import parse_columns, read_log

    mass = check_range("mass_kg", args.mass, 0.0, 100.0, low_open=True, unit="kg")
    delay, max_delay = _delay_args(args.position_delay, args.max_position_delay, MAX_POSITION_DELAY_S)
    columns = parse_columns(args.columns)
    log = read_log(args.log, columns)
    out = prepare_out(args.out)
    try:
        result = identify(
            log, mass_kg=mass, pressure=args.pressure, position_delay_s=delay, max_position_delay_s=max_delay
        )
    except ValueError as exc:
        raise ValueError(f"log {str(args.log)!r}: {flag_message(exc)}") from None
    files = write_identification(result, out, source=str(args.log))
    if args.json:
        sys.stdout.write(json.dumps(result_summary(result), allow_nan=False) + "\n")
    else:
        params = result.parameters()
        text = ", ".join(f"{k} {v:.5g}" for k, v in params.items())
        sys.stdout.write(
            f"identified {text}\n  {_delay_line(result)}held-out validation RMS {result.validation_rms_mm:.4g} mm; "
            f"wrote {', '.join(files.values())}\n"
        )
    return 0


def _delay_args(text: str, max_delay, bound: float):
    """``--position-delay`` (seconds or ``auto``) and ``--max-position-delay``, validated."""
    from pm_mujoco.core.params import check_range
    from pm_mujoco.design.identify_delay import check_max_delay

    value = str(text).strip()
    if value.lower() == "auto":
        if max_delay is None:
            return "auto", None
        return "auto", check_max_delay(max_delay)
    try:
        seconds = float(value)
    except ValueError:
        raise ValueError(f"--position-delay: must be a delay in [0, {bound:g}] s or 'auto', got {value!r}") from None
    delay = check_range("position_delay_s", seconds, 0.0, bound, unit="s")
    if max_delay is not None:
        raise ValueError(f"--max-position-delay: only with --position-delay auto, got --position-delay {value}")
    return delay, None


def _delay_line(result) -> str:
    if not result.position_delay_estimated:
        return ""
    scan = result.delay_scan
    return (
        f"position delay estimated: {result.position_delay_s * 1e3:.4g} ms (training RMS over "
        f"{len(scan.delays_s)} fitted delays{', AT THE BOUND' if scan.at_bound else ''}); "
    )
