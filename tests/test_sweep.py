"""The robustness sweep: its plants, its statistics and its worst case, on small configurations."""

from __future__ import annotations

import json
import math
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from controllers import make_controller
from pm_mujoco.cli import main
from pm_mujoco.core.params import COEFFICIENT_NAMES, PlantConfig
from pm_mujoco.core.references import Sine
from pm_mujoco.jobs.sweep import (
    SweepConfig,
    _worst_index,
    build_cases,
    build_tasks,
    plot_distributions,
    plot_worst_trajectories,
    run_sweep,
    run_task,
)
from pm_mujoco.sim.rollout import run_closed_loop

SMALL = {
    "references": ("sine",),
    "n_monte_carlo": 3,
    "coulomb_grid_n": (0.0, 5.0),
    "viscous_grid_ns_per_m": (5.0,),
    "duration_s": 1.2,
    "t_start_s": 0.5,
}


def test_cases_cover_the_corners_the_sample_and_the_grid():
    cases = build_cases(SweepConfig(**SMALL))
    families = [c.family for c in cases]
    assert families.count("corner") == 64
    assert families.count("monte-carlo") == 3
    assert families.count("friction") == 2
    corners = [c for c in cases if c.family == "corner"]
    assert len({c.label for c in corners}) == 64
    base = PlantConfig().muscle.coefficients()
    seen = set()
    for c in corners:
        ratios = tuple(round(c.plant.muscle.coefficients()[n] / base[n], 12) for n in COEFFICIENT_NAMES)
        assert set(ratios) <= {0.9, 1.1}
        seen.add(ratios)
    assert len(seen) == 64  # every sign pattern once
    for c in cases:
        if c.family == "monte-carlo":
            for n in COEFFICIENT_NAMES:
                assert 0.9 <= c.plant.muscle.coefficients()[n] / base[n] <= 1.1
        if c.family == "friction":
            assert c.plant.muscle == PlantConfig().muscle


def test_monte_carlo_is_seeded():
    def mc(seed):
        cfg = SweepConfig(**{**SMALL, "seed": seed})
        return [c.plant for c in build_cases(cfg) if c.family == "monte-carlo"]

    assert mc(1) == mc(1)
    assert mc(1) != mc(2)


def test_statistics_helpers():
    rms = np.array([1.0, 3.0, 2.0, 3.0])
    assert _worst_index(rms, np.full(4, np.nan)) == 1
    failed = np.array([1.0, math.inf, 2.0, math.inf])
    assert _worst_index(failed, np.array([np.nan, 0.5, np.nan, 0.2])) == 3  # earliest failure


def test_small_sweep_worst_case(tmp_path):
    cfg = SweepConfig(controllers=("ndobc", "pid"), **SMALL)
    result = run_sweep(cfg)
    ncase = len(result.cases)
    assert result.rms_mm.shape == (2, 1, ncase) == result.max_abs_mm.shape
    rows = result.summary()
    assert [r["controller"] for r in rows] == ["ndobc", "pid"]
    corners = result.family_indices("corner")
    for ci, row in enumerate(rows):
        rms, mx = result.rms_mm[ci, 0], result.max_abs_mm[ci, 0]
        assert row["n_runs"] == ncase == 69
        assert row["n_failed"] == 0
        assert row["rms_worst_mm"] == rms.max()
        assert row["max_worst_mm"] == mx.max()
        assert row["rms_median_mm"] == np.sort(rms)[math.ceil(0.5 * ncase) - 1]
        assert row["rms_p95_mm"] == np.sort(rms)[math.ceil(0.95 * ncase) - 1]
        assert row["max_p95_mm"] == np.sort(mx)[math.ceil(0.95 * ncase) - 1]
        worst_corner = corners[np.argmax(rms[corners])]
        assert row["worst_corner"] == result.cases[worst_corner].label
        # The worst corner, re-run with the scalar loop, gives the same numbers.
        controller = make_controller(cfg.controller_kinds[ci])
        traj = run_closed_loop(controller, Sine(), result.cases[worst_corner].plant, duration_s=cfg.duration_s)
        metrics = traj.metrics(t_start_s=cfg.t_start_s)
        assert metrics.rms_mm == row["worst_corner_rms_mm"]
        assert metrics.max_abs_mm == row["worst_corner_max_mm"]
        # The recorded worst trajectory is the worst run's.
        w = result.worst[(ci, 0)]
        assert result.cases[w["index"]].label == row["worst_case"]
        assert rms[w["index"]] == rms.max()
    assert "worst corner" in result.format_table()
    doc = json.loads(result.to_json(tmp_path / "s.json").read_text())
    assert len(doc["runs"]) == 2 * ncase
    assert result.to_csv(tmp_path / "runs.csv").read_text().count("\n") == 2 * ncase + 1
    assert plot_distributions(result, tmp_path / "d.png").stat().st_size > 0
    assert plot_worst_trajectories(result, tmp_path / "w.png").stat().st_size > 0


def test_failed_runs_count_as_infinite():
    # The seed's gains diverge under a 100 Hz hold on most plants.
    cfg = SweepConfig(
        controllers=("ndobc",),
        preset="paper",
        **{**SMALL, "duration_s": 0.8, "n_monte_carlo": 0, "coulomb_grid_n": (2.0,)},
    )
    result = run_sweep(cfg)
    row = result.summary()[0]
    assert row["n_failed"] == int(result.diverged.sum()) > 0
    assert math.isinf(row["rms_worst_mm"])
    assert np.isinf(result.rms_mm[result.diverged]).all()
    w = result.worst[(0, 0)]
    t_fail = result.divergence_time_s[0, 0]
    assert t_fail[w["index"]] == np.nanmin(t_fail)  # the earliest failure is the worst
    assert "FAIL" in result.format_table()


def test_chunking_does_not_change_the_numbers():
    cfg = SweepConfig(controllers=("ndobc",), **{**SMALL, "duration_s": 0.7})
    a = run_sweep(cfg)
    b = run_sweep(SweepConfig(controllers=("ndobc",), chunk_size=7, **{**SMALL, "duration_s": 0.7}))
    np.testing.assert_array_equal(a.rms_mm, b.rms_mm)
    np.testing.assert_array_equal(a.max_abs_mm, b.max_abs_mm)
    assert a.summary() == b.summary()


def test_any_executor_gives_the_same_numbers_in_any_completion_order(monkeypatch):
    cfg = SweepConfig(controllers=("ndobc", "pid"), chunk_size=30, **{**SMALL, "duration_s": 0.7})
    expected = run_sweep(cfg)
    keys = [(t["controller_index"], t["reference_index"], t["case_indices"][0]) for t in build_tasks(cfg)]
    n = len(keys)
    released = [threading.Event() for _ in range(n + 1)]
    released[n].set()
    finished = []

    def last_first(task, progress=None):  # task i returns only after task i + 1
        i = keys.index((task["controller_index"], task["reference_index"], task["case_indices"][0]))
        out = run_task(task)
        assert released[i + 1].wait(120)
        finished.append(i)
        released[i].set()
        return out

    monkeypatch.setattr("pm_mujoco.jobs.sweep.run_task", last_first)
    with ThreadPoolExecutor(max_workers=n) as pool:
        result = run_sweep(cfg, executor=pool)
    assert n == 6 and finished == list(range(n))[::-1]
    for name in ("rms_mm", "max_abs_mm", "diverged", "divergence_time_s"):
        np.testing.assert_array_equal(getattr(result, name), getattr(expected, name), err_msg=name)
    assert result.summary() == expected.summary()
    for key, w in expected.worst.items():
        assert result.worst[key]["index"] == w["index"]
        np.testing.assert_array_equal(result.worst[key]["x_m"], w["x_m"])


def test_task_errors_reach_the_caller(monkeypatch):
    def boom(task, progress=None):
        raise RuntimeError("task failed")

    monkeypatch.setattr("pm_mujoco.jobs.sweep.run_task", boom)
    cfg = SweepConfig(controllers=("pid",), **SMALL)
    with pytest.raises(RuntimeError, match="task failed"):
        run_sweep(cfg)
    with ThreadPoolExecutor(max_workers=2) as pool, pytest.raises(RuntimeError, match="task failed"):
        run_sweep(cfg, executor=pool)


def test_progress_bar_on_stderr_only_when_asked(capsys):
    cfg = SweepConfig(controllers=("constant",), **{**SMALL, "duration_s": 0.6, "t_start_s": 0.2})
    run_sweep(cfg)
    assert capsys.readouterr() == ("", "")
    run_sweep(cfg, progress=True)
    out, err = capsys.readouterr()
    assert out == "" and "sweep: 100%" in err


def test_config_validation():
    with pytest.raises(ValueError, match="`controllers`"):
        SweepConfig(controllers=("nope",))
    with pytest.raises(ValueError, match="`name`"):
        SweepConfig(references=("nope",))
    with pytest.raises(ValueError, match="`n_monte_carlo`"):
        SweepConfig(n_monte_carlo=-1)
    with pytest.raises(ValueError, match="`spread`"):
        SweepConfig(spread=1.5)


def test_cli(tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(
        [
            "sweep",
            "--controllers",
            "constant",
            "--references",
            "step",
            "--monte-carlo",
            "1",
            "--coulomb",
            "2",
            "--viscous",
            "5",
            "--duration",
            "0.6",
            "--t-start",
            "0.2",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "66 plants" in text and "worst corner" in text
    for name in ("summary.json", "runs.csv", "distributions.png", "worst_trajectories.png"):
        assert (out / name).is_file()
    assert main(["sweep", "--controllers", "nope", "--out", str(out)]) == 2
