"""``pm-mujoco render``: a film or a still of one closed-loop run, rendered headless.

Examples
--------
::

    pm-mujoco render --reference sine --duration 2 --out rig.mp4
    pm-mujoco render --controller adrc --reference step --plant C2 --out rig.gif
    pm-mujoco render --reference sine --duration 2 --out rig.png      # one frame: the last sample

The run is :func:`pm_mujoco.sim.rollout.run_closed_loop` (the same closed loop as ``pm-mujoco
rollout``); the frames replay it (:mod:`pm_mujoco.views.video`). The OpenGL backend is
``MUJOCO_GL`` if set, else the first of egl, osmesa that works (:mod:`pm_mujoco.views.gl_backend`);
the command prints which. Exit codes: 0 written, 1 the run diverged (the frames up to the
safety stop are written), 2 bad arguments, 3 no OpenGL backend works here.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from controllers.presets import PRESETS, make_controller
from pm_mujoco.cli.common import (
    add_controller_argument,
    add_friction_argument,
    add_physics_argument,
    friction_from_args,
)
from pm_mujoco.cli.rollout import _finite_float
from pm_mujoco.core.params import PlantConfig, check_range, muscle_set
from pm_mujoco.core.references import REFERENCES, make_reference
from pm_mujoco.core.rig_profile import add_rig_arguments, rig_from_args
from pm_mujoco.sim.rollout import control_substeps, run_closed_loop

__all__ = ["EXIT_NO_BACKEND", "add_parser", "run"]

#: Exit code when no OpenGL backend can render.
EXIT_NO_BACKEND = 3


def _size(text: str) -> tuple[int, int]:
    width, sep, height = text.lower().partition("x")
    try:
        w, h = int(width), int(height)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be WIDTHxHEIGHT in pixels, e.g. 480x480, got {text!r}") from None
    if not sep or not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"must be WIDTHxHEIGHT with each side in [16, 4096] px, got {text!r}")
    return w, h


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``render`` subcommand."""
    p = subparsers.add_parser(
        "render",
        help="render one closed-loop run to .mp4, .gif or .png (headless)",
        description=(
            "Run one closed loop and render it: the rig (the muscle widening with the pressure, the "
            "reference as a green ghost, the end stops in red) beside a panel of x, xr and P. The "
            "controller uses muscle set C as its model. Exit codes: 0 ok, 1 diverged, 2 bad "
            "arguments, 3 no OpenGL backend."
        ),
    )
    add_controller_argument(p)
    p.add_argument(
        "--preset", choices=PRESETS, default=None, help="gain set (default rig with a rig profile, else 100hz)"
    )
    p.add_argument("--reference", choices=tuple(REFERENCES), default="sine", help="reference (default sine)")
    p.add_argument("--plant", choices=("C", "C1", "C2"), default="C", help="plant muscle set (default C)")
    p.add_argument("--duration", type=_finite_float, default=4.0, metavar="S", help="simulated time [s] (default 4)")
    p.add_argument("--fps", type=_finite_float, default=25.0, metavar="HZ", help="film frame rate [1/s] (default 25)")
    p.add_argument("--size", type=_size, default=(480, 480), metavar="WxH", help="rig view in pixels (default 480x480)")
    p.add_argument("--camera", choices=("rig", "close", "front"), default="rig", help="MJCF camera (default rig)")
    p.add_argument("--no-panel", action="store_true", help="the rig only, without the x/xr/P panel")
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="output: FILE.mp4, FILE.gif or FILE.png")
    add_friction_argument(p)
    add_rig_arguments(p)
    add_physics_argument(p)
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Execute ``pm-mujoco render``; returns the exit code."""
    from pm_mujoco.views.gl_backend import NoBackendError, select_backend
    from pm_mujoco.views.video import FORMATS, render_trajectory

    duration = check_range("duration_s", args.duration, 0.0, 600.0, low_open=True, unit="s")
    fps = check_range("fps", args.fps, 0.0, 100.0, low_open=True, unit="1/s")
    if args.out.suffix.lower() not in FORMATS:
        raise ValueError(f"--out {str(args.out)!r}: must end in {', '.join(FORMATS)}")
    rig = rig_from_args(args)
    friction = friction_from_args(args, args.controller, strict=True)  # render has no --model: set C's
    preset = args.preset or ("100hz" if rig.is_ideal else "rig")
    config = rig.plant_config(PlantConfig(muscle=muscle_set(args.plant)))
    rate = 100.0
    control_substeps(rate, config.timestep_s)
    try:
        backend = select_backend()
    except NoBackendError as exc:
        sys.stderr.write(f"pm-mujoco render: error: {exc}\n")
        return EXIT_NO_BACKEND
    print(backend.describe())
    controller = make_controller(
        args.controller,
        preset=preset,
        rig=rig,
        control_rate_hz=rate,
        model=muscle_set("C"),
        pressure_limits_pa=(config.pressure_min_pa, config.pressure_max_pa),
        friction=friction,
    )
    traj = run_closed_loop(
        controller,
        make_reference(args.reference),
        config,
        duration_s=duration,
        on_divergence="return",
        rig=rig,
        physics=args.physics,
    )
    title = f"{controller.name}, {args.reference}, plant {args.plant}"
    result = render_trajectory(
        traj,
        config,
        args.out,
        fps=fps,
        view_size=args.size,
        panel=not args.no_panel,
        title=title,
        backend=backend,
    )
    width, height = result.size
    if result.fps:
        print(
            f"wrote {result.path}: {result.frames} frames at {result.fps:g} fps "
            f"({result.duration_s:.2f} s simulated), {width}x{height} px"
        )
    else:
        print(f"wrote {result.path}: one frame at t = {traj.t_s[-1]:.2f} s, {width}x{height} px")
    if traj.diverged:
        sys.stderr.write(f"pm-mujoco render: the run diverged at t={traj.divergence_time_s:.3f} s (safety stop)\n")
        return 1
    return 0
