"""The Gymnasium ids over the dm_control tasks: check_env, the same episodes, the spaces."""

from __future__ import annotations

import importlib.util
import math
import sys
import unittest
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from dm_env import test_utils
from gymnasium.utils.env_checker import check_env

import pm_mujoco  # noqa: F401  (registers the ids)
from controllers import make_controller
from pm_mujoco.core.params import SLIDER_RANGE_M, muscle_set
from pm_mujoco.envs import suite
from pm_mujoco.envs.gymnasium_env import (
    END_STOP_GIVE_M,
    GYMNASIUM_IDS,
    OBSERVATION_KEYS,
    OBSERVATION_SCALES,
    PneumaticMuscleEnv,
    velocity_bound_m_per_s,
)
from pm_mujoco.envs.policy import ControllerPolicy
from pm_mujoco.envs.suite.pneumatic_muscle import OBSERVATION_NAMES
from pm_mujoco.jobs.compare import run_comparison
from pm_mujoco.views.gl_backend import NoBackendError, select_backend

IDS = tuple(GYMNASIUM_IDS)
EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "gymnasium_rollout.py"


def _gl_or_reason() -> str | None:
    try:
        select_backend()
    except NoBackendError as exc:
        return str(exc)
    return None


def test_the_four_ids_are_registered():
    assert set(IDS) == {"pm_mujoco/Step-v0", "pm_mujoco/Sine-v0", "pm_mujoco/RandomSteps-v0", "pm_mujoco/Chirp-v0"}
    assert set(GYMNASIUM_IDS.values()) == set(suite.TASK_NAMES)
    for env_id in IDS:
        assert env_id in gymnasium.registry


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_with_warnings_as_errors(env_id):
    why = _gl_or_reason()
    env = gymnasium.make(env_id, time_limit=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=why is not None)
    env.close()
    if why is not None:
        pytest.skip(f"check_env passed without its render check: no OpenGL backend ({why})")


def _run(env, seed: int | None, law_seed: int):
    """One episode under a noisy proportional law on the scaled error: (rows, infos)."""
    rng = np.random.default_rng(law_seed)
    obs, info = env.reset(seed=seed)
    rows, infos = [(obs, None, False, False)], [info]
    while True:
        a = np.array([np.clip(-0.01 * obs["tracking_error"][0] + rng.normal(0.0, 0.02), -1.0, 1.0)])
        obs, reward, terminated, truncated, info = env.step(a)
        rows.append((obs, reward, terminated, truncated))
        infos.append(info)
        if terminated or truncated:
            return rows, infos


def _same(a: dict, b) -> bool:
    return all(np.array_equal(a[k], b[k]) and a[k].dtype == b[k].dtype for k in b)


def _same_rows(first, second) -> bool:
    return len(first) == len(second) and all(
        _same(o1, o2) and r1 == r2 and (t1, u1) == (t2, u2)
        for (o1, r1, t1, u1), (o2, r2, t2, u2) in zip(first, second, strict=True)
    )


@pytest.mark.parametrize("env_id", ["pm_mujoco/RandomSteps-v0", "pm_mujoco/Chirp-v0"])
def test_seeded_episode_is_bit_identical_and_equals_the_dm_control_episode(env_id):
    kwargs = {"time_limit": 1.5, "plant": "C1"}
    env = gymnasium.make(env_id, **kwargs)
    dm_before = env.unwrapped.dm_env
    first, infos = _run(env, 7, law_seed=7)
    _run(env, None, law_seed=8)  # the next episode of the stream in between
    again, _ = _run(env, 7, law_seed=7)  # the same env, seeded again
    fresh, _ = _run(gymnasium.make(env_id, **kwargs), 7, law_seed=7)  # a new env
    assert len(first) == 151
    assert _same_rows(first, again) and _same_rows(first, fresh)
    assert env.unwrapped.dm_env is dm_before  # the seeded resets kept the model
    dm = suite.load(GYMNASIUM_IDS[env_id], {"random": 7, **kwargs})
    ts = dm.reset()
    assert _same(infos[0]["observation_si"], ts.observation)
    moved = 0.0
    for info, (_obs, reward, terminated, truncated) in zip(infos[1:], first[1:], strict=True):
        ts = dm.step([info["pressure_command_pa"]])
        assert _same(info["observation_si"], ts.observation)
        assert reward == ts.reward
        assert terminated == (ts.last() and ts.discount == 0.0)
        assert truncated == (ts.last() and ts.discount != 0.0)
        moved = max(moved, abs(info["position_m"]))
    assert first[-1][3] and not first[-1][2]  # the time limit ended it
    assert moved > 0.002  # a real motion was compared (mm, not a mass at rest)


def test_another_seed_draws_other_targets():
    env = gymnasium.make("pm_mujoco/RandomSteps-v0", time_limit=1.0)
    env.reset(seed=1)
    one = env.unwrapped.dm_env.task.reference
    env.reset(seed=2)
    assert env.unwrapped.dm_env.task.reference != one
    env.reset(seed=1)
    assert env.unwrapped.dm_env.task.reference == one


def test_observations_are_scaled_and_info_holds_the_si_values():
    kwargs = {"time_limit": 1.5, "normalized_action": False}
    env = gymnasium.make("pm_mujoco/Sine-v0", **kwargs)
    raw = gymnasium.make("pm_mujoco/Sine-v0", scale_observations=False, **kwargs)
    assert set(env.observation_space.spaces) == set(OBSERVATION_KEYS)
    policy = ControllerPolicy.for_environment(make_controller("pid"), env.unwrapped.dm_env)
    (obs, info), (obs_raw, _) = env.reset(seed=0), raw.reset(seed=0)
    scales = {**OBSERVATION_SCALES, "pressure": (3.0e5, 3.0e5)}
    first, largest = True, dict.fromkeys(OBSERVATION_KEYS, 0.0)
    while True:
        si = info["observation_si"]
        assert set(si) == set(OBSERVATION_NAMES)
        values = {**si, "tracking_error": si["position"] - si["reference_position"]}
        for key in OBSERVATION_KEYS:
            offset, scale = scales[key]
            assert obs[key][0] == (values[key][0] - offset) / scale, key
            assert obs_raw[key][0] == values[key][0], key
            if info["time_s"] >= 0.5:  # past the start transient
                largest[key] = max(largest[key], abs(obs[key][0]))
        a = policy.action(si, first=first)
        first = False
        (obs, _, terminated, truncated, info), (obs_raw, *_) = env.step(a), raw.step(a)
        assert info["position_m"] == env.unwrapped.dm_env.physics.position()
        assert info["tracking_error_m"] == info["position_m"] - info["observation_si"]["reference_position"][0]
        if terminated or truncated:
            break
    assert truncated
    assert all(0.0 < v < 2.0 for v in largest.values()), largest  # about unit range while tracking
    assert largest["tracking_error"] < 0.5  # mm


def test_info_gives_the_true_position_under_a_noisy_sensor():
    env = gymnasium.make("pm_mujoco/Sine-v0", time_limit=0.3, rig="rig")
    env.reset(seed=0)
    differ = 0
    for _ in range(25):
        _obs, reward, *_, info = env.step(np.array([0.0]))
        physics = env.unwrapped.dm_env.physics
        assert info["position_m"] == physics.position()
        xr = info["observation_si"]["reference_position"][0]
        assert info["tracking_error_m"] == info["position_m"] - xr
        assert reward == float(env.unwrapped.dm_env.task.get_reward(physics))  # the reward sees the truth
        differ += info["observation_si"]["position"][0] != info["position_m"]
    assert differ > 0  # the sensor's reading is not the true position


def test_end_at_the_safety_stop_is_terminated():
    env = gymnasium.make("pm_mujoco/Step-v0")
    env.reset(seed=0)
    steps = 0
    while True:
        _obs, _r, terminated, truncated, info = env.step(np.array([1.0]))  # 600 kPa: up into the stop
        steps += 1
        if terminated or truncated:
            break
    assert terminated and not truncated and steps < 100
    assert info["time_s"] == pytest.approx(steps * 0.01)
    with pytest.raises(ValueError, match="call reset"):
        env.step(np.array([0.0]))


def test_normalised_action_is_zero_at_the_holding_pressure_of_the_reference():
    env = gymnasium.make("pm_mujoco/Sine-v0", time_limit=0.1, plant="C2")
    _obs, info = env.reset(seed=0)
    assert env.action_space.low[0] == -1.0 and env.action_space.high[0] == 1.0
    muscle = muscle_set("C2")
    for a in (0.0, -1.0, 1.0, -0.5, 0.25):
        xr = info["observation_si"]["reference_position"][0]
        hold = muscle.holding_pressure_pa(xr)
        assert info["holding_pressure_pa"] == pytest.approx(hold, rel=1e-12)
        expected = {0.0: hold, -1.0: 0.0, 1.0: 6.0e5, -0.5: 0.5 * hold, 0.25: hold + 0.25 * (6.0e5 - hold)}[a]
        assert env.unwrapped.action_for_pressure(expected) == pytest.approx(a, abs=1e-12)
        _obs, _r, _t, _u, info = env.step(np.array([a]))
        assert info["pressure_command_pa"] == pytest.approx(expected, rel=1e-12, abs=1e-9)
        assert info["observation_si"]["pressure"][0] == info["pressure_command_pa"]
    pascals = gymnasium.make("pm_mujoco/Sine-v0", normalized_action=False)
    assert pascals.action_space.high[0] == 6.0e5
    pascals.reset(seed=0)
    *_, info = pascals.step(np.array([1.234e5]))
    assert info["pressure_command_pa"] == 1.234e5


def test_action_zero_holds_the_reference_within_the_friction_band():
    env = gymnasium.make("pm_mujoco/Step-v0", time_limit=3.0)
    env.reset(seed=0)
    while True:
        *_, terminated, truncated, info = env.step(np.array([0.0]))
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert abs(info["tracking_error_m"]) < 1.0e-3  # 15 mm from the start; Coulomb friction stops it short


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"normalized_action": 1}, "normalized_action"), ({"scale_observations": "no"}, "scale_observations")],
)
def test_options_are_checked(kwargs, name):
    with pytest.raises(ValueError, match=f"`{name}`"):
        PneumaticMuscleEnv("sine", **kwargs)


def test_finite_bounds_hold_in_a_hard_episode():
    """Random full-range pressures with the stops unchecked: the mass bangs into both stops,
    and every observation stays in its box (nothing clipped)."""
    env = gymnasium.make("pm_mujoco/Sine-v0", time_limit=5.0, terminate_at_end_stop=False, plant="C2")
    space = env.observation_space
    for key, box in space.spaces.items():
        assert np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high)), key
    offset, scale = OBSERVATION_SCALES["position"]
    assert tuple(space["position"].low) == ((SLIDER_RANGE_M[0] - END_STOP_GIVE_M - offset) / scale,)
    assert tuple(space["pressure"].high) == (1.0,)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    xs, vs = [], []
    while True:
        obs, _r, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs in space
        xs.append(info["observation_si"]["position"][0])
        vs.append(abs(obs["velocity"][0]))
        if terminated or truncated:
            break
    assert info["observation_clipped"] == 0
    assert min(xs) < SLIDER_RANGE_M[0] and max(xs) > SLIDER_RANGE_M[1]  # both stops were hit
    assert max(vs) < space["velocity"].high[0]


def test_velocity_bound_by_hand():
    """Set C, default friction: F = |(F1 - K1*x)*P + F0 - K0*x| at x = 65 mm, P = 600 kPa, + M*g + 2 N."""
    env = PneumaticMuscleEnv("sine")
    x, p = SLIDER_RANGE_M[1] + END_STOP_GIVE_M, 6.0e5
    f = abs((7.1975e-4 + 5.703e-2 * x) * p - 103.36 - 1.5010e4 * x) + 0.829 * 9.81 + 2.0
    bn = -(52.08 - 1.245e-4 * p) - 5.0  # negative damping at 600 kPa [N*s/m]
    span = SLIDER_RANGE_M[1] - SLIDER_RANGE_M[0] + 2 * END_STOP_GIVE_M
    a = bn * span / 0.829
    bound = velocity_bound_m_per_s(env.dm_env.physics)
    assert bound == pytest.approx(a + math.sqrt(a * a + 2 * f * span / 0.829))
    assert round(bound, 1) == 20.6  # the value quoted in the docs


def test_task_kwargs_pass_through_and_render_fps():
    env = gymnasium.make("pm_mujoco/Sine-v0", plant="C2", time_limit=0.25, coulomb_friction_n=1.5)
    env.reset(seed=0)
    physics = env.unwrapped.dm_env.physics
    assert physics.config.muscle.K0 == pytest.approx(1.1 * 1.5010e4)
    assert physics.config.coulomb_friction_n == 1.5
    steps = 0
    while True:
        *_, terminated, truncated, _ = env.step(np.array([-0.45]))
        steps += 1
        if terminated or truncated:
            break
    assert steps == 25
    assert env.metadata["render_fps"] == 100.0
    with pytest.raises(TypeError, match="no_such_option"):
        gymnasium.make("pm_mujoco/Sine-v0", no_such_option=1)


def test_render_rgb_array():
    why = _gl_or_reason()
    if why is not None:
        pytest.skip(f"no OpenGL backend: {why}")
    env = gymnasium.make("pm_mujoco/Sine-v0", render_mode="rgb_array", render_size=(96, 64))
    env.reset(seed=0)
    first = env.render()
    for _ in range(30):
        env.step(np.array([-0.3]))  # 0.7 times the holding pressure of the sine: the mass rises
    later = env.render()
    assert first.shape == later.shape == (64, 96, 3) and first.dtype == np.uint8
    assert not np.array_equal(first, later)  # the mass moved, the muscle swelled
    env.close()


def test_example_return_equals_the_dm_control_compare():
    spec = importlib.util.spec_from_file_location("gymnasium_rollout", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("gymnasium_rollout", example)
    spec.loader.exec_module(example)
    total, steps, terminated = example.gymnasium_return("ndobc", "pm_mujoco/Sine-v0", seed=0)
    episode = run_comparison(("ndobc",), ("sine",), ("C",))[0]
    assert steps == episode.n_steps == 1000 and not terminated
    assert total == sum(episode.reward.tolist())  # the same rewards, added in the same order
    assert total == pytest.approx(episode.episode_return, rel=1e-12)  # (np.sum adds pairwise)
    assert total > 0.75 * steps  # NDOBC's running RMS is ~0.02 mm after the start: ~0.8 per step


class _NormalisedContract(test_utils.EnvironmentTestMixin):
    """dm_env's own contract on the dm_control tasks as the Gymnasium ids configure them
    (normalised actions; tests/test_suite.py runs it on the defaults)."""

    task = "step"

    def make_object_under_test(self):
        return suite.load(self.task, task_kwargs={"time_limit": 0.15, "normalized_action": True})


for _task in suite.TASK_NAMES:
    _name = f"TestDmEnvContractNormalised_{_task}"
    globals()[_name] = type(_name, (_NormalisedContract, unittest.TestCase), {"task": _task})
del _task, _name
