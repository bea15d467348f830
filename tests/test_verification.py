"""The procedure's verification (:func:`pm_mujoco.design.tuning.verify_corners`): the references in
turn, the first failure ending it, without rollouts (``corner_rollouts`` replaced by a table).

That the rollouts themselves do not depend on which other lanes share their batch is
tests/test_batch.py's (a lane of a batch equals the same run alone, to the bit)."""

from __future__ import annotations

import math

import pytest

from pm_mujoco.design import tuning
from pm_mujoco.design.tuning import CORNER_RMS_FLOOR_MM, CORNER_SPREAD_LIMIT, verify_corners

CORNERS = [f"corner {i}" for i in range(64)]


def _table(rms_mm, diverged=()):
    """A stand-in for ``corner_rollouts``: per reference name the 64 corners' RMS [mm], and which diverge;
    records the references of every call."""
    calls = []

    def fake(make, stop_at_divergence=False, references=(), **where):
        calls.append(([r.name for r in references], stop_at_divergence))
        rows = [
            (r.name, label, (r.name, label) in diverged, math.nan if (r.name, label) in diverged else rms_mm[r.name][i])
            for r in references
            for i, label in enumerate(CORNERS)
        ]
        if stop_at_divergence and any(row[2] for row in rows):
            return [row for row in rows if row[2]]
        return rows

    return fake, calls


def _spread(median_mm: float, worst_mm: float) -> list[float]:
    """64 RMS values with that median and that worst."""
    return [median_mm] * 63 + [worst_mm]


def _bound(median_mm: float) -> float:
    return CORNER_SPREAD_LIMIT * median_mm + CORNER_RMS_FLOOR_MM


@pytest.fixture
def table(monkeypatch):
    def install(rms_mm, diverged=()):
        fake, calls = _table(rms_mm, diverged)
        monkeypatch.setattr(tuning, "corner_rollouts", fake)
        return calls

    return install


def test_a_passing_verification_runs_the_sine_then_the_step_and_keeps_every_run(table):
    calls = table({"sine": _spread(0.1, _bound(0.1) - 1e-9), "step": _spread(0.02, 0.05)})
    passed, verdict, runs = verify_corners(lambda: None)
    assert passed
    assert calls == [(["sine"], True), (["step"], True)]
    assert [r[0] for r in runs] == ["sine"] * 64 + ["step"] * 64
    assert verdict == "sine median 0.1 worst 0.51 mm; step median 0.02 worst 0.05 mm"


def test_a_sine_that_fails_the_spread_rule_ends_the_verification_before_the_step(table):
    calls = table({"sine": _spread(0.1, _bound(0.1) + 1e-6), "step": _spread(0.02, 0.05)})
    passed, verdict, runs = verify_corners(lambda: None)
    assert not passed
    assert calls == [(["sine"], True)]
    assert verdict.endswith("(spread)") and "step" not in verdict
    assert len(runs) == 64


def test_a_step_that_fails_the_spread_rule_fails_after_a_passing_sine(table):
    calls = table({"sine": _spread(0.1, 0.2), "step": _spread(0.02, _bound(0.02) * 1.01)})
    passed, verdict, runs = verify_corners(lambda: None)
    assert not passed and calls == [(["sine"], True), (["step"], True)] and len(runs) == 128
    assert verdict.startswith("sine median 0.1 worst 0.2 mm; step") and verdict.endswith("(spread)")


def test_a_divergence_names_its_run_and_ends_the_verification(table):
    calls = table({"sine": _spread(0.1, 0.2), "step": _spread(0.02, 0.05)}, diverged={("sine", "corner 7")})
    passed, verdict, runs = verify_corners(lambda: None)
    assert not passed and calls == [(["sine"], True)]
    assert verdict == "diverged: sine on corner 7"
    assert [r[:3] for r in runs] == [("sine", "corner 7", True)]


def test_without_stop_at_divergence_both_references_run_in_one_batch_to_the_end(table):
    calls = table({"sine": _spread(0.1, 5.0), "step": _spread(0.02, 0.05)}, diverged={("step", "corner 3")})
    passed, verdict, runs = verify_corners(lambda: None, stop_at_divergence=False)
    assert not passed and calls == [(["sine", "step"], False)]
    assert len(runs) == 128 and verdict == "diverged: step on corner 3"


def test_step_first_ends_a_failing_step_before_the_sine(table):
    calls = table({"sine": _spread(0.1, 0.2), "step": _spread(0.02, _bound(0.02) * 1.01)})
    passed, verdict, runs = verify_corners(lambda: None, step_first=True)
    assert not passed and calls == [(["step"], True)] and len(runs) == 64
    assert verdict.startswith("step median 0.02 worst") and verdict.endswith("(spread)") and "sine" not in verdict


def test_step_first_passing_gives_the_runs_and_verdict_of_the_sine_first(table):
    """Whatever ran first, a passing verification lists the sine's runs before the step's."""
    rms = {"sine": _spread(0.1, _bound(0.1) - 1e-9), "step": _spread(0.02, 0.05)}
    calls = table(rms)
    expected = verify_corners(lambda: None)
    calls.clear()
    passed, verdict, runs = verify_corners(lambda: None, step_first=True)
    assert passed and calls == [(["step"], True), (["sine"], True)]
    assert (passed, verdict, runs) == expected
