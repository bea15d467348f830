"""The Dask backend of the sweep, on a real local cluster started (and closed) here.

The ``test`` extra installs dask[distributed], so these tests always run (a missing install
fails them instead of skipping them).
"""

from __future__ import annotations

import numpy as np
import pytest

from pm_mujoco.jobs.distributed import dask_available, dask_client
from pm_mujoco.jobs.sweep import SweepConfig, run_sweep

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
def client():
    with dask_client(n_workers=2, threads_per_worker=1) as client:
        yield client


def test_cluster_is_real(client):
    assert dask_available()
    workers = client.scheduler_info()["workers"]
    assert len(workers) == 2
    pids = client.run(lambda: __import__("os").getpid())
    assert len(set(pids.values())) == 2  # two worker processes


def test_dask_sweep_equals_local(client, capsys):
    local = run_sweep(CONFIG)
    remote = run_sweep(CONFIG, executor=client.get_executor(), progress=True)
    for name in ("rms_mm", "max_abs_mm", "diverged", "divergence_time_s"):
        np.testing.assert_array_equal(getattr(remote, name), getattr(local, name), err_msg=name)
    assert remote.summary() == local.summary()
    assert remote.controller_names == local.controller_names
    for key, w in local.worst.items():
        assert remote.worst[key]["index"] == w["index"]
        np.testing.assert_array_equal(remote.worst[key]["x_m"], w["x_m"])
    err = capsys.readouterr().err  # the tqdm bar counts every task's steps
    assert "sweep: 100%" in err


def test_task_errors_reach_the_caller(client, monkeypatch):
    def boom(task, progress=None):  # shipped to a worker (cloudpickle), raises there
        raise RuntimeError(f"task at case {task['case_indices'][0]} failed")

    monkeypatch.setattr("pm_mujoco.jobs.sweep.run_task", boom)
    # every task fails; the first to finish on the cluster (any of them) reaches the caller
    with pytest.raises(RuntimeError, match=r"task at case \d+ failed"):
        run_sweep(SweepConfig(controllers=("pid",), references=("step",)), executor=client.get_executor())


def test_bad_address():
    with pytest.raises(ValueError, match="`address`"):
        dask_client(42)
