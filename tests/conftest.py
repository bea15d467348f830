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


# -- scheduling on xdist workers ---------------------------------------------------------------------
#: Measured CPU seconds per work unit on 2 busy cores (module, or an ``xdist_group``'s name), for the order
#: in which the units are handed to the workers: longest first, so that no long unit starts last
#: while the other worker idles (``--dist loadgroup --no-loadscope-reorder`` in pyproject's addopts
#: hands one unit at a time, in this order). A unit not listed runs after these, in file order.
#: The numbers only order; update them when a module's cost moves a lot (``--durations``).
UNIT_SECONDS = {
    "tune_acceptance_seed_1": 110,
    "tune_acceptance_seed_2": 110,
    "tune_acceptance_seed_3": 110,
    "tests/test_gain_design.py": 120,
    "tests/test_tune.py": 105,
    "tests/test_rig_design.py": 105,
    "tests/test_reproduce.py": 100,
    "tests/test_rig_acceptance.py": 115,
    "tests/test_checkpoint.py": 75,
    "tests/test_soak.py": 61,
    "tests/test_excite_rig.py": 48,
    "tests/test_acceptance.py": 43,
    "tests/test_realistic_loop.py": 36,
    "tests/test_readme_claims.py": 33,
    "tests/test_learning.py": 33,
    "tests/test_plugin.py": 30,
    "tests/test_identify.py": 25,
    "tests/test_regression_fixture.py": 16,
    "tests/test_sweep.py": 16,
    "tests/test_distributed.py": 15,
    "tests/test_docs.py": 14,
}


def _unit(item) -> str:
    """The work unit of a test: its ``xdist_group`` name, else its module."""
    marks = item.iter_markers("xdist_group")
    names = sorted({str(m.args[0] if m.args else m.kwargs.get("name", "default")) for m in marks})
    return "_".join(names) if names else item.nodeid.split("::", 1)[0]


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Every test of a module is one work unit (its module fixtures are set up once, on one worker),
    unless it names its own ``xdist_group``; the units are ordered by :data:`UNIT_SECONDS`, longest
    first, each unit's tests in their collected order."""
    for item in items:
        if not any(True for _ in item.iter_markers("xdist_group")):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))
    first = {}
    for i, item in enumerate(items):
        first.setdefault(_unit(item), i)
    items.sort(key=lambda item: (-UNIT_SECONDS.get(_unit(item), 0), first[_unit(item)]))
