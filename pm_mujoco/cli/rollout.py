"""``pm-mujoco rollout``: one closed-loop run, its metrics and (optionally) its files.

Examples
--------
::

    pm-mujoco rollout                                  # NDOBC (100hz) on the sine, plant C
    pm-mujoco rollout --controller pid --reference step --plant C2 --json
    pm-mujoco rollout --preset paper --rate 1000 --gain K=600 --out results/paper_1khz
    pm-mujoco rollout --controller ndobc --rig --plant C1 --reference sine --json
    pm-mujoco rollout --controller pid --rig --valve-lag 0.015 --coulomb 4

Exit codes: 0 success, 1 the run diverged (one line on stderr giving the time), 2 bad
arguments (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

from controllers.plugin import is_plugin_spec, tunable_gains
from controllers.presets import NDOBC_PRESETS, PID_GAINS, PRESETS, RIG_PRESETS, make_controller
from pm_mujoco.cli.common import (
    add_controller_argument,
    add_friction_argument,
    add_muscle_arguments,
    add_physics_argument,
    flag_message,
    friction_from_args,
    prepare_out,
)
from pm_mujoco.core.metrics import TrackingMetrics
from pm_mujoco.core.params import check_range
from pm_mujoco.core.references import REFERENCES, make_reference
from pm_mujoco.core.rig_profile import Rig, add_rig_arguments, rig_from_args
from pm_mujoco.design.gains_file import check_gains_match, load_gains
from pm_mujoco.sim.rollout import Trajectory, control_substeps, run_closed_loop

__all__ = ["METRIC_FIELDS", "add_parser", "run"]

PROG = "pm-mujoco rollout"

#: The TrackingMetrics fields reported (all ``None`` in the JSON of a diverged run).
METRIC_FIELDS = tuple(TrackingMetrics.__dataclass_fields__)


# -- argument types (raise ArgumentTypeError -> argparse prints one line, exit 2) --------
def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def _gain(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"must be NAME=VALUE, got {text!r}")
    try:
        return name, _finite_float(value.strip())
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"gain {name}: {exc}") from None


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``rollout`` subcommand."""
    ndobc_names = ", ".join(NDOBC_PRESETS["100hz"])
    pid_names = ", ".join(PID_GAINS)
    p = subparsers.add_parser(
        "rollout",
        help="run one closed loop and report its tracking metrics",
        description=(
            "Run one closed loop (a controller at a fixed rate over the MuJoCo plant) and report "
            "the tracking metrics over t >= --t-start. --plant picks the simulated muscle and "
            "--model the controller's model of it (each C, C1, C2 or a muscle JSON file; default C). "
            "Exit codes: 0 ok, 1 diverged, 2 bad arguments."
        ),
    )
    add_controller_argument(p)
    p.add_argument(
        "--preset",
        choices=PRESETS,
        default=None,
        help="gain set: paper, 100hz (NDOBC gains; the PIDs have one set) or rig (every controller behind "
        "the rig estimator); default rig with a rig profile, else 100hz",
    )
    p.add_argument(
        "--gain",
        type=_gain,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help=f"override a gain (repeatable): NDOBC {ndobc_names}; PID {pid_names}; ADRC w_cl, k_eso, b0",
    )
    p.add_argument(
        "--gains",
        type=Path,
        default=None,
        metavar="FILE.json",
        help="gains from a gains.json of `pm-mujoco tune` (instead of the preset; --gain still overrides)",
    )
    p.add_argument("--reference", choices=tuple(REFERENCES), default="sine", help="reference (default sine)")
    add_muscle_arguments(p)
    p.add_argument(
        "--coulomb",
        type=_finite_float,
        default=None,
        metavar="N",
        help="plant Coulomb friction [N] (default: the --plant file's coulomb_n, else 2)",
    )
    p.add_argument(
        "--viscous",
        type=_finite_float,
        default=None,
        metavar="N*s/m",
        help="plant viscous friction [N*s/m] (default: the --plant file's viscous_ns_per_m, else 5)",
    )
    p.add_argument(
        "--rate",
        type=_finite_float,
        default=100.0,
        metavar="HZ",
        help="control rate [Hz]; 1/HZ must be whole 1 ms steps (default 100)",
    )
    p.add_argument("--duration", type=_finite_float, default=10.0, metavar="S", help="simulated time [s] (default 10)")
    p.add_argument("--backend", choices=("hook", "native"), default="native", help="force path (default native)")
    p.add_argument(
        "--t-start", type=_finite_float, default=1.0, metavar="S", help="metrics window start [s] (default 1)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--out", type=Path, metavar="DIR", help="write DIR/trajectory.csv and DIR/trajectory.png")
    add_friction_argument(p)
    add_rig_arguments(p)
    add_physics_argument(p)
    p.set_defaults(run=run)
    return p


def default_preset(preset: str | None, rig: Rig) -> str:
    """``--preset`` as given, else ``rig`` for a rig profile and ``100hz`` for the ideal loop."""
    if preset is not None:
        return preset
    return "100hz" if rig.is_ideal else "rig"


# -- helpers -------------------------------------------------------------------------------
def _gains(kind: str, preset: str, overrides: list[tuple[str, float]]) -> dict[str, float]:
    """The effective gains (preset merged with ``--gain``), checking the names."""
    given = dict(overrides)
    if is_plugin_spec(kind):
        declared = tunable_gains(kind)
        unknown = [name for name in given if name not in declared]
        if unknown:
            raise ValueError(f"--gain: unknown gain {unknown[0]!r} of {kind}; it declares {sorted(declared) or 'none'}")
        return given
    if kind in ("ndobc", "ndobc-no-observer"):
        base, label = (RIG_PRESETS["ndobc"], "rig NDOBC") if preset == "rig" else (NDOBC_PRESETS[preset], "NDOBC")
    elif kind in ("pid", "pid-plain"):
        base, label = (RIG_PRESETS["pid"], "rig PID") if preset == "rig" else (PID_GAINS, "PID")
    elif kind == "adrc":
        from controllers.adrc import ADRC_GAINS
        from controllers.presets import ADRC_RIG_GAINS

        base, label = (ADRC_RIG_GAINS, "rig ADRC") if preset == "rig" else (ADRC_GAINS, "ADRC")
    else:
        if given:
            raise ValueError("--gain: the constant controller takes no gains")
        return {}
    unknown = [name for name in given if name not in base]
    if unknown:
        raise ValueError(f"--gain: unknown {label} gain {unknown[0]!r}; expected one of {', '.join(base)}")
    return {**base, **given}


def _check_window(duration_s: float, rate_hz: float, t_start_s: float) -> None:
    period = 1.0 / rate_hz
    t = np.arange(round(duration_s / period) + 1) * period  # as run_closed_loop samples
    n = int(np.count_nonzero(t >= t_start_s))
    if n < 2:
        raise ValueError(
            f"--duration {duration_s:g} s leaves {n} sample(s) at t >= --t-start {t_start_s:g} s; "
            f"metrics need at least 2 (use --duration >= {t_start_s + period:g} or a smaller --t-start)"
        )


def _write_outputs(traj: Trajectory, out: Path, title: str) -> dict[str, str]:
    from pm_mujoco.views.trajectories import plot_trajectory  # matplotlib only when asked for

    csv_path, png_path = out / "trajectory.csv", out / "trajectory.png"
    try:
        traj.to_csv(csv_path)
        plot_trajectory(traj, png_path, title=title)
    except OSError as exc:
        raise ValueError(f"--out {str(out)!r}: cannot write ({exc.strerror or exc})") from None
    return {"csv": str(csv_path), "png": str(png_path)}


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _summary(result: dict, traj: Trajectory, outputs: dict[str, str] | None) -> str:
    lines = [
        f"{traj.meta['controller']} (model {result['controller_model']}) on plant {result['plant']}, "
        f"{traj.reference.describe()}; "
        f"{result['rate_hz']:g} Hz, {result['duration_s']:g} s, {result['backend']} backend, "
        f"friction {result['coulomb_n']:g} N + {result['viscous_ns_per_m']:g} N*s/m"
    ]
    if result["diverged"]:
        lines.append(f"  DIVERGED at t={result['divergence_time_s']:.3f} s ({result['samples']} samples)")
    else:
        w = f"t >= {result['t_start_s']:g} s"
        lines.append(
            f"  error ({w}): RMS {result['rms_mm']:.4f} mm, max |e| {result['max_abs_mm']:.4f} mm, "
            f"final {result['final_error_mm']:+.4f} mm"
        )
        lines.append(
            f"  pressure: {result['pressure_min_kpa']:.1f} .. {result['pressure_max_kpa']:.1f} kPa, "
            f"RMS rate {result['pressure_rate_rms_kpa_per_s']:.1f} kPa/s"
        )
        if result["overshoot_percent"] is not None:
            settle = result["settling_time_s"]
            settle_text = "never (within the run)" if settle is None else f"{settle:.3f} s"
            lines.append(f"  step: overshoot {result['overshoot_percent']:.2f} %, 2 % settling {settle_text}")
    start = result.get("transient")
    if start:
        over = start["overshoot_percent"]
        lines.append(
            f"  start (t < {start['window_s']:g} s): overshoot {'n/a' if over is None else f'{over:.1f} %'}, "
            f"pressure {start['pressure_low_kpa']:.1f} .. {start['pressure_peak_kpa']:.1f} kPa, "
            f"{start['time_at_limit_s']:.2f} s at a supply limit{' (bang-bang)' if start['bang_bang'] else ''}"
        )
    if outputs:
        lines.append(f"  wrote {outputs['csv']} and {outputs['png']}")
    return "\n".join(lines)


# -- the command -----------------------------------------------------------------------------
def run(args: argparse.Namespace) -> int:
    """Execute ``pm-mujoco rollout``; returns the exit code (0 ok, 1 diverged)."""
    # Validate everything before building anything: one clear line per problem.
    duration = check_range("duration_s", args.duration, 0.0, 1.0e5, low_open=True, unit="s")
    rate = check_range("control_rate_hz", args.rate, 0.0, low_open=True, unit="Hz")
    t_start = check_range("t_start_s", args.t_start, 0.0, unit="s")
    config = args.plant.plant_config(args.coulomb, args.viscous)
    control_substeps(rate, config.timestep_s)
    rig = rig_from_args(args)
    preset = default_preset(args.preset, rig)
    model = args.model.muscle
    friction = friction_from_args(args)
    file_gains, source = {}, None
    if args.gains is not None:
        gains_file = load_gains(args.gains, flag="--gains")
        if gains_file.best_effort:
            sys.stderr.write(f"pm-mujoco rollout: {gains_file.best_effort_warning()}\n")
        check_gains_match(
            gains_file,
            kind=args.controller,
            control_rate_hz=rate,
            model=model,
            rig=rig,
            preset=preset,
            friction=friction,
        )
        file_gains = gains_file.gains
        source = args.gains.name
    gains = {**_gains(args.controller, preset, args.gain), **file_gains, **dict(args.gain)}
    _check_window(duration, rate, t_start)
    out = prepare_out(args.out) if args.out is not None else None

    uses_preset = args.controller != "constant" and not is_plugin_spec(args.controller) and args.gains is None
    try:
        controller = make_controller(
            args.controller,
            preset=preset,
            rig=rig,
            control_rate_hz=rate,
            model=args.model.muscle,
            pressure_limits_pa=(config.pressure_min_pa, config.pressure_max_pa),
            gains={**file_gains, **dict(args.gain)},
            gains_source=source,
            friction=friction,
        )
    except ValueError as exc:  # e.g. a negative gain: name the flag
        raise ValueError(flag_message(exc, {name: f"--gain {name}" for name in gains})) from None
    reference = make_reference(args.reference)
    traj = run_closed_loop(
        controller,
        reference,
        config,
        backend=args.backend,
        control_rate_hz=rate,
        duration_s=duration,
        on_divergence="return",
        rig=rig,
        physics=args.physics,
    )

    if traj.diverged:
        metrics = dict.fromkeys(METRIC_FIELDS)
        metrics["t_start_s"] = t_start
    else:
        metrics = traj.metrics(t_start_s=t_start).to_dict()
    divergence = " ".join(str(traj.divergence).split()) if traj.diverged else None
    try:
        transient = traj.transient().to_dict()
    except ValueError:  # fewer than two samples in the first second (a run that stopped at once)
        transient = None
    result = {
        **metrics,
        "diverged": bool(traj.diverged),
        "divergence": divergence,
        "divergence_time_s": _finite_or_none(traj.divergence_time_s) if traj.diverged else None,
        "controller": args.controller,
        "controller_name": traj.meta["controller"],
        "preset": preset if uses_preset else None,
        "gains": gains,
        "gains_file": None if args.gains is None else str(args.gains),
        "plant": args.plant.label,
        "controller_model": args.model.label,
        "reference": args.reference,
        "reference_description": reference.describe(),
        "rate_hz": rate,
        "duration_s": duration,
        "backend": args.backend,
        "coulomb_n": config.coulomb_friction_n,
        "viscous_ns_per_m": config.viscous_friction_ns_per_m,
        "friction_comp": None if friction is None else friction.to_dict(),
        "samples": int(traj.t_s.size),
        "rig": rig.as_dict(),
        "rig_description": rig.describe(),
        "physics": args.physics,
        "transient": transient,
    }
    title = f"{traj.meta['controller']}, plant {args.plant.label}, {args.reference}, {rate:g} Hz"
    outputs = _write_outputs(traj, out, title) if out is not None else None
    result["out"] = outputs

    if args.json:
        sys.stdout.write(json.dumps(result, allow_nan=False) + "\n")
    else:
        sys.stdout.write(_summary(result, traj, outputs) + "\n")
    if traj.diverged:
        sys.stderr.write(f"{PROG}: {_one_line_divergence(divergence, traj.divergence_time_s)}\n")
        return 1
    return 0


def _one_line_divergence(message: str | None, time_s: float) -> str:
    """The divergence message, starting with "diverged at t=... s"."""
    message = message or "diverged"
    if re.match(r"diverged at t=", message):
        return message
    return f"diverged at t={time_s:.3f} s: {message}"
