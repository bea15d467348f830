"""``pm-mujoco excite``: run an identification experiment on the simulated rig and log it.

Examples
--------
::

    pm-mujoco excite --out rig.csv                       # set C, 30 s at 1 kHz, seed 0
    pm-mujoco excite --out rig.csv --plant my_muscle.json --seed 3 --duration 60
    pm-mujoco excite --out rig.csv --rig                 # 10 ms chamber lag, position 10 ms late

Plays an open-loop multisine of holding pressures around the middle of a position band
(:mod:`pm_mujoco.design.excite`) on the MuJoCo rig and writes ``t_s,x_m,p_pa`` with position
noise, encoder quantisation and pressure noise. ``--rig`` adds the rig profile's 10 ms chamber
lag (the logged pressure is the chamber pressure) and delays the logged position by the
profile's 10 ms (``--valve-lag``, ``--position-delay`` override them). The experiment to run on
a real rig is in docs/identify.md. Exit codes: 0 success, 2 a bad argument or an excitation that reached an
end stop.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from pm_mujoco.cli.common import add_muscle_arguments, add_physics_argument, flag_message

__all__ = ["add_parser", "run"]


def _band(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be LOW,HIGH in mm, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise argparse.ArgumentTypeError(f"must be finite numbers, got {text!r}")
    return lo * 1e-3, hi * 1e-3


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``excite`` subcommand."""
    p = subparsers.add_parser(
        "excite",
        help="run an identification experiment on the simulated rig and write its log (CSV)",
        description=(
            "Drive the simulated rig open loop with the holding pressures of a multisine position path "
            "(a slow multisine for the static curve, a fast one around the resonance for damping and "
            "friction) and write the log t_s,x_m,p_pa with sensor noise, for pm-mujoco identify."
        ),
    )
    p.add_argument("--out", type=Path, required=True, metavar="LOG.csv", help="the log file to write")
    add_muscle_arguments(p, model=False)
    p.add_argument(
        "--coulomb", type=float, default=None, metavar="N", help="Coulomb friction [N] (default: file, else 2)"
    )
    p.add_argument(
        "--viscous", type=float, default=None, metavar="N*s/m", help="viscous friction [N*s/m] (default: file, else 5)"
    )
    p.add_argument("--duration", type=float, default=30.0, metavar="S", help="length [s], in [2, 3600] (default 30)")
    p.add_argument("--rate", type=float, default=1000.0, metavar="HZ", help="control and log rate [Hz] (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the signal and the noise (default 0)")
    p.add_argument(
        "--band", type=_band, default=None, metavar="LOW,HIGH", help="position band of the path [mm] (default 2,38)"
    )
    p.add_argument("--noise", type=float, default=5.0e-6, metavar="M", help="position noise std [m] (default 5e-6)")
    p.add_argument(
        "--encoder", type=float, default=1.0e-5, metavar="M", help="encoder step [m]; 0 = none (default 1e-5)"
    )
    p.add_argument(
        "--pressure-noise", type=float, default=500.0, metavar="PA", help="pressure noise std [Pa] (default 500)"
    )
    group = p.add_argument_group("rig profile (default: the ideal rig, no lag, no delay)")
    group.add_argument(
        "--rig",
        action="store_true",
        help="the rig profile's 10 ms chamber lag (the log holds the chamber pressure) and a position "
        "logged 10 ms late (its 1-sample delay at 100 Hz); identify such a log with --pressure linear "
        "--position-delay 0.01",
    )
    group.add_argument(
        "--valve-lag",
        type=float,
        default=None,
        metavar="S",
        help="chamber-pressure time constant [s], in [0, 0.2] (rig 0.010, else 0)",
    )
    group.add_argument(
        "--position-delay",
        type=float,
        default=None,
        metavar="S",
        help="delay of the logged position [s], whole log periods, at most 10 (rig 0.010, else 0)",
    )
    add_physics_argument(p)
    p.set_defaults(run=run)
    return p


def _knob(value: float | None, rig: bool, rig_value: float) -> float:
    """A rig knob's value: the flag's if given, else the rig profile's with ``--rig``, else 0."""
    if value is not None:
        return value
    return rig_value if rig else 0.0


def run(args: argparse.Namespace) -> int:
    """Execute ``pm-mujoco excite``; returns the exit code."""
    from pm_mujoco.design.excite import DEFAULT_BAND_M, RIG_POSITION_DELAY_S, RIG_VALVE_LAG_S, run_excitation
    from pm_mujoco.design.logs import write_log

    try:
        config = args.plant.plant_config(args.coulomb, args.viscous)
        backend = "native" if config.muscle.symmetric_damping else "hook"
        ex = run_excitation(
            config,
            duration_s=args.duration,
            rate_hz=args.rate,
            band_m=args.band or DEFAULT_BAND_M,
            seed=args.seed,
            position_noise_std_m=args.noise,
            encoder_resolution_m=args.encoder,
            pressure_noise_std_pa=args.pressure_noise,
            valve_time_constant_s=_knob(args.valve_lag, args.rig, RIG_VALVE_LAG_S),
            position_delay_s=_knob(args.position_delay, args.rig, RIG_POSITION_DELAY_S),
            backend=backend,
            physics=args.physics,
        )
    except ValueError as exc:
        from_rig = {"position_delay_s": "--rig (its 10 ms position delay)"} if args.position_delay is None else {}
        raise ValueError(flag_message(exc, from_rig)) from None
    try:
        path = write_log(args.out, ex.log)
    except OSError as exc:
        raise ValueError(f"--out {str(args.out)!r}: cannot write ({exc.strerror or exc})") from None
    log = ex.log
    lag = ex.config.valve_time_constant_s
    rig = (
        f"; chamber lag {lag * 1e3:g} ms, position {ex.position_delay_s * 1e3:g} ms late"
        if lag or ex.position_delay_s
        else ""
    )
    sys.stdout.write(
        f"excitation on plant {args.plant.label}: {log.t_s.size} samples over {log.duration_s:g} s "
        f"({log.rate_hz:g} Hz); position {log.x_m.min() * 1e3:.2f}..{log.x_m.max() * 1e3:.2f} mm, "
        f"pressure {log.p_pa.min() / 1e3:.1f}..{log.p_pa.max() / 1e3:.1f} kPa{rig}; wrote {path}\n"
    )
    return 0
