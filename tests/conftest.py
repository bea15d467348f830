"""Fixtures shared by several test modules."""

from __future__ import annotations

import pytest

from pm_mujoco.jobs.reproduce.running import run_scenarios

#: The groups of reproduce whose rows the pages' generated tables and the regression fixture use.
PAPER_GROUPS = ("seed", "rig", "100hz-finding")


@pytest.fixture(scope="session")
def scenario_runs():
    """``run_scenarios(10.0)``: the scenarios of ``pm-mujoco reproduce``'s paper and rig groups
    (:data:`PAPER_GROUPS`; not the realistic-physics and friction groups, which no page's table
    is generated from) at their full length, run once.

    ``(rows, trajectories, timing)``; about 10 s on 2 cores. Used by tests/test_readme_claims.py (the
    rows: headline table, ratios, radii). tests/test_regression_fixture.py runs its own: it needs
    the ``100hz`` gains of the stored run, not the shipped ones.
    Read-only: a test must not change the rows or trajectories.
    """
    return run_scenarios(10.0, groups=PAPER_GROUPS)
