"""``pm-mujoco bench``: wall time of bare MuJoCo, our rollouts and the batched loop.

Measures, in one run on the same model and integrator: (a) a bare ``mj_step`` loop, (b) one
closed-loop rollout on the native path, (c) on the hook path, (d) the batched closed loop
for ``--n`` trajectories, (e) open-loop ``mujoco.rollout`` with the same thread count; then
the ratios against their targets ((b)/(a) <= 1.3, (c)/(b) <= 2.5, (d) >= 85 % of (e)'s
steps/s). Details: :mod:`pm_mujoco.sim.bench`. Not a test: the exit code is 0 whatever the
ratios (2 for bad arguments).
"""

from __future__ import annotations

import argparse

from pm_mujoco.sim.bench import add_arguments, run_from_args

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``bench`` subcommand."""
    p = subparsers.add_parser(
        "bench",
        help="benchmark: bare MuJoCo vs our rollouts vs the batched loop",
        description=__doc__.splitlines()[0],
    )
    add_arguments(p)
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Execute ``pm-mujoco bench``."""
    return run_from_args(args)
