"""The dm_control suite domain ``pneumatic_muscle``: conformance over every registered task
(in the spirit of dm_control's own ``suite_test.py``), dm_env's environment contract,
equality with the direct closed loop, and isolation of the force hook between environments."""

from __future__ import annotations

import pickle
import threading
import unittest

import dm_env
import mujoco
import numpy as np
import pytest
from dm_control.rl import control
from dm_control.utils import rewards
from dm_env import test_utils

from controllers import make_controller
from pm_mujoco.core.force_law import muscle_force
from pm_mujoco.core.params import MuscleParams, PlantConfig, check_seed, muscle_set
from pm_mujoco.envs import suite
from pm_mujoco.envs.policy import ControllerPolicy
from pm_mujoco.envs.suite import pneumatic_muscle as pm
from pm_mujoco.envs.suite import reward as rw
from pm_mujoco.sim.rollout import run_closed_loop

TASKS = suite.TASK_NAMES
SHORT = 0.3  # s: 30 control steps, enough for every conformance check
BACKENDS = ("native", "hook")


def _load(task, *, time_limit=SHORT, **kwargs):
    return suite.load(task, task_kwargs={"time_limit": time_limit, **kwargs})


def _uniform_policy(action_spec, seed):
    rng = np.random.RandomState(seed)

    def policy(time_step):
        del time_step
        return rng.uniform(action_spec.minimum, action_spec.maximum)

    return policy


def _trajectory(env, policy, episodes=2):
    out = []
    for _ in range(episodes):
        ts = env.reset()
        out.append(ts)
        while not ts.last():
            ts = env.step(policy(ts))
            out.append(ts)
    return out


def _positions(env, policy):
    ts = env.reset()
    xs = [ts.observation["position"][0]]
    while not ts.last():
        ts = env.step(policy(ts))
        xs.append(ts.observation["position"][0])
    return np.array(xs)


# -- registry and loading --------------------------------------------------------------------
def test_registry_lists_the_four_tasks():
    assert set(TASKS) == {"step", "sine", "random_steps", "chirp"}
    assert suite.ALL_TASKS == tuple(("pneumatic_muscle", t) for t in TASKS)
    assert set(suite.SUITE.tagged("seed")) == {"step", "sine"}


def test_load_rejects_unknown_task_and_accepts_domain_prefix():
    with pytest.raises(ValueError, match=r"valid tasks: .*random_steps"):
        suite.load("swingup")
    env = suite.load("pneumatic_muscle/step", {"time_limit": 0.05})
    assert isinstance(env, control.Environment)


def test_task_kwargs_choose_the_plant():
    env = _load("step", plant="C1", scales={"K0": 1.05}, coulomb_friction_n=1.0, viscous_friction_ns_per_m=3.0)
    config = env.physics.config
    assert config.muscle == muscle_set("C1").scaled(K0=1.05)
    assert config.coulomb_friction_n == 1.0
    assert config.viscous_friction_ns_per_m == 3.0
    assert env.physics.named.model.dof_frictionloss["slider"] == 1.0
    assert env.physics.backend == "native"
    with pytest.raises(ValueError, match="Parameter `plant`"):
        _load("step", plant="C3")
    with pytest.raises(ValueError, match="Parameter `time_limit`"):
        _load("step", time_limit=0.0)


def test_control_step_and_time_limit_defaults():
    env = suite.load("sine")
    assert env.physics.timestep() == pytest.approx(1e-3)
    assert env.control_timestep() == pytest.approx(0.01)
    assert env.physics.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    n = 0
    ts = env.reset()
    while not ts.last():
        ts = env.step([2.0e5])
        n += 1
    assert n == round(pm.DEFAULT_TIME_LIMIT_S / pm.CONTROL_TIMESTEP_S)


# -- generic conformance over every registered task ------------------------------------------------
@pytest.mark.parametrize("task", TASKS)
def test_components_have_names(task):
    model = _load(task).physics.model
    fields = [
        ("body", "nbody"), ("joint", "njnt"), ("geom", "ngeom"), ("site", "nsite"), ("camera", "ncam"),
        ("light", "nlight"), ("mesh", "nmesh"), ("hfield", "nhfield"), ("texture", "ntex"),
        ("material", "nmat"), ("equality", "neq"), ("tendon", "ntendon"), ("actuator", "nu"),
        ("sensor", "nsensor"), ("numeric", "nnumeric"), ("text", "ntext"), ("tuple", "ntuple"),
    ]  # fmt: skip
    for obj, size in fields:
        for i in range(getattr(model, size)):
            assert model.id2name(i, obj), f"unnamed {obj} {i}"
    assert model.ncam >= 2


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("task", TASKS)
def test_task_conforms_to_spec(task, backend):
    env = _load(task, backend=backend)
    obs_spec = env.observation_spec()
    action_spec = env.action_spec()
    assert list(obs_spec) == list(pm.OBSERVATION_NAMES)
    assert action_spec.shape == (1,)
    lo, hi = env.physics.named.model.actuator_ctrlrange["muscle"]
    assert (action_spec.minimum[0], action_spec.maximum[0]) == (lo, hi) == (0.0, 6.0e5)
    for ts in _trajectory(env, _uniform_policy(action_spec, 0)):
        assert set(ts.observation) == set(obs_spec)
        for name, spec in obs_spec.items():
            arr = ts.observation[name]
            spec.validate(arr)
            assert arr.shape == spec.shape and arr.dtype == spec.dtype
            assert np.all(np.isfinite(arr)), name
        if ts.first():
            assert ts.reward is None and ts.discount is None
        else:
            assert isinstance(ts.reward, float) and 0.0 <= ts.reward <= 1.0
            assert isinstance(ts.discount, float) and 0.0 <= ts.discount <= 1.0


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_gives_the_same_episode(task):
    def run(seed):
        env = _load(task, random=seed)
        return _trajectory(env, _uniform_policy(env.action_spec(), seed))

    for a, b in zip(run(0), run(0), strict=True):
        assert a.step_type == b.step_type
        assert a.reward == b.reward
        assert a.discount == b.discount
        for key in a.observation:
            np.testing.assert_array_equal(a.observation[key], b.observation[key], err_msg=key)


def _same_steps(first, second) -> bool:
    return len(first) == len(second) and all(
        a.step_type == b.step_type
        and a.reward == b.reward
        and a.discount == b.discount
        and all(np.array_equal(a.observation[k], b.observation[k]) for k in a.observation)
        for a, b in zip(first, second, strict=True)
    )


@pytest.mark.parametrize("task", ["random_steps", "sine"])
def test_reseed_replays_a_task_built_with_that_seed(task):
    env = _load(task, time_limit=2.0, random=3)
    _trajectory(env, _uniform_policy(env.action_spec(), 0), episodes=1)  # move the stream on
    for seed in (5, 5, 6):  # twice the same (the in-place reseed), then another
        fresh = _load(task, time_limit=2.0, random=seed)
        expected = _trajectory(fresh, _uniform_policy(fresh.action_spec(), 1))
        env.task.reseed(seed)
        assert _same_steps(_trajectory(env, _uniform_policy(env.action_spec(), 1)), expected)


def test_reseed_never_reseeds_a_random_state_it_was_given():
    given = np.random.RandomState(9)
    env = _load("random_steps", time_limit=1.0)
    env.task.reseed(given)  # draws the first targets from it
    assert env.task.random is given
    state = given.get_state()[1].copy()
    env.task.reseed(4)
    assert env.task.random is not given and np.array_equal(given.get_state()[1], state)
    with pytest.raises(ValueError, match="`random`"):
        env.task.reseed(-1)


@pytest.mark.parametrize("task", TASKS)
def test_observation_arrays_dont_share_memory(task):
    env = _load(task)
    first = env.reset()
    second = env.step(np.zeros(1))
    for name, arr in first.observation.items():
        assert not np.may_share_memory(arr, second.observation[name]), name
    names = list(second.observation)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert not np.may_share_memory(second.observation[a], second.observation[b])


@pytest.mark.parametrize("task", TASKS)
def test_task_supports_environment_kwargs(task):
    env = suite.load(task, {"time_limit": SHORT}, environment_kwargs={"flat_observation": True})
    assert set(env.observation_spec()) == {control.FLAT_OBSERVATION_KEY}
    assert env.reset().observation[control.FLAT_OBSERVATION_KEY].shape == (len(pm.OBSERVATION_NAMES),)


# -- dm_env's environment contract ------------------------------------------------------------------
class _ContractBase(test_utils.EnvironmentTestMixin):
    task = "step"

    def make_object_under_test(self):
        return _load(self.task, time_limit=0.15)  # 15 steps: the default 20-action sequence reaches LAST


for _task in TASKS:
    _name = f"TestDmEnvContract_{_task}"
    globals()[_name] = type(_name, (_ContractBase, unittest.TestCase), {"task": _task})
del _task, _name


# -- task semantics -------------------------------------------------------------------------------
def test_episode_starts_at_rest_at_zero_with_minimum_pressure():
    env = _load("sine")
    env.reset()
    env.step([3.0e5])
    obs = env.reset().observation
    assert obs["position"][0] == 0.0 and obs["velocity"][0] == 0.0
    assert obs["pressure"][0] == 0.0
    assert env.physics.time() == 0.0


@pytest.mark.parametrize("task", TASKS)
def test_reference_is_that_of_the_next_decision(task):
    env = _load(task, random=1)
    ts = env.reset()
    reference = env.task.reference
    for k in range(1, 6):
        t = k * pm.CONTROL_TIMESTEP_S
        ts = env.step([2.0e5])
        xr, xrd, xrdd = reference(t)
        assert ts.observation["reference_position"][0] == xr
        assert ts.observation["reference_velocity"][0] == xrd
        assert ts.observation["reference_acceleration"][0] == xrdd
        assert env.physics.time() == pytest.approx(t)
    assert ts.observation["pressure"][0] == 2.0e5


def test_action_is_clamped_to_the_pressure_range_and_checked():
    env = _load("step")
    env.reset()
    ts = env.step([1.0e7])
    assert ts.observation["pressure"][0] == 6.0e5
    ts = env.step([-5.0])
    assert ts.observation["pressure"][0] == 0.0
    with pytest.raises(ValueError, match="Parameter `action`"):
        env.step([np.nan])
    with pytest.raises(ValueError, match="Parameter `action`"):
        env.step([1.0, 2.0])


def test_normalized_action():
    env = _load("step", normalized_action=True)
    spec = env.action_spec()
    assert (spec.minimum[0], spec.maximum[0]) == (-1.0, 1.0)
    env.reset()
    for action, pressure in ((-1.0, 0.0), (1.0, 6.0e5), (0.0, 3.0e5), (2.0, 6.0e5)):
        assert env.step([action]).observation["pressure"][0] == pressure
    # A controller through the normalised action follows the same trajectory as through pascals.
    x_norm = _positions(_load("sine", normalized_action=True), _policy(_load("sine", normalized_action=True)))
    x_pa = _positions(_load("sine"), _policy(_load("sine")))
    assert np.max(np.abs(x_norm - x_pa)) <= 1e-9


def _policy(env, kind="ndobc"):
    return ControllerPolicy.for_environment(make_controller(kind), env)


def test_legacy_reward_is_the_documented_tolerance():
    env = _load("step", reward="legacy")
    env.reset()
    ts = env.step([0.0])
    error = abs(ts.observation["position"][0] - 0.015)
    assert ts.reward == rewards.tolerance(
        error,
        bounds=(0, rw.REWARD_BOUND_M),
        margin=rw.REWARD_MARGIN_M,
        sigmoid="gaussian",
        value_at_margin=0.1,
    )
    tol = rw.REWARD_BOUND_M + rw.REWARD_MARGIN_M
    assert rewards.tolerance(
        tol, bounds=(0, rw.REWARD_BOUND_M), margin=rw.REWARD_MARGIN_M, value_at_margin=0.1
    ) == pytest.approx(0.1)


def _wide_by_hand(e: float) -> float:
    """The documented wide term: long tail, 0.1 at 5 mm, no flat part."""
    return 1.0 / ((e / 5.0e-3) ** 2 * (1.0 / 0.1 - 1.0) + 1.0)


def _two_scale_by_hand(error_m: float) -> float:
    """The documented two-scale sum: 0.3 * long-tail(5 mm) + 0.7 * gaussian(flat to 0.02 mm, 0.1 at +0.03 mm)."""
    e = abs(error_m)
    d = max(e - 2.0e-5, 0.0) / 3.0e-5
    return 0.3 * _wide_by_hand(e) + 0.7 * 0.1 ** (d * d)


def _running_rms_by_hand(errors_m) -> tuple[list[float], list[float]]:
    """The documented default over an episode's errors: (rewards, running RMS [m])."""
    decay, total, weight, out, rms = np.exp(-0.01 / 0.3), 0.0, 0.0, [], []
    for error in errors_m:
        e = abs(error)
        total = decay * total + (1.0 - decay) * min(e, 2.0e-4) ** 2
        weight = decay * weight + (1.0 - decay)
        rms.append(np.sqrt(total / weight))
        now = 0.1 ** ((max(e - 2.0e-5, 0.0) / 3.0e-5) ** 2)
        out.append(0.3 * _wide_by_hand(e) + 0.35 * now + 0.35 * 0.1 ** ((rms[-1] / 5.0e-5) ** 2))
    return out, rms


@pytest.mark.parametrize("error_m", [0.0, 1.0e-5, 2.0e-5, 5.0e-5, 1.0e-4, 5.0e-4, 5.0e-3, 0.015, -0.03])
def test_two_scale_reward_is_the_documented_sum(error_m):
    value = rw.tracking_reward(error_m, "two_scale")
    assert value == pytest.approx(_two_scale_by_hand(error_m), rel=1e-12, abs=1e-15)


def test_default_reward_is_the_documented_running_rms_sum():
    env = _load("sine", time_limit=2.0)
    ts = env.reset()
    assert ts.observation["tracking_rms"][0] == 0.0  # nothing counted before the first step
    policy = _policy(env)
    errors, got, observed = [], [], []
    while not ts.last():
        ts = env.step(policy(ts))
        errors.append(env.physics.position() - env.task.reference(env.task.time_s)[0])
        got.append(ts.reward)
        observed.append(ts.observation["tracking_rms"][0])
    want, rms = _running_rms_by_hand(errors)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(observed, rms, rtol=1e-12, atol=1e-18)  # the ideal loop observes the reward's RMS
    assert rms[0] == 2.0e-4  # the first step's RMS is its own error, clipped (the normalised weights)
    assert max(rms[50:]) < 1.0e-4  # the clip lets the 15 mm start transient go within about 0.5 s


def test_the_rig_observes_the_running_rms_of_its_sensor():
    env = _load("sine", time_limit=0.5, rig="rig")
    ts = env.reset()
    assert ts.observation["tracking_rms"][0] == 0.0
    policy = _policy(env)
    measured, true = [], []
    while not ts.last():
        ts = env.step(policy(ts))
        measured.append(ts.observation["position"][0] - ts.observation["reference_position"][0])
        true.append(env.physics.position() - ts.observation["reference_position"][0])
    assert ts.observation["tracking_rms"][0] == pytest.approx(_running_rms_by_hand(measured)[1][-1], rel=1e-12)
    assert ts.reward == pytest.approx(_running_rms_by_hand(true)[0][-1], rel=1e-12)  # the reward: the true error
    assert not np.allclose(measured, true)  # (the sensor's delay and noise make them differ)


def test_default_reward_pays_for_precision_and_guides_from_far():
    r = rw.tracking_reward
    assert r(0.0, running_rms_m=0.0) == 1.0
    # The running RMS's term at the documented values: 0.72 at 0.019 mm, 0.23 at 0.040 mm, 0.1 at 0.05 mm.
    of_rms = (r(1.0, running_rms_m=np.array([1.9e-5, 4.0e-5, 5.0e-5])) - r(1.0, running_rms_m=1.0)) / 0.35
    np.testing.assert_allclose(of_rms, [0.717, 0.229, 0.1], atol=5e-4)
    errors = np.array([3.0e-5, 1.0e-4, 5.0e-4, 1.0e-3, 5.0e-3, 0.015, 0.03, 0.06])
    values = r(errors, running_rms_m=2.0e-4)
    assert np.all(np.diff(values) < 0.0)  # strictly decreasing: never flat, even 60 mm away
    assert np.all((values > 0.0) & (values <= 1.0))
    by_rms = r(0.0, running_rms_m=np.array([0.0, 1.0e-5, 2.0e-5, 4.0e-5, 8.0e-5]))
    assert np.all(np.diff(by_rms) < 0.0)  # no flat part in the RMS: every step of precision pays
    # Half of two_scale's narrow weight moved onto the RMS: equal where the RMS term equals the one of the error now.
    assert r(1.0e-5, running_rms_m=0.0) == pytest.approx(rw.tracking_reward(1.0e-5, "two_scale"), rel=1e-12)
    assert r(5.0e-4, running_rms_m=2.0e-4) < 0.3  # the legacy reward's full-reward band earns less than a third
    assert r(5.0e-4, "legacy") == 1.0


def test_reward_inputs_are_checked():
    with pytest.raises(ValueError, match="`running_rms_m`"):
        rw.tracking_reward(0.0)
    with pytest.raises(ValueError, match="`running_rms_m`"):
        rw.tracking_reward(0.0, running_rms_m=-1.0e-6)
    with pytest.raises(ValueError, match="`reward`"):
        rw.tracking_reward(0.0, "quadratic")
    for kwargs, name in (({"dt_s": 0.0}, "dt_s"), ({"dt_s": 0.01, "time_constant_s": 0.0}, "time_constant_s")):
        with pytest.raises(ValueError, match=f"`{name}`"):
            rw.RunningMeanSquare(**kwargs)
    with pytest.raises(ValueError, match="`clip_m`"):
        rw.RunningMeanSquare(0.01, clip_m=-1.0)


def test_pressure_rate_penalty_multiplies_the_reward():
    plain, penalised = _load("sine"), _load("sine", pressure_rate_weight=0.2)
    assert penalised.task.pressure_rate_weight == 0.2 and plain.task.pressure_rate_weight == 0.0
    plain.reset(), penalised.reset()
    previous = float(plain.physics.named.data.ctrl["muscle"])
    for action in (2.0e5, 2.0e5, 2.05e5, 1.9e5):
        a, b = plain.step([action]), penalised.step([action])
        rate = (action - previous) / 0.01
        previous = action
        factor = 1.0 - 0.2 * (1.0 - 0.1 ** ((rate / rw.PRESSURE_RATE_MARGIN_PA_PER_S) ** 2))
        assert b.reward == pytest.approx(a.reward * factor, rel=1e-12)
        assert 0.8 * a.reward <= b.reward <= a.reward
    assert b.reward < a.reward  # a 1.5 MPa/s step is penalised


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"reward": "quadratic"}, "reward"), ({"pressure_rate_weight": 1.5}, "pressure_rate_weight")],
)
def test_reward_keywords_are_checked(kwargs, name):
    with pytest.raises(ValueError, match=f"`{name}`"):
        _load("sine", **kwargs)


@pytest.fixture(scope="module")
def sine_c_episodes():
    from pm_mujoco.jobs.compare import run_comparison

    return run_comparison(("ndobc", "pid", "pid-plain", "adrc", "constant"), ("sine",), ("C",))


def test_returns_rank_the_controllers_as_their_sine_rms(sine_c_episodes):
    episodes = sine_c_episodes
    rms = {ep.controller: ep.error_stats_mm()[0] for ep in episodes}
    full = {ep.controller: ep.episode_return for ep in episodes}
    window = {ep.controller: float(ep.reward[ep.t_s[1:] >= 1.0].sum()) for ep in episodes}  # the RMS window
    by_rms = sorted(rms, key=rms.get)
    assert sorted(full, key=full.get, reverse=True) == by_rms  # the return counts the start transient
    assert sorted(window, key=window.get, reverse=True) == by_rms
    n_steps = episodes[0].n_steps
    # NDOBC and the fair PID 5 % of the maximum return apart at least (the reward's running RMS
    # is what opens the gap: see the next test); measured 8.5 % (871.8 against 787.3).
    assert full["ndobc"] - full["pid"] >= 0.05 * n_steps
    assert window["ndobc"] - window["pid"] >= 0.05 * n_steps
    assert round(full["ndobc"] - full["pid"]) == 85  # docs/envs.md: "by 85 of 1000", "8.5 % of the maximum"


def test_returns_rank_the_controllers_as_their_chirp_rms_too():
    from pm_mujoco.jobs.compare import run_comparison

    episodes = run_comparison(("ndobc", "pid", "pid-plain", "adrc", "constant"), ("chirp",), ("C",))
    rms = {ep.controller: ep.error_stats_mm()[0] for ep in episodes}
    full = {ep.controller: ep.episode_return for ep in episodes}
    assert sorted(full, key=full.get, reverse=True) == sorted(rms, key=rms.get)
    assert full["ndobc"] - full["pid"] >= 0.05 * episodes[0].n_steps


def test_the_reward_table_on_the_environments_page_is_the_measured_one(sine_c_episodes):
    from pathlib import Path

    from controllers.names import display_name

    page = (Path(__file__).resolve().parents[1] / "docs" / "envs.md").read_text()
    for ep in sine_c_episodes:
        row = f"| {display_name(ep.controller)} | {ep.episode_return:.1f} | {ep.error_stats_mm()[0]:.3f} |"
        assert row in page, row


def _largest_threshold_excess(good, bad) -> int:
    """Over every threshold, the largest (steps of ``bad`` beyond it) - (steps of ``good`` beyond it)."""
    thresholds = np.unique(np.concatenate([good, bad]))
    return max(int(np.sum(bad > t) - np.sum(good > t)) for t in thresholds)


def test_no_reward_of_the_error_alone_separates_ndobc_and_pid_by_5_percent(sine_c_episodes):
    # A reward f(|e|) in [0, 1], non-increasing, is a mixture of thresholds: sum f(e_pid) - sum f(e_ndobc)
    # is at most the largest (over thresholds) excess of the PID's steps beyond it over NDOBC's.
    by = {ep.controller: np.abs(ep.error_m[1:]) for ep in sine_c_episodes}
    excess = _largest_threshold_excess(by["ndobc"], by["pid"])
    assert excess < 0.05 * by["pid"].size
    assert (excess, by["pid"].size) == (40, 1000)  # docs/envs.md: "40 of the 1000 steps"
    two_scale = {k: float(np.sum(rw.tracking_reward(e, "two_scale"))) for k, e in by.items()}
    assert 25.0 <= two_scale["ndobc"] - two_scale["pid"] <= excess  # docs/envs.md: 25.5 of 1000
    ndobc, pid = (ep for ep in sine_c_episodes if ep.controller in ("ndobc", "pid"))
    assert ndobc.episode_return - pid.episode_return > excess  # the default remembers the friction spikes


def _largest_down_set_excess(good, bad):
    """Over every region of (|e|, |ev|) that holds each pair smaller in both errors than one of
    its own pairs, the largest (steps of ``good`` in it) - (steps of ``bad`` in it): the most that a
    reward in [0, 1] non-increasing in both errors can separate the two returns by (exact, by
    dynamic programming over the columns of a staircase)."""
    e_values = np.unique(np.concatenate([good[0], bad[0]]))
    v_values = np.unique(np.concatenate([good[1], bad[1]]))
    weight = np.zeros((v_values.size, e_values.size))
    for (e, v), sign in ((good, 1.0), (bad, -1.0)):
        np.add.at(weight, (np.searchsorted(v_values, v), np.searchsorted(e_values, e)), sign)
    column = np.concatenate([np.zeros((v_values.size, 1)), np.cumsum(weight, axis=1)], axis=1)
    best = np.maximum.accumulate(column[-1])  # the staircase's height can only grow towards small |ev|
    for j in range(v_values.size - 2, -1, -1):
        best = np.maximum.accumulate(column[j] + best)
    return float(best[-1])


def test_the_velocity_error_does_not_open_the_gap_either(sine_c_episodes):
    # docs/envs.md: the velocity error alone counts 68 steps; the best measured product of narrow terms
    # separates NDOBC and the fair PID by 36 of 1000; a staircase region fitted to the episode by 83.
    errors = {}
    for ep in sine_c_episodes:
        xrd = ep.reference.sample(ep.t_s)[1]
        errors[ep.controller] = (np.abs(ep.error_m[1:]), np.abs(ep.xd_m_per_s[1:] - xrd[1:]))
    ndobc, pid = errors["ndobc"], errors["pid"]
    assert _largest_threshold_excess(ndobc[1], pid[1]) == 68

    def product(e, v):
        narrow_e = rewards.tolerance(e, bounds=(0, 2e-5), margin=1e-5, sigmoid="gaussian", value_at_margin=0.1)
        narrow_v = rewards.tolerance(v, bounds=(0, 3e-3), margin=4e-3, sigmoid="gaussian", value_at_margin=0.1)
        return float(np.sum(narrow_e * narrow_v))

    gap = product(*ndobc) - product(*pid)
    assert 35.5 <= gap <= 36.5 < 0.05 * ndobc[0].size
    assert _largest_down_set_excess(ndobc, pid) == 83.0


def test_random_steps_targets_are_seeded_and_in_range():
    env = _load("random_steps", time_limit=30.0, random=7)
    env.reset()
    ref = env.task.reference
    env.reset()
    ref2 = env.task.reference
    assert ref != ref2  # a new draw per episode
    env_again = _load("random_steps", time_limit=30.0, random=7)
    env_again.reset()
    assert env_again.task.reference == ref  # same seed, same targets
    for r in (ref, ref2):
        lo, hi = pm.RANDOM_STEP_RANGE_M
        assert all(lo <= v <= hi for v in r.levels_m)
        dwell = np.diff(r.switch_times_s)
        assert r.switch_times_s[0] == 0.0 and len(dwell) >= 11
        assert np.all((dwell >= pm.RANDOM_STEP_DWELL_S[0]) & (dwell <= pm.RANDOM_STEP_DWELL_S[1]))
        assert r.switch_times_s[-1] < 30.0
        t = np.linspace(0.0, 30.0, 301)
        xr, _, _ = r.sample(t)
        np.testing.assert_array_equal(xr, [r(ti)[0] for ti in t])


def test_chirp_sweeps_over_the_time_limit():
    env = _load("chirp", time_limit=4.0)
    env.reset()
    ref = env.task.reference
    assert ref.duration_s == 4.0 and (ref.f0_hz, ref.f1_hz) == (0.1, 2.0)


def test_end_stop_terminates_with_discount_zero():
    env = _load("step", time_limit=5.0)
    ts = env.reset()
    n = 0
    while not ts.last():
        ts = env.step([6.0e5])  # full pressure: the mass slams the upper end stop
        n += 1
    assert ts.discount == 0.0 and n < 500
    assert env.physics.at_end_stop()
    env = _load("step", time_limit=0.5, terminate_at_end_stop=False)
    ts = env.reset()
    while not ts.last():
        ts = env.step([6.0e5])
    assert ts.discount == 1.0


# -- physics ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_physics_accessors_in_si_units(backend):
    config = PlantConfig(muscle=muscle_set("C2"))
    physics = pm.Physics.from_config(config, backend)
    assert physics.pressure_range() == (0.0, 6.0e5)
    assert physics.set_pressure(7.0e5) == 6.0e5
    physics.set_pressure(2.1e5)
    physics.step(50)
    x, xd = physics.position(), physics.velocity()
    assert x == physics.named.data.qpos["slider"][0] and xd == physics.named.data.qvel["slider"][0]
    assert 0.0 < x < 0.05
    assert physics.pressure() == physics.commanded_pressure() == 2.1e5
    assert physics.muscle_force() == pytest.approx(muscle_force(config.muscle, 2.1e5, x, xd), rel=1e-12)
    with pytest.raises(ValueError, match="Parameter `pressure_pa`"):
        physics.set_pressure(float("inf"))


def test_physics_copy_and_pickle_keep_the_plant():
    physics = pm.Physics.from_config(PlantConfig(muscle=muscle_set("C1")), "hook")
    physics.set_pressure(2.2e5)
    physics.step(20)
    twin = physics.copy()
    clone = pickle.loads(pickle.dumps(physics))
    assert twin.backend == clone.backend == "hook" and clone.config == physics.config
    for p in (physics, twin, clone):
        p.step(30)
    assert physics.position() == twin.position() == clone.position()


def test_hook_is_installed_only_while_stepping():
    env = _load("sine", backend="hook")
    env.reset()
    env.step([2.0e5])
    assert mujoco.get_mjcb_control() is None
    hook = env.physics._hook
    assert hook.data is env.physics.data.ptr  # the object the callback receives


def test_hook_pressure_is_the_physics_ctrl():
    """Setting ctrl by hand (not through the task) still drives the hook's force."""
    a = pm.Physics.from_config(PlantConfig(), "hook")
    b = pm.Physics.from_config(PlantConfig(), "native")
    for p in (2.0e5, 2.4e5, 1.9e5, 9.0e5):
        for physics in (a, b):
            physics.set_control([p])
            physics.step(10)
    assert a.position() == pytest.approx(b.position(), abs=1e-12)
    assert a.commanded_pressure() == 6.0e5


# -- equality with the direct closed loop -------------------------------------------------------------
def _assert_matches_direct(env, kind, config, backend, duration):
    """The env rollout of ``kind`` equals run_closed_loop's (both stop at the same end-stop hit)."""
    x_env = _positions(env, _policy(env, kind))
    traj = run_closed_loop(
        make_controller(kind),
        env.task.reference,
        config,
        backend=backend,
        duration_s=duration,
        on_divergence="return",
    )
    if traj.diverged:  # the env also observes the state at the stop
        assert x_env.size == traj.x_m.size + 1 and env.physics.at_end_stop()
    else:
        assert x_env.size == traj.x_m.size == round(duration / pm.CONTROL_TIMESTEP_S) + 1
    assert np.max(np.abs(x_env[: traj.x_m.size] - traj.x_m)) <= 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("task", TASKS)
def test_environment_matches_direct_rollout(task, backend):
    env = _load(task, time_limit=2.0, plant="C2", backend=backend, random=3)
    for kind in ("ndobc", "ndobc-no-observer", "pid", "constant"):
        _assert_matches_direct(env, kind, PlantConfig(muscle=muscle_set("C2")), backend, 2.0)


def test_hook_under_legacy_euler_step_matches_direct_rollout():
    """dm_control's legacy step starts with mj_step2 for Euler (docs/design.md, "Decisions"): the hook
    must still use the new action on the first substep; asymmetric damping exercises the mode."""
    muscle = MuscleParams(B0d=40.0, B1d=-1.0e-4).scaled(F=1.05)
    config = PlantConfig(muscle=muscle, integrator="Euler")
    env = _load("sine", time_limit=1.5, plant=config, backend="hook")
    assert env.physics.legacy_step
    for kind in ("pid", "ndobc"):
        _assert_matches_direct(env, kind, config, "hook", 1.5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_valve_lag_plant_matches_direct_rollout(backend):
    config = PlantConfig(muscle=muscle_set("C1"), valve_time_constant_s=0.01)
    env = _load("sine", time_limit=1.0, plant=config, backend=backend)
    assert env.reset().observation["pressure"][0] == 0.0
    lagged = env.step([2.0e5]).observation["pressure"][0]
    assert 0.5 * 2.0e5 < lagged < 2.0e5  # the chamber follows the command with tau = 10 ms
    _assert_matches_direct(env, "constant", config, backend, 1.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_observers_get_the_same_chamber_pressure_in_the_suite_and_the_rollout(backend):
    """With a valve lag both loops tell the controller the hold's mean chamber pressure."""
    config = PlantConfig(muscle=muscle_set("C1"), valve_time_constant_s=0.002)
    env = _load("sine", time_limit=1.0, plant=config, backend=backend)
    for kind in ("ndobc", "pid"):
        _assert_matches_direct(env, kind, config, backend, 1.0)


# -- isolation: two environments with different plants in one process ---------------------------------------
def _isolation_envs():
    return [
        _load("sine", time_limit=1.0, plant="C1", backend="hook"),
        _load("sine", time_limit=1.0, plant="C2", backend="hook"),
        _load("sine", time_limit=1.0, plant="C2", backend="native"),
    ]


def test_two_environments_interleaved_equal_each_alone():
    alone = [_positions(env, _policy(env)) for env in _isolation_envs()]
    envs = _isolation_envs()
    policies = [_policy(env) for env in envs]
    steps = [env.reset() for env in envs]
    xs = [[ts.observation["position"][0]] for ts in steps]
    while not all(ts.last() for ts in steps):
        for i, (env, policy) in enumerate(zip(envs, policies, strict=True)):
            steps[i] = env.step(policy(steps[i]))
            xs[i].append(steps[i].observation["position"][0])
    for a, b in zip(alone, xs, strict=True):
        np.testing.assert_array_equal(a, np.array(b))
    assert not np.array_equal(alone[0], alone[1])  # the plants differ
    np.testing.assert_allclose(alone[1], alone[2], atol=1e-12)  # hook == native on the same plant


def _native_envs():
    return [_load("sine", time_limit=1.0, plant=name, backend="native") for name in ("C1", "C2")]


def test_two_environments_in_threads_equal_each_alone():
    """Native environments run side by side (the hook path steps in one thread at a time)."""
    alone = [_positions(env, _policy(env)) for env in _native_envs()]
    assert not np.array_equal(alone[0], alone[1])  # the plants differ
    envs = _native_envs()
    results: list = [None, None]
    errors: list = []

    def worker(i):
        try:
            results[i] = _positions(envs[i], _policy(envs[i]))
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for a, b in zip(alone, results, strict=True):
        np.testing.assert_array_equal(a, b)


def test_step_type_sequence():
    env = _load("step", time_limit=0.05)
    types = [ts.step_type for ts in _trajectory(env, lambda ts: [2.0e5], episodes=1)]
    assert types[0] == dm_env.StepType.FIRST and types[-1] == dm_env.StepType.LAST
    assert len(types) == 6


def test_generator_seed_is_refused_clearly():
    from pm_mujoco.envs import suite

    with pytest.raises(ValueError, match=r"Parameter `random`: a numpy.random.Generator is not accepted"):
        suite.load("sine", task_kwargs={"random": np.random.default_rng(0)})
    assert check_seed("seed", np.random.RandomState(1)) is not None
    env = suite.load("sine", task_kwargs={"random": np.random.RandomState(0), "time_limit": 0.05})
    env.reset()
