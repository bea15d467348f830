"""The controller comparison (pm_mujoco.jobs.compare), the policy adapter and ``pm-mujoco compare``."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controllers import CONTROLLER_KINDS, make_controller
from pm_mujoco.cli import main
from pm_mujoco.envs import suite
from pm_mujoco.envs.policy import ControllerPolicy
from pm_mujoco.jobs.compare import (
    VERIFY_TOLERANCE_M,
    format_table,
    plot_episodes,
    run_comparison,
    run_episode,
    summary_rows,
    write_csv,
    write_markdown,
)

ROOT = Path(__file__).resolve().parents[1]
DURATION = 2.0
STEPS = round(DURATION / 0.01)


@pytest.fixture(scope="module")
def episodes():
    return run_comparison(
        CONTROLLER_KINDS, ("step", "random_steps"), ("C", "C2"), duration_s=DURATION, seed=1, verify=True
    )


def test_every_combination_runs_once(episodes):
    combos = [(ep.controller, ep.task, ep.plant) for ep in episodes]
    assert len(combos) == len(set(combos)) == len(CONTROLLER_KINDS) * 2 * 2


def test_environment_rollout_equals_direct_rollout(episodes):
    worst = max(ep.direct_max_dx_m for ep in episodes)
    assert worst <= VERIFY_TOLERANCE_M


def test_returns_and_errors_are_in_range(episodes):
    for ep in episodes:
        assert 0 < ep.n_steps <= STEPS
        assert 0.0 <= ep.episode_return <= ep.n_steps
        assert np.all((ep.reward >= 0.0) & (ep.reward <= 1.0))
        assert ep.t_s.size == ep.x_m.size == ep.xr_m.size == ep.pressure_pa.size == ep.n_steps + 1
        assert np.all((ep.pressure_pa >= 0.0) & (ep.pressure_pa <= 6.0e5))
        if not ep.terminated:
            assert ep.n_steps == STEPS and ep.status == "ok"
            rms, mx = ep.error_stats_mm()
            assert math.isfinite(rms) and 0.0 <= rms <= mx * (1 + 1e-12)


def test_feedback_beats_the_constant_pressure_on_the_step(episodes):
    by = {(ep.controller, ep.task, ep.plant): ep for ep in episodes}
    for plant in ("C", "C2"):
        constant = by["constant", "step", plant]
        assert by["ndobc", "step", plant].episode_return > constant.episode_return
        assert by["pid", "step", plant].episode_return > constant.episode_return


def test_random_steps_targets_are_shared_by_all_controllers(episodes):
    refs = {ep.reference for ep in episodes if ep.task == "random_steps"}
    assert len(refs) == 1


def test_reports(episodes, tmp_path):
    table = format_table(episodes)
    lines = table.splitlines()
    assert len(lines) == 2 + len(episodes)
    for word in ("return", "RMS [mm]", "max [mm]", "NDOBC", "PID", "env-direct"):
        assert word in table
    rows = list(csv.DictReader(write_csv(episodes, tmp_path / "c.csv").open()))
    assert len(rows) == len(episodes)
    assert float(rows[0]["return"]) == pytest.approx(summary_rows(episodes)[0]["return"])
    md = write_markdown(episodes, tmp_path / "c.md", title="t").read_text()
    assert md.startswith("# t") and table in md
    png = plot_episodes(episodes, tmp_path / "c.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_comparison_checks_its_arguments():
    with pytest.raises(ValueError, match="Parameter `tasks`"):
        run_comparison(tasks=("swingup",))
    with pytest.raises(ValueError, match="Parameter `plants`"):
        run_comparison(plants=("C3",))
    with pytest.raises(ValueError, match="Parameter `controllers`"):
        run_comparison(controllers=())
    with pytest.raises(ValueError, match="Parameter `duration_s`"):
        run_comparison(duration_s=-1.0)


def test_end_stop_is_reported_as_failure():
    class FullPressure(ControllerPolicy):
        def __call__(self, time_step):
            super().__call__(time_step)
            return np.array([6.0e5])

    env = suite.load("step", {"time_limit": 5.0})
    rec = run_episode(env, FullPressure(make_controller("constant")))
    assert rec["terminated"] and rec["status"].startswith("end stop at t=")
    assert rec["reward"].size < 500


# -- the policy adapter ------------------------------------------------------------------------------
def test_policy_resets_the_controller_at_each_first_step():
    env = suite.load("sine", {"time_limit": 0.5})
    policy = ControllerPolicy.for_environment(make_controller("ndobc"), env)
    a = run_episode(env, policy)
    b = run_episode(env, policy)
    np.testing.assert_array_equal(a["x_m"], b["x_m"])
    np.testing.assert_array_equal(a["pressure_pa"], b["pressure_pa"])


def test_policy_notifies_the_clamped_pressure():
    env = suite.load("step", {"time_limit": 0.1})
    controller = make_controller("pid", pressure_limits_pa=(0.0, 1.0e6))
    policy = ControllerPolicy(controller, pressure_range_pa=(0.0, 6.0e5))
    ts = env.reset()
    action = policy(ts)  # 15 mm error at once: PID asks for more than the plant can give?
    assert action[0] == min(policy.last_command_pa, 6.0e5) == controller.last_applied_pa


def test_policy_with_normalized_action():
    env = suite.load("step", {"time_limit": 0.1, "normalized_action": True})
    policy = ControllerPolicy.for_environment(make_controller("constant"), env)
    assert policy.normalized_action
    action = policy(env.reset())
    assert -1.0 <= action[0] <= 1.0
    p = env.task.applied_pressure(action, env.physics)
    assert p == policy.last_applied_pa == pytest.approx(make_controller("constant").compute(0, 0, 0, 0, 0, 0))


def test_policy_rejects_misuse():
    env = suite.load("step", {"time_limit": 0.1})
    with pytest.raises(ValueError, match="control step"):
        ControllerPolicy.for_environment(make_controller("pid", control_rate_hz=200.0), env)
    with pytest.raises(ValueError, match="Parameter `controller`"):
        ControllerPolicy(object())
    with pytest.raises(ValueError, match="Parameter `pressure_range_pa`"):
        ControllerPolicy(make_controller("pid"), pressure_range_pa=(1.0, 0.0))
    policy = ControllerPolicy.for_environment(make_controller("pid"), env)
    ts = env.reset()
    mid = env.step([2.0e5])
    with pytest.raises(ValueError, match="FIRST"):
        policy(mid)
    flat = suite.load("step", {"time_limit": 0.1}, environment_kwargs={"flat_observation": True})
    with pytest.raises(ValueError, match="flat_observation"):
        policy(flat.reset())
    assert ts.first()


# -- command line --------------------------------------------------------------------------------------
def test_cli_compare_writes_table_and_files(tmp_path, capsys):
    code = main(
        ["compare", "--duration", "1", "--tasks", "step", "chirp", "--plants", "C1",
         "--controllers", "ndobc", "constant", "--out", str(tmp_path), "--verify", "--quiet"]
    )  # fmt: skip
    assert code == 0
    out = capsys.readouterr().out
    assert "NDOBC" in out and "chirp" in out and "max |dx| = 0" in out
    for name in ("compare.png", "compare.csv", "compare.md"):
        assert (tmp_path / name).stat().st_size > 0


def test_cli_compare_rejects_bad_arguments(tmp_path, capsys):
    assert main(["compare", "--duration", "-1", "--out", str(tmp_path)]) == 2
    assert "--duration" in capsys.readouterr().err
    assert main(["compare", "--tasks", "swingup", "--out", str(tmp_path)]) == 2
    assert "Parameter `tasks`" in capsys.readouterr().err
    assert main(["compare", "--plants", "C3", "--out", str(tmp_path)]) == 2
    with pytest.raises(SystemExit) as exc:
        main(["compare", "--controllers", "lqr"])
    assert exc.value.code == 2


def test_script_twin_runs():
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "compare_controllers.py"), "--help"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0
    assert "--duration" in result.stdout and "--out" in result.stdout


def test_the_table_shows_display_names_not_kinds():
    from controllers.names import CONTROLLER_KINDS, DISPLAY_NAMES
    from pm_mujoco.jobs.compare import Episode, format_table

    t = np.arange(3) * 0.01
    episodes = [
        Episode(kind, "step", "C", t, t * 0, t * 0, t * 0, t * 0, np.zeros(2), False, "ok") for kind in CONTROLLER_KINDS
    ]
    rows = format_table(episodes).splitlines()[2:]
    shown = [row.split("|")[1].strip() for row in rows]
    assert shown == [DISPLAY_NAMES[kind] for kind in CONTROLLER_KINDS]
    assert not {"pid-plain", "constant", "ndobc-no-observer"} & set(shown)
