"""Every reproduce scenario still gives the trajectory stored before the restructuring.

``tests/fixtures/reproduce_trajectories.npz`` holds the 26 scenarios of ``pm-mujoco
reproduce`` (10 s each) as they were computed on commit f6a0461, before the control laws and
the closed loop were each written once (``tests/fixtures/make_reproduce_trajectories.py``).
The restructuring keeps the floating-point operation order, so positions must agree to
1e-12 m (and do so bit for bit where the order is kept); a change of behaviour shows here.

One change of behaviour is intended: the safety stop now checks the end stops at every
physics step of a hold, not only at the control samples, so a run that diverges may stop
earlier than it did. Such a run must agree with the stored one up to its (earlier) end and
must still diverge; every run that did not diverge must be unchanged.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

FIXTURE = Path(__file__).parent / "fixtures" / "reproduce_trajectories.npz"
X_TOLERANCE_M = 1e-12


@pytest.fixture(scope="module")
def stored():
    with np.load(FIXTURE) as data:
        return {key: data[key] for key in data.files}


#: The ``100hz`` NDOBC preset and the PID gains as they were when the fixture was stored (since
#: re-tuned under the in-hold safety stop, then designed: ``pm-mujoco tune``); the fixture checks
#: the engine, so it runs these gains.
STORED_100HZ = {"Kp": 775.410, "K": 110.454, "c1": 10.0, "c2": 75.5571}
STORED_PID_GAINS = {"kp": 5.01208e6, "ki": 3.92752e8, "kd": 5.73581e4}


@pytest.fixture(scope="module")
def now():
    """The 26 trajectories of ``run_scenarios(10.0)`` with the presets of the stored run."""
    from controllers import presets
    from pm_mujoco.jobs.reproduce.running import run_scenarios

    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(presets.NDOBC_PRESETS, "100hz", STORED_100HZ)
        mp.setattr(presets, "PID_GAINS", STORED_PID_GAINS)
        _, trajectories, _ = run_scenarios(10.0, groups=("seed", "100hz-finding"))
    # the stored PID is today's pid-plain (pid has the model feedforward now); the stored run had
    # neither the fair PID nor the rig, realistic-physics or friction scenarios (ids with a sixth part)
    return {
        STORED_ID.get(sid, sid): traj
        for sid, traj in trajectories.items()
        if sid.split("/")[0] != "pid" and "/rig/" not in sid and len(sid.split("/")) == 5
    }


#: Today's scenario ids under which the stored runs are found.
STORED_ID = {f"pid-plain/-/{p}/{r}/100Hz": f"pid/-/{p}/{r}/100Hz" for p in ("C", "C1", "C2") for r in ("step", "sine")}


def test_only_runs_that_diverged_before_end_early(stored, now):
    for sid, traj in now.items():
        was_diverged = stored[f"{sid}|x_m"].size < 1001
        assert traj.diverged == was_diverged, sid


def test_fixture_covers_all_26_scenarios(stored, now):
    ids = {key.split("|")[0] for key in stored}
    assert len(ids) == 26
    assert ids == set(now)


@pytest.mark.parametrize(
    "channel", ["x_m", "xd_m_per_s", "pressure_pa", "disturbance_estimate_n", "disturbance_true_n"]
)
def test_trajectories_match_the_stored_ones(stored, now, channel):
    worst = 0.0
    for sid, traj in now.items():
        old = stored[f"{sid}|{channel}"]
        new = getattr(traj, channel)
        if traj.diverged:  # the in-hold safety stop may see the failure earlier
            assert 0 < new.size <= old.size and len(stored[f"{sid}|x_m"]) < 1001, sid
            old = old[: new.size]
        assert new.shape == old.shape, f"{sid}: {new.shape} samples, stored {old.shape}"
        assert np.array_equal(np.isnan(new), np.isnan(old)), sid
        ok = ~np.isnan(old)
        worst = max(worst, float(np.max(np.abs(new[ok] - old[ok]), initial=0.0)))
    # positions to 1e-12 m; the other channels to the same relative precision
    scale = {
        "x_m": 1.0,
        "xd_m_per_s": 10.0,
        "pressure_pa": 6e5,
        "disturbance_estimate_n": 1e3,
        "disturbance_true_n": 1e3,
    }
    assert worst <= X_TOLERANCE_M * scale[channel], f"{channel}: max deviation {worst:.3g}"
