"""The learning baseline (pm_mujoco.envs.learning, examples/train_sac.py): the residual env, and a smoke training."""

from __future__ import annotations

import importlib.util
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pm_mujoco.envs import learning
from pm_mujoco.envs.learning import DEFAULT_CORRECTION_PA, HoldingBand, ResidualPID, evaluate, make_env
from pm_mujoco.jobs.compare import format_table, run_comparison

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "train_sac.py"
PLOT_SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "plot_learning_curves.py"


def test_residual_with_zero_correction_is_the_fair_pid_of_compare_bit_for_bit():
    ours = evaluate(make_env("residual"), lambda _obs: np.zeros(1), "pid")
    (theirs,) = run_comparison(["pid"], ["sine"], ["C"])
    for name in ("t_s", "x_m", "xr_m", "pressure_pa", "reward"):
        assert np.array_equal(getattr(ours, name), getattr(theirs, name)), name
    assert format_table([ours]) == format_table([theirs])
    assert learning.pressure_rate_rms_kpa_per_s(ours) == learning.pressure_rate_rms_kpa_per_s(theirs)


def test_residual_action_adds_its_correction_to_the_pid_command():
    env = make_env("residual", time_limit=0.5)
    observation, _ = env.reset(seed=0)
    lo, hi = env.unwrapped.dm_env.physics.pressure_range()
    for a in (0.5, -1.0, 0.25, 1.0):
        p_pid = env.pid_command_pa
        scaled = (p_pid - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
        assert observation["pid_pressure"][0] == pytest.approx(min(max(scaled, -1.0), 1.0))
        expected = min(max(p_pid + a * DEFAULT_CORRECTION_PA, lo), hi)
        assert env.pressure_for_action([a]) == expected
        observation, _, terminated, truncated, info = env.step(np.array([a]))
        assert info["pressure_command_pa"] == expected
        assert info["pid_command_pa"] == p_pid
        assert not (terminated or truncated)


def test_residual_env_passes_the_gymnasium_checker():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped")  # it is a wrapper, by design
        check_env(make_env("residual", time_limit=0.2), skip_render_check=True)


def test_band_action_is_the_holding_pressure_plus_its_band_and_zero_is_the_envs_zero():
    """``make_env("sac", band_pa=...)``: action a applies P_hold + a * band (clamped), and a = 0 is the
    plain env's own action 0 (the holding pressure), so both zero-action episodes are the same, bit for bit."""
    band = 2.0e4
    env = make_env("sac", band_pa=band, time_limit=0.5)
    plain = make_env("sac", time_limit=0.5)
    observation, _ = env.reset(seed=0)
    plain_observation, _ = plain.reset(seed=0)
    lo, hi = env.unwrapped.dm_env.physics.pressure_range()
    assert isinstance(env, HoldingBand) and env.band_pa == band
    for a in (0.5, -1.0, 3.0, 0.0):
        hold = env.unwrapped.holding_pressure_pa()
        expected = min(max(hold + min(max(a, -1.0), 1.0) * band, lo), hi)
        assert env.pressure_for_action([a]) == expected
        observation, _, _, _, info = env.step(np.array([a]))
        assert info["pressure_command_pa"] == expected and info["holding_pressure_pa"] != hold
    zero = evaluate(make_env("sac", band_pa=band), lambda _obs: np.zeros(1), "SAC")
    assert np.array_equal(zero.x_m, evaluate(make_env("sac"), lambda _obs: np.zeros(1), "SAC").x_m)
    assert set(observation) == set(plain_observation)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped")  # it is a wrapper, by design
        check_env(make_env("sac", band_pa=band, time_limit=0.2), skip_render_check=True)


def test_after_the_first_second_the_fair_pid_stays_within_4_3_kpa_of_the_holding_pressure():
    """docs/envs.md's reason for SAC's band: on the sine, plant C, the fair PID's command is within
    4.3 kPa of the holding pressure from t = 1 s on (within 150 kPa during the start)."""
    env = make_env("residual")
    _, info = env.reset(seed=0)
    offsets, times = [], []
    while True:
        offsets.append(env.pid_command_pa - info["holding_pressure_pa"])
        times.append(info["time_s"])
        _, _, terminated, truncated, info = env.step(np.zeros(1))
        if terminated or truncated:
            break
    offsets, times = np.abs(offsets), np.array(times)
    assert 3.5e3 < np.max(offsets[times >= 1.0]) <= 4.3e3  # measured 4.24 kPa
    assert 1.0e5 < np.max(offsets) <= 1.5e5  # the start, 15 mm off the reference


@pytest.mark.parametrize(
    ("build", "name"),
    [
        (lambda: make_env("ppo"), "agent"),
        (lambda: make_env("residual", correction_pa=0.0), "correction_pa"),
        (lambda: ResidualPID(make_env("sac")), "env"),
        (lambda: make_env("sac", band_pa=-1.0), "band_pa"),
        (lambda: make_env("sac", band_pa=float("inf")), "band_pa"),
        (lambda: HoldingBand(make_env("sac"), 1e4), "env"),
        (lambda: learning.train("residual", steps=10, band_pa=1e4), "band_pa"),
        (lambda: learning.train("sac", steps=0), "steps"),
        (lambda: learning.train("sac", steps=10, seed=-1), "seed"),
        (lambda: learning.train("sac", steps=10, target_entropy=float("nan")), "target_entropy"),
        (lambda: learning.train("sac", steps=10, reward="quadratic"), "reward"),
        (lambda: learning.train("sac", steps=10, learning_rate=0.0), "learning_rate"),
        (lambda: learning.train("sac", steps=10, final_learning_rate=float("nan")), "final_learning_rate"),
    ],
)
def test_bad_options_name_the_parameter(build, name):
    with pytest.raises(ValueError, match=f"`{name}`"):
        build()


def test_the_learning_rate_falls_linearly_to_its_final_value():
    schedule = learning._schedule(3e-4, 1e-5)
    assert schedule(1.0) == 3e-4 and schedule(0.0) == 1e-5
    assert schedule(0.5) == pytest.approx(0.5 * (3e-4 + 1e-5), rel=1e-15)
    assert learning._schedule(3e-4, None) == 3e-4  # constant: stable-baselines3 takes the number


SMOKE = {"steps": 300, "learning_starts": 100, "eval_every": 150, "net_arch": (16, 16), "batch_size": 32}


def _rows(folder: Path) -> list[dict]:
    return json.loads((folder / "evaluation.json").read_text())["rows"]


def _load_script(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script


def _script():
    return _load_script(EXAMPLE, "train_sac")


def _check_outputs(result) -> None:
    for path in (result.policy_path, result.figure_path, result.table_path, result.curve_path):
        assert path.is_file() and path.stat().st_size > 0, path
    assert result.figure_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = result.table_path.read_text()
    assert "| controller" in table and "RMS [mm]" in table and "PID (model feedforward)" in table
    assert result.curve.steps == [0, 150, 300]
    assert all(math.isfinite(v) for v in result.curve.episode_return)


def test_smoke_sac_writes_its_outputs_and_the_script_repeats_it_with_the_seed(tmp_path):
    pytest.importorskip("stable_baselines3", reason="the [rl] extra (stable-baselines3, torch) is not installed")
    first = learning.train(
        "sac", seed=3, out_dir=tmp_path / "a", progress=False, target_entropy=-4.0, band_pa=2e4, **SMOKE
    )
    _check_outputs(first)
    argv = ["--agent", "sac", "--seed", "3", "--out", str(tmp_path / "b"), "--no-progress"]
    argv += ["--steps", "300", "--learning-starts", "100", "--eval-every", "150", "--net", "16", "16"]
    argv += ["--batch-size", "32", "--target-entropy", "-4", "--reward", "running_rms", "--band-kpa", "20"]
    assert _script().main(argv) == 0
    assert _rows(tmp_path / "a") == _rows(tmp_path / "b")
    options = json.loads((tmp_path / "b" / "evaluation.json").read_text())["options"]
    assert options["target_entropy"] == -4.0 and options["reward"] == "running_rms" and options["band_pa"] == 2e4
    curves = [json.loads((tmp_path / d / "curve.json").read_text()) for d in ("a", "b")]
    assert curves[0]["rms_mm"] == curves[1]["rms_mm"] and curves[0]["return"] == curves[1]["return"]
    again = learning.evaluate_policy(first.policy_path, "sac", band_pa=2e4)
    assert np.array_equal(again.x_m, first.final.x_m) and np.array_equal(again.reward, first.final.reward)
    assert learning.Curve.from_dict(curves[0]) == first.curve  # the curve file holds the whole curve
    plot = _load_script(PLOT_SCRIPT, "plot_learning_curves")
    figure = tmp_path / "curves.png"
    assert plot.main([str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(figure)]) == 0
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot.main([str(tmp_path / "none"), "--out", str(figure)]) == 2  # no curve.json there


def test_smoke_residual_writes_its_outputs_and_another_seed_learns_otherwise(tmp_path):
    pytest.importorskip("stable_baselines3", reason="the [rl] extra (stable-baselines3, torch) is not installed")
    first = learning.train("residual", seed=3, out_dir=tmp_path / "a", progress=False, **SMOKE)
    _check_outputs(first)
    assert "SAC residual over PID" in first.table_path.read_text()
    # the actor's output layer starts at zero: before training the residual agent is the fair PID
    assert first.curve.rms_mm[0] == first.baseline.error_stats_mm()[0]
    assert first.curve.episode_return[0] == first.baseline.episode_return
    other = learning.train("residual", seed=4, out_dir=tmp_path / "c", progress=False, **SMOKE)
    assert other.final.episode_return != first.final.episode_return
    assert first.baseline.episode_return == other.baseline.episode_return  # the PID is the PID


def test_script_reports_a_bad_option_in_one_line(capsys):
    pytest.importorskip("stable_baselines3", reason="the [rl] extra (stable-baselines3, torch) is not installed")
    assert _script().main(["--steps", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("train_sac: Parameter `steps`") and "\n" not in err
