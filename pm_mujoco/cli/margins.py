"""``pm-mujoco margins``: how much delay, valve lag and position noise each shipped preset tolerates.

Examples
--------
::

    pm-mujoco margins                 # the table on stdout (about 1-2 minutes on 2 cores)
    pm-mujoco margins --json          # one JSON object
    pm-mujoco margins --controller ndobc --preset rig --plant C
    pm-mujoco margins --physics realistic   # the rig presets on the chamber and hysteresis (about 30 s)

Definitions: :mod:`pm_mujoco.design.margins`. ``--physics`` other than ``seed`` linearises the
loop through the simulator with the chamber's pressure and the regulator's integral in the
state and the hysteresis stuck (:func:`pm_mujoco.design.stability.lane_spectral_radii`); the
valve-lag margin then reads ``n/a``. Without ``--preset``, a profile with a chamber takes the
``rig`` presets (those designed for a chamber's lag; the ``paper`` and ``100hz`` presets
with ``--preset``), and ``--physics hysteresis`` the presets without a valve lag.
Exit codes: 0 ok, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys

from controllers.plugin import is_plugin_spec
from pm_mujoco.cli.common import (
    add_friction_argument,
    add_physics_argument,
    controller_arg,
    friction_from_args,
    note_one_lane_plugins,
)
from pm_mujoco.core.physics import physics_profile
from pm_mujoco.design.margins import SHIPPED, format_table, margins, preset_profile

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``margins`` subcommand."""
    p = subparsers.add_parser(
        "margins",
        help="robustness margins of the shipped presets: delay, valve lag, position noise",
        description=(
            "For every shipped preset on C, C1 and C2: the largest position delay [samples] and valve lag "
            "[ms] at which the sampled-data loop is still stable, and the largest position noise [um] at "
            "which the sine runs without a safety stop (pm_mujoco/design/margins.py). Each knob is changed alone, "
            "from the preset's own profile (ideal for paper/100hz, the rig for rig). With --physics realistic, chamber "
            "or hysteresis the loop is linearised through the simulator with the chamber's pressure and the "
            "regulator's integral in its state and the hysteresis stuck; the valve-lag margin is then n/a, and "
            "without --preset a chamber takes the rig presets."
        ),
    )
    kinds = sorted({k for k, _ in SHIPPED})
    presets = sorted({p for _, p in SHIPPED})
    p.add_argument(
        "--controller",
        type=controller_arg,
        action="append",
        metavar="{" + ",".join(kinds) + ",FILE.py:FACTORY}",
        help="only these kinds, or a plug-in with --preset choosing its profile (repeatable)",
    )
    p.add_argument("--preset", choices=presets, action="append", help="only these presets (repeatable)")
    p.add_argument("--plant", choices=("C", "C1", "C2"), action="append", help="only these plants (repeatable)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_friction_argument(p)
    add_physics_argument(p)  # a chamber or hysteresis: linearised through the simulator, no valve-lag margin
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Execute ``pm-mujoco margins``; returns the exit code."""
    physics = physics_profile(args.physics)
    wanted = args.controller or []
    plugins = [k for k in wanted if is_plugin_spec(k)]
    note_one_lane_plugins(plugins, "margins")
    presets = args.preset or _default_presets(physics)
    chosen = [(k, p) for k, p in SHIPPED if (not wanted or k in wanted) and p in presets]
    chamber = physics is not None and physics.replaces_valve_lag
    for spec in plugins:  # a plug-in on the profile of each --preset (default the ideal loop; the rig with a chamber)
        chosen += [(spec, p) for p in (args.preset or (["rig"] if chamber else ["100hz"]))]
    if not chosen:
        raise ValueError("--controller/--preset: no shipped preset matches this selection")
    plants = tuple(args.plant) if args.plant else ("C", "C1", "C2")
    friction = friction_from_args(args)  # margins has no --model: set C's friction
    rows = margins(
        chosen,
        plants,
        progress=lambda line: sys.stderr.write(f"margins: {line}\n"),
        friction=friction,
        physics=physics,
    )
    if args.json:
        doc = {"margins": [m.to_dict() for m in rows]}
        if friction is not None:
            doc["friction_comp"] = friction.to_dict()
        sys.stdout.write(json.dumps(doc, allow_nan=False) + "\n")
    else:
        sys.stdout.write(format_table(rows) + "\n")
    return 0


def _default_presets(physics) -> list[str]:
    """The presets of a ``margins`` run without ``--preset``: every one on the seed's physics;
    with a chamber the ``rig`` presets (the ideal presets are not designed for a chamber's lag);
    on the hysteresis alone, which takes no valve lag, the presets whose profile has none."""
    names = sorted({p for _, p in SHIPPED})
    if physics is None:
        return names
    if physics.replaces_valve_lag:
        return ["rig"]
    return [p for p in names if preset_profile(p).valve_time_constant_s == 0.0]
