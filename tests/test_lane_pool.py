"""The tuning's process pool (:mod:`pm_mujoco.design.lane_pool`) gives the one-process numbers to the bit.

Every part of a tuning computed with a pool of 2 processes (the lanes shared out) is compared
with the same part computed in one process (``workers=1``, today's path): the radii and the
Jacobians the next candidate starts from (two candidates in a row, the second borrowing the
first's Jacobians), the scenario cost, the verification rollouts (a candidate that diverges,
whose list holds only the first failures, and one that passes), and every radius and cost a
small search (``tune``, budget 4) computes before its first verification, in order. Shorter
rollouts than the tuning's 10 s keep it quick. The
CLI's ``--workers`` is checked (exit 2, one line naming the flag).
"""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

from controllers import PID
from pm_mujoco.cli import main
from pm_mujoco.core.params import muscle_set
from pm_mujoco.design.lane_pool import LanePool, check_workers, lane_shares
from pm_mujoco.design.tuning import _VERIFY, POOL_OPS, corner_radii, corner_rollouts, scenario_cost, tune
from pm_mujoco.jobs.tune import TUNING_SETUPS

C = muscle_set("C")
START = TUNING_SETUPS["pid-plain"].start  # a slow PID: its 15 mm step diverges on some corners
TUNED = {"kp": 5.01208e6, "ki": 3.92752e8, "kd": 5.73581e4}  # PID_GAINS: passes the verification


def _pid(gains):
    return lambda: PID(dt_s=0.01, model=C, feedforward="model", **gains)


@pytest.fixture(scope="module")
def pool():
    with LanePool(2, POOL_OPS) as p:
        yield p
    assert not multiprocessing.active_children()  # the helpers are gone once the pool is closed


def test_lane_shares_cover_every_lane_once():
    for n, parts in ((64, 2), (3, 2), (128, 3), (1, 2), (5, 8)):
        shares = lane_shares(n, parts)
        assert [i for a, b in shares for i in range(a, b)] == list(range(n)), (n, parts)
        sizes = [b - a for a, b in shares]
        assert max(sizes) - min(sizes) <= 1 and len(shares) == min(n, parts)


def test_radii_and_jacobians_are_bit_identical(pool):
    one, two = {}, {}
    for gains in (START, {k: 1.3 * v for k, v in START.items()}):
        serial = corner_radii(_pid(gains), chord=one, model=C)
        shared = corner_radii(_pid(gains), chord=two, model=C, pool=pool)
        assert serial == shared
        assert np.array_equal(one["jacobian"], two["jacobian"], equal_nan=True)
        assert len(serial) == 64 and 0.5 < max(serial) < 1.5  # real radii (start: about 1.0)


def test_cost_is_bit_identical(pool):
    for gains in (START, TUNED):
        serial = scenario_cost(_pid(gains), 3.0, model=C)
        shared = scenario_cost(_pid(gains), 3.0, model=C, pool=pool)
        assert serial == shared and 0.0 < serial < 1.0, (serial, shared)  # mm


def test_verification_rollouts_are_bit_identical(pool):
    # the slow start diverges: only the first failures are listed, in lane order
    serial = corner_rollouts(_pid(START), 2.0, True, _VERIFY, model=C)
    shared = corner_rollouts(_pid(START), 2.0, True, _VERIFY, model=C, pool=pool)
    assert serial == shared or repr(serial) == repr(shared)
    assert 1 <= len(serial) < 128 and all(div for _, _, div, _ in serial)
    # the tuned PID passes: all 128 runs, their RMS to the bit
    serial = corner_rollouts(_pid(TUNED), 2.0, True, _VERIFY, model=C)
    shared = corner_rollouts(_pid(TUNED), 2.0, True, _VERIFY, model=C, pool=pool)
    assert len(serial) == 128 and not any(div for _, _, div, _ in serial)
    assert [r[:3] for r in serial] == [r[:3] for r in shared]
    assert np.array_equal([r[3] for r in serial], [r[3] for r in shared])
    assert all(0.0 < r[3] < 1.0 for r in serial if r[0] == "sine")


def test_a_share_s_value_error_is_raised_and_the_pool_stays_usable(pool):
    # 1 s runs leave one sample for metrics over t >= 1 s: every share raises, as one process does
    for use in (None, pool):
        with pytest.raises(ValueError, match="Parameter `t_start_s`: at least 2 samples"):
            scenario_cost(_pid(TUNED), 1.0, model=C, pool=use)
    assert scenario_cost(_pid(TUNED), 1.5, model=C, pool=pool) == scenario_cost(_pid(TUNED), 1.5, model=C)


class _Verify(Exception):
    """Raised by the recording memo at the search's first verification (tested above, and slow)."""


def _search_until_verification(workers: int) -> list:
    """Every (kind, candidate, payload) a 4-evaluation PID search computes before its first verification."""
    seen = []

    def memo(what, key, compute):
        if what == "verify":
            raise _Verify
        payload = compute()
        seen.append((what, key, payload))
        return payload

    factory = lambda g: PID(dt_s=0.01, model=C, feedforward="model", **g)  # noqa: E731
    with pytest.raises(_Verify):
        tune(factory, START, fixed={}, max_evaluations=4, model=C, memo=memo, workers=workers)
    return seen


def test_a_search_is_bit_identical_with_two_workers():
    before = set(multiprocessing.active_children())
    one, two = _search_until_verification(1), _search_until_verification(2)
    assert set(multiprocessing.active_children()) == before  # the search's pool ended with it
    assert [(w, k) for w, k, _ in one] == [(w, k) for w, k, _ in two]
    assert [w for w, _, _ in one].count("radius") == 4 and "cost" in [w for w, _, _ in one]
    for (_, _, a), (_, _, b) in zip(one, two, strict=True):
        assert a.keys() == b.keys()
        for name in a:
            assert np.array_equal(a[name], b[name], equal_nan=True), name


def test_workers_is_validated():
    assert check_workers(None) >= 1 and check_workers(2) == 2
    for bad in (0, 65, 1.5, True, "2"):
        with pytest.raises(ValueError, match=r"Parameter `workers`: must be an integer in \[1, 64\]"):
            check_workers(bad)


@pytest.mark.parametrize("value", ["0", "-1", "65", "two"])
def test_cli_workers_exits_2_naming_the_flag(value, tmp_path, capsys):
    try:
        code = main(["tune", "--controller", "pid", "--workers", value, "--out", str(tmp_path / "t")])
    except SystemExit as exc:  # argparse's own refusal of a non-integer
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--workers" in err, err
    assert not (tmp_path / "t" / "manifest.json").exists()
