"""Benchmark of the parts of ``pm-mujoco tune``, one process against a pool, in one run.

``python scripts/bench_tune.py [--controller ndobc] [--workers 2] [--repeat 3]``

Per part (wall time, best of ``--repeat`` rounds; the rounds interleave the one-process and
the pool measurements, so that a change of load hits both alike):

* ``radius``: :func:`pm_mujoco.design.tuning.corner_radii` (192 linearisations) of 4 candidates in
  a row around the controller's documented start, each borrowing the previous one's
  Jacobians, as the search does; the time per candidate.
* ``cost``: :func:`pm_mujoco.design.tuning.scenario_cost` (3 rollouts of 10 s) of the start.
* ``verify-start``: :func:`pm_mujoco.design.tuning.corner_rollouts` (128 rollouts of 10 s, stopping at
  the first failure) of the documented start (the model-feedforward PID's start diverges early,
  the others run their 10 s).
* ``verify-pass``: the same of the shipped gains (``NDOBC_PRESETS['100hz']``, ``PID_GAINS``:
  every rollout runs its 10 s).

One process is ``workers=1`` (today's path: one batch on ``default_nthread()`` MuJoCo
threads); the pool is :class:`pm_mujoco.design.lane_pool.LanePool` with ``--workers`` processes,
one thread each. Every pool result is checked equal to the one-process result, to the bit.
The load average is printed (the machine may be shared); ratios > 1 mean the pool is faster.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from controllers.presets import NDOBC_PRESETS, PID_GAINS
from pm_mujoco.core.params import muscle_set
from pm_mujoco.design.lane_pool import LanePool, available_workers, check_workers
from pm_mujoco.design.tuning import _VERIFY, POOL_OPS, corner_radii, corner_rollouts, scenario_cost
from pm_mujoco.jobs.tune import TUNING_SETUPS, controller_factory


def _parts(kind: str) -> dict:
    """``name -> run(pool) -> result`` for the benchmark's parts."""
    model = muscle_set("C")
    factory = controller_factory(kind, model, 100.0)
    setup = TUNING_SETUPS[kind]
    start = {**setup.fixed, **setup.start}
    shipped = dict(NDOBC_PRESETS["100hz"]) if kind == "ndobc" else dict(PID_GAINS)
    candidates = [{k: v * (1.0 + 0.05 * i) if k in setup.start else v for k, v in start.items()} for i in range(4)]

    def radius(pool):
        chord, out = {}, []
        for gains in candidates:
            out.append(corner_radii(lambda g=gains: factory(g), chord=chord, model=model, pool=pool))
        return out, chord["jacobian"]

    return {
        "radius": (radius, len(candidates)),
        "cost": (lambda pool: scenario_cost(lambda: factory(start), model=model, pool=pool), 1),
        "verify-start": (
            lambda pool: corner_rollouts(lambda: factory(start), 10.0, True, _VERIFY, model=model, pool=pool),
            1,
        ),
        "verify-pass": (
            lambda pool: corner_rollouts(lambda: factory(shipped), 10.0, True, _VERIFY, model=model, pool=pool),
            1,
        ),
    }


def _same(a, b) -> bool:
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b, equal_nan=True)
    return a == b or (a != a and b != b)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", choices=tuple(TUNING_SETUPS), default="pid-plain")
    parser.add_argument("--workers", type=int, default=None, help="processes of the pool (default: available cores)")
    parser.add_argument("--repeat", type=int, default=3, help="rounds (best of)")
    args = parser.parse_args(argv)
    workers = check_workers(args.workers)
    if args.repeat < 1:
        parser.error("--repeat: must be >= 1")
    parts = _parts(args.controller)
    best = {name: [float("inf"), float("inf")] for name in parts}
    with LanePool(workers, POOL_OPS) as pool:
        for name, (run, _) in parts.items():  # untimed: compile the models, build the batches
            if not _same(run(None), run(pool)):
                raise SystemExit(f"bench_tune: {name}: the pool's result differs from the one-process result")
        for _ in range(args.repeat):
            for name, (run, _) in parts.items():
                for i, use in enumerate((None, pool)):
                    t0 = time.perf_counter()
                    run(use)
                    best[name][i] = min(best[name][i], time.perf_counter() - t0)
    print(f"tune parts, {args.controller} on model C; pool of {workers} processes ({available_workers()} available)")
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}; best of {args.repeat} [s]")
    print(f"{'part':<12} {'1 process':>10} {'pool':>10} {'ratio':>7}")
    for name, (_, count) in parts.items():
        one, many = (t / count for t in best[name])
        print(f"{name:<12} {one:>10.3f} {many:>10.3f} {one / many:>7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
