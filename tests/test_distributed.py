"""The Dask backend of the sweep, on a real local cluster started (and closed) here.

Skipped only where the optional extra is not installed (``pip install 'pm-mujoco[distributed]'``;
the ``test`` extra, which CI installs, includes it).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip(
    "distributed",
    reason="the optional extra pm-mujoco[distributed] (dask[distributed]) is not installed",
)

from pm_mujoco.distributed import DaskExecutor, dask_available
from pm_mujoco.sweep import SweepConfig, build_tasks, run_sweep, run_task, task_size

CONFIG = SweepConfig(
    controllers=("ndobc", "pid"),
    references=("step", "sine"),
    n_monte_carlo=4,
    coulomb_grid_n=(0.0, 5.0),
    viscous_grid_ns_per_m=(5.0,),
    duration_s=0.5,
    t_start_s=0.2,
    chunk_size=24,
)


@pytest.fixture(scope="module")
def executor():
    ex = DaskExecutor.local(n_workers=2, threads_per_worker=1)
    try:
        yield ex
    finally:
        ex.close()


def test_cluster_is_real(executor):
    assert dask_available()
    workers = executor.client.scheduler_info()["workers"]
    assert len(workers) == 2
    pids = executor.client.run(lambda: __import__("os").getpid())
    assert len(set(pids.values())) == 2  # two worker processes


def test_dask_sweep_equals_local(executor):
    local = run_sweep(CONFIG)
    remote = run_sweep(CONFIG, executor=executor)
    for name in ("rms_mm", "max_abs_mm", "diverged", "divergence_time_s"):
        np.testing.assert_array_equal(getattr(remote, name), getattr(local, name), err_msg=name)
    assert remote.summary() == local.summary()
    assert remote.controller_names == local.controller_names
    for key, w in local.worst.items():
        assert remote.worst[key]["index"] == w["index"]
        np.testing.assert_array_equal(remote.worst[key]["x_m"], w["x_m"])


def test_progress_counts_every_task(executor):
    tasks = build_tasks(CONFIG)[:3]
    done = []
    results = executor.map(run_task, tasks, done.append)
    assert sorted(done) == sorted(task_size(t) for t in tasks)
    assert [r["case_indices"] for r in results] == [t["case_indices"] for t in tasks]


def test_task_errors_reach_the_caller(executor):
    def boom(task, progress=None):
        raise RuntimeError(f"task {task['i']} failed")

    with pytest.raises(RuntimeError, match="task 0 failed"):
        executor.map(boom, [{"i": 0}])


def test_bad_client_argument():
    with pytest.raises(ValueError, match="client_or_address"):
        DaskExecutor(42)
