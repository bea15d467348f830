"""A Gymnasium rollout of the NDOBC controller: the loop an agent would sit in, training nothing.

The controller acts through the Gymnasium environment ``pm_mujoco/Sine-v0`` as an agent would:
it reads the observation, returns an action and receives the reward. A controller works in SI
units, so it reads the unscaled observation ``info["observation_si"]`` and the environment is
made with ``normalized_action=False`` (actions in pascals; an agent would rather use the default,
[-1, 1] with 0 at the holding pressure of the reference).
:class:`pm_mujoco.envs.policy.ControllerPolicy` turns the controller into that policy (the closed
loop's own sample, :func:`pm_mujoco.sim.engine.control_sample`), so the return equals the one
``pm-mujoco compare`` reports for NDOBC on the sine, plant C (``tests/test_gymnasium_env.py`` pins
it).

Usage::

    python examples/gymnasium_rollout.py                     # NDOBC, sine, plant C
    python examples/gymnasium_rollout.py --controller pid --env pm_mujoco/Chirp-v0 --plant C2
"""

from __future__ import annotations

import argparse
import sys

import gymnasium

import pm_mujoco  # noqa: F401  (registers the pm_mujoco/... ids)
from controllers import CONTROLLER_KINDS, make_controller
from pm_mujoco.envs.policy import ControllerPolicy


def gymnasium_return(controller: str = "ndobc", env_id: str = "pm_mujoco/Sine-v0", seed: int = 0, **task_kwargs):
    """Run one episode of ``env_id`` with ``controller`` as the policy; (return, steps, terminated)."""
    env = gymnasium.make(env_id, normalized_action=False, **task_kwargs)
    _observation, info = env.reset(seed=seed)
    # The policy reads the supply range and the valve of the dm_control task; it answers in pascals.
    policy = ControllerPolicy.for_environment(make_controller(controller), env.unwrapped.dm_env)
    action = policy.action(info["observation_si"], first=True)
    total, steps = 0.0, 0
    while True:
        _observation, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        if terminated or truncated:
            break
        action = policy.action(info["observation_si"], first=False)
    env.close()
    return total, steps, terminated


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", choices=CONTROLLER_KINDS, default="ndobc")
    parser.add_argument("--env", default="pm_mujoco/Sine-v0", help="a pm_mujoco/... Gymnasium id")
    parser.add_argument("--plant", choices=("C", "C1", "C2"), default="C")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    total, steps, terminated = gymnasium_return(args.controller, args.env, args.seed, plant=args.plant)
    end = "safety stop" if terminated else "time limit"
    print(f"{args.controller} on {args.env}, plant {args.plant}: return {total:.6f} over {steps} steps ({end})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
