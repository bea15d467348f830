"""Train SAC (stable-baselines3) on ``pm_mujoco/Sine-v0``, plain or as a residual over the fair PID.

Needs the ``[rl]`` extra (``pip install ".[rl]"``). Writes, in ``--out`` (default
``results/<agent>-seed<seed>``): ``policy.zip`` (the final policy; ``policy_best.zip``, the best of
the learning curve), ``curve.png`` and ``curve.json`` (evaluation sine RMS [mm] and return against
environment steps; ``curve.json`` is rewritten at every evaluation), ``evaluation.md`` (the table
of ``pm-mujoco compare``, with the fair PID) and ``evaluation.json``.
:mod:`pm_mujoco.envs.learning` documents the agents.

SIGINT/SIGTERM (or ``--max-minutes``) stops the training at the next step and writes the results
of the steps reached.

Usage::

    python examples/train_sac.py --steps 100000 --seed 0                 # plain SAC
    python examples/train_sac.py --steps 100000 --seed 0 --net 64 64 --batch-size 128 --band-kpa 20 \
        --target-entropy -8 --pressure-rate-weight 0.1 --zero-init yes   # SAC as docs/envs.md measures it
    python examples/train_sac.py --agent residual --steps 100000 --seed 0
    python examples/train_sac.py --agent residual --evaluate results/residual-seed0/policy.zip
    python examples/train_sac.py --steps 300 --learning-starts 100 --net 16 16 --batch-size 32   # smoke
"""

from __future__ import annotations

import argparse
import sys

from controllers.names import display_name
from pm_mujoco.envs.learning import (
    AGENT_LABELS,
    AGENTS,
    DEFAULT_CORRECTION_PA,
    evaluate,
    evaluate_policy,
    make_env,
    pressure_rate_rms_kpa_per_s,
    summary_table,
    train,
)
from pm_mujoco.envs.suite.reward import REWARDS
from pm_mujoco.jobs.compare import format_table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", choices=AGENTS, default="sac", help="plain SAC or the residual over the fair PID")
    parser.add_argument("--steps", type=int, default=100_000, help="environment steps of training (10 ms each)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="output folder (default results/<agent>-seed<seed>)")
    parser.add_argument("--plant", default="C", help="plant set C, C1, C2 or a muscle file")
    parser.add_argument("--eval-every", type=int, default=5_000, help="steps between learning-curve evaluations")
    parser.add_argument("--learning-starts", type=int, default=1_000)
    parser.add_argument("--net", type=int, nargs="+", default=[256, 256], help="hidden layer sizes")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--learning-rate", type=float, default=3e-4, help="Adam step size at the start")
    parser.add_argument(
        "--final-learning-rate",
        type=float,
        default=None,
        help="the step size at the end, falling linearly from --learning-rate (default: constant)",
    )
    parser.add_argument("--correction-kpa", type=float, default=DEFAULT_CORRECTION_PA / 1e3, help="residual: +-kPa")
    parser.add_argument(
        "--band-kpa",
        type=float,
        default=None,
        help="plain SAC: action +-1 is the holding pressure +- this [kPa] (default: the whole supply)",
    )
    parser.add_argument(
        "--pressure-rate-weight", type=float, default=0.0, help="training reward's pressure-rate penalty, in [0, 1]"
    )
    parser.add_argument(
        "--reward", choices=REWARDS, default=REWARDS[0], help="training reward (evaluation: the default)"
    )
    parser.add_argument(
        "--target-entropy",
        type=float,
        default=None,
        help="SAC's entropy target (default: stable-baselines3's -1; -4 explores with less noise)",
    )
    parser.add_argument(
        "--zero-init",
        choices=("auto", "yes", "no"),
        default="auto",
        help="zero the actor's output layer (auto: yes for the residual agent)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--evaluate", metavar="POLICY.zip", default=None, help="only evaluate a saved policy")
    parser.add_argument("--max-minutes", type=float, default=None, help="stop training after this wall time")
    args = parser.parse_args(argv)
    out = args.out or f"results/{args.agent}-seed{args.seed}"
    band_pa = None if args.band_kpa is None else args.band_kpa * 1e3
    if args.evaluate is not None:
        try:
            episode = evaluate_policy(
                args.evaluate, args.agent, plant=args.plant, correction_pa=args.correction_kpa * 1e3, band_pa=band_pa
            )
        except (ValueError, ImportError) as exc:
            print(f"train_sac: {exc}", file=sys.stderr)
            return 2
        pid = evaluate(make_env("residual", plant=args.plant), lambda _obs: [0.0], AGENT_LABELS["pid"], args.plant)
        print(format_table([episode, pid]))
        print(
            "pressure-rate RMS [kPa/s] (t >= 1 s): "
            + ", ".join(f"{display_name(ep.controller)} {pressure_rate_rms_kpa_per_s(ep):.1f}" for ep in (episode, pid))
        )
        return 0
    try:
        result = train(
            args.agent,
            steps=args.steps,
            seed=args.seed,
            out_dir=out,
            plant=args.plant,
            eval_every=args.eval_every,
            learning_starts=args.learning_starts,
            net_arch=args.net,
            batch_size=args.batch_size,
            learning_rate=args.learning_rate,
            final_learning_rate=args.final_learning_rate,
            correction_pa=args.correction_kpa * 1e3,
            band_pa=band_pa,
            pressure_rate_weight=args.pressure_rate_weight,
            reward=args.reward,
            target_entropy=args.target_entropy,
            progress=not args.no_progress,
            max_wall_s=None if args.max_minutes is None else 60.0 * args.max_minutes,
            stop_on_signals=True,
            zero_initial_action={"auto": None, "yes": True, "no": False}[args.zero_init],
        )
    except (ValueError, ImportError) as exc:
        print(f"train_sac: {exc}", file=sys.stderr)
        return 2
    print(summary_table(result))
    if result.steps < args.steps:
        print(f"stopped early at {result.steps} of {args.steps} steps")
    print(f"trained {result.steps} steps in {result.wall_s:.1f} s ({result.steps_per_s:.1f} steps/s)")
    print(f"policy {result.policy_path}, curve {result.figure_path}, table {result.table_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
