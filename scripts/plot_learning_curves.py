"""Several training runs' learning curves in one figure (the seeds of ``examples/train_sac.py``).

Usage::

    python scripts/plot_learning_curves.py results/sac-seed0 results/sac-seed1 results/sac-seed2 \\
        --out docs/sac_curve.png --title "SAC on pm_mujoco/Sine-v0, plant C"

Each run folder holds the ``curve.json`` that ``examples/train_sac.py`` writes; the legend
names each curve by its folder. The fair PID's evaluation (the residual agent's zero correction,
:func:`pm_mujoco.envs.learning.evaluate`) is drawn dashed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pm_mujoco.envs.learning import AGENT_LABELS, Curve, evaluate, make_env, plot_curves


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders with a curve.json")
    parser.add_argument("--out", required=True, help="the figure (PNG)")
    parser.add_argument("--title", default="learning curves on pm_mujoco/Sine-v0, plant C")
    args = parser.parse_args(argv)
    curves = {}
    for run in args.runs:
        path = Path(run) / "curve.json"
        try:
            curves[Path(run).name] = Curve.from_dict(json.loads(path.read_text()))
        except (OSError, ValueError) as exc:
            print(f"plot_learning_curves: {path}: {exc}", file=sys.stderr)
            return 2
    baseline = evaluate(make_env("residual"), lambda _obs: [0.0], AGENT_LABELS["pid"])
    print(plot_curves(curves, args.out, title=args.title, baseline=baseline))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
