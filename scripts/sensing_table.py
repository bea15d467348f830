"""How each controller degrades with realistic sensing: a Markdown table of sine RMS errors.

Every controller of the comparison (``make_controller("ndobc")``, ``"ndobc-no-observer"``,
``"pid"``; 100 Hz, controller model set C) tracks the seed's sine ``0.015*sin(3t) + 0.015`` m
on plant C (Coulomb 2 N, viscous 5 N*s/m) for 10 s, once per sensing condition of
:mod:`pm_mujoco.core.sensing`: exact state, position noise (std 5 um), a 10 um encoder, a
one-sample measurement delay, all three together, and (to separate the causes) the exact
position with the velocity differenced from it, and noise or the encoder with the exact
velocity. With noise or the encoder the velocity is the
backward difference of the measured position (unfiltered), as on a rig with only a position
sensor. Cells: RMS of the true
tracking error over t >= 1 s [mm] (``Trajectory.metrics``); "diverged at t" if the run hit
the safety stop. Noise seed 0. Usage::

    python scripts/sensing_table.py [--duration 10] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys

from controllers.presets import make_controller
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import Sine
from pm_mujoco.core.sensing import Sensor
from pm_mujoco.sim.rollout import run_closed_loop

CONTROLLERS = ("ndobc", "ndobc-no-observer", "pid")


def conditions(seed: int = 0) -> dict[str, Sensor | None]:
    """The sensing conditions of the table, by column label."""
    return {
        "exact": None,
        "noise 5 um": Sensor(position_noise_std_m=5e-6, seed=seed),
        "encoder 10 um": Sensor(encoder_resolution_m=10e-6, seed=seed),
        "1-sample delay": Sensor(delay_samples=1, seed=seed),
        "all three": Sensor(position_noise_std_m=5e-6, encoder_resolution_m=10e-6, delay_samples=1, seed=seed),
        "differenced velocity": Sensor(velocity="difference", seed=seed),
        "noise 5 um, exact velocity": Sensor(position_noise_std_m=5e-6, velocity="exact", seed=seed),
        "encoder 10 um, exact velocity": Sensor(encoder_resolution_m=10e-6, velocity="exact", seed=seed),
    }


def sine_rms_mm(kind: str, sensor: Sensor | None, duration_s: float = 10.0) -> tuple[str, float | None, float | None]:
    """``(controller name, RMS error over t >= 1 s [mm] or None, divergence time [s] or None)``."""
    controller = make_controller(kind, model=muscle_set("C"))
    traj = run_closed_loop(
        controller,
        Sine(),
        PlantConfig(muscle=muscle_set("C")),
        duration_s=duration_s,
        sensor=sensor,
        on_divergence="return",
    )
    if traj.diverged:
        return traj.meta["controller"], None, traj.divergence_time_s
    return traj.meta["controller"], traj.metrics().rms_mm, None


def table(duration_s: float = 10.0, seed: int = 0) -> str:
    """The Markdown table (one row per controller, one column per sensing condition)."""
    conds = conditions(seed)
    lines = [
        "| controller | " + " | ".join(conds) + " |",
        "|---|" + "---:|" * len(conds),
    ]
    for kind in CONTROLLERS:
        cells, name = [], kind
        for sensor in conds.values():
            name, rms, t_div = sine_rms_mm(kind, sensor, duration_s)
            cells.append(f"{rms:.4f}" if rms is not None else f"diverged at {t_div:.2f} s")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time per run [s]")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (int >= 0)")
    args = parser.parse_args(argv)
    try:
        text = table(args.duration, args.seed)
    except ValueError as exc:
        sys.stderr.write(f"sensing_table: error: {exc}\n")
        return 2
    sys.stdout.write(
        f"Sine RMS error [mm], t >= 1 s of {args.duration:g} s, plant C, 100 Hz, noise seed {args.seed}\n\n"
    )
    sys.stdout.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
