"""Benchmark of the spectral radius: through the simulator against the fast period map.

``python scripts/bench_radius.py [--controller ndobc --controller pid ...] [--repeat 3] [--margins]``

* ``radius``: one tuning candidate's radii, :func:`pm_mujoco.design.tuning.corner_radii` (64
  corners x 3 operating points = 192 linearisations) of the controller's shipped gains (the
  ``rig`` presets on :data:`~pm_mujoco.core.rig_profile.RIG`), with ``method="simulator"`` (one
  native batch through MuJoCo, :func:`pm_mujoco.design.stability.lane_spectral_radii`) and
  ``method="fast"`` (:func:`pm_mujoco.design.linear_loop.fast_spectral_radii`). Wall time, best
  of ``--repeat`` rounds (the rounds interleave the two, so that a change of load hits both
  alike), the ratio, and the largest difference of the 64 radii.
* ``--margins``: :func:`pm_mujoco.design.margins.margins` of every shipped preset on C, C1, C2
  once with each ``radius`` (its noise margin is rollouts either way), the ratio, and whether
  the two tables are the same.

The load average is printed (the machine may be shared). Ratios > 1 mean the fast radius is faster.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from controllers import make_controller
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.design.margins import format_table, margins
from pm_mujoco.design.tuning import corner_radii

#: (kind, preset) pairs benchmarked by default.
DEFAULT = ("ndobc/100hz", "pid/100hz", "adrc/100hz", "ndobc/rig")


def _candidate(spec: str):
    kind, _, preset = spec.partition("/")
    rig = RIG if preset == "rig" else None
    return (lambda: make_controller(kind, preset=preset or "100hz", rig=rig)), rig


def _timed(run):
    t = time.perf_counter()
    out = run()
    return time.perf_counter() - t, out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", action="append", help="kind/preset, e.g. ndobc/100hz (repeatable)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--margins", action="store_true", help="also time margins() both ways")
    args = parser.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    for spec in args.controller or DEFAULT:
        make, rig = _candidate(spec)
        corner_radii(make, rig=rig, method="fast")  # warm caches (compiled models, imports) for both
        corner_radii(make, rig=rig, method="simulator")
        best = {"simulator": np.inf, "fast": np.inf}
        radii = {}
        for _ in range(args.repeat):
            for method in best:
                dt, radii[method] = _timed(lambda m=method, f=make, r=rig: corner_radii(f, rig=r, method=m))
                best[method] = min(best[method], dt)
        diff = float(np.max(np.abs(np.subtract(radii["simulator"], radii["fast"]))))
        print(
            f"radius {spec:14s} simulator {best['simulator']:7.3f} s  fast {best['fast']:7.4f} s  "
            f"ratio {best['simulator'] / best['fast']:6.1f}  max |difference| {diff:.2g}"
        )
    if args.margins:
        times, tables = {}, {}
        for method in ("simulator", "fast"):
            times[method], rows = _timed(lambda method=method: margins(radius=method))
            tables[method] = format_table(rows)
        print(
            f"margins simulator {times['simulator']:.2f} s  fast {times['fast']:.2f} s  "
            f"ratio {times['simulator'] / times['fast']:.2f}  same table: {tables['simulator'] == tables['fast']}"
        )
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
