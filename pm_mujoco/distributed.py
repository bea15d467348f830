"""Run the robustness sweep on a Dask cluster (optional extra ``pm-mujoco[distributed]``).

Why Dask (and not Ray): the sweep is a bag of independent, CPU-bound tasks with small
inputs and outputs (a controller, a reference and some plant configurations in; a few
arrays out), so it needs only ``map`` and ``gather``. ``dask.distributed`` is pure Python,
installs from PyPI or conda-forge wherever numpy does, starts a local cluster in a second
or two (the tests start one), and connects to clusters that already exist: a scheduler
address, SSH, Kubernetes, or SLURM/PBS through ``dask-jobqueue``. Ray would bring an
~80 MB wheel with its own object store and daemons, and wheels that lag new Python versions,
for features (actors, a shared object store) that this workload does not use.

The sweep code does not change: :func:`pm_mujoco.sweep.run_sweep` takes an executor, and
:class:`DaskExecutor` is one. Each task runs the batched loop on a worker exactly as it runs
locally, and a lane of the batched loop does not depend on its batch-mates, so the numbers
equal the local run's to the bit (``tests/test_distributed.py``). Workers must have
``pm-mujoco`` installed (the same version as the client).

Example::

    from pm_mujoco.distributed import DaskExecutor
    from pm_mujoco.sweep import run_sweep

    with DaskExecutor("tcp://scheduler:8786") as ex:   # or DaskExecutor.local(n_workers=4)
        result = run_sweep(executor=ex, progress=True)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

__all__ = ["DaskExecutor", "dask_available"]

_MISSING = "the Dask backend needs the optional extra: pip install 'pm-mujoco[distributed]' (dask[distributed])"


def dask_available() -> bool:
    """True if ``dask.distributed`` can be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _distributed():
    try:
        import distributed
    except ImportError as exc:
        raise ImportError(_MISSING) from exc
    return distributed


class DaskExecutor:
    """Runs sweep tasks on a Dask cluster.

    Parameters
    ----------
    client_or_address : distributed.Client or str
        An existing client, or a scheduler address such as ``"tcp://host:8786"`` (a client
        is then created, and closed by :meth:`close`).
    nthread : int, optional
        Threads of each task's batched loop on the workers (overrides the sweep's
        ``nthread``; default: the sweep's, else ``min(2, os.cpu_count())`` on the worker).

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, client_or_address, *, nthread: int | None = None) -> None:
        distributed = _distributed()
        if isinstance(client_or_address, distributed.Client):
            self.client = client_or_address
            self._own_client = False
        elif isinstance(client_or_address, str):
            self.client = distributed.Client(client_or_address)
            self._own_client = True
        else:
            raise ValueError(
                "Parameter `client_or_address`: must be a distributed.Client or a scheduler address, "
                f"got {client_or_address!r}"
            )
        self._cluster = None
        self.nthread = nthread

    @classmethod
    def local(cls, n_workers: int = 2, threads_per_worker: int = 1, **kwargs) -> DaskExecutor:
        """Start a ``distributed.LocalCluster`` of ``n_workers`` processes and connect to it.

        ``kwargs`` go to ``LocalCluster``. :meth:`close` shuts the cluster down.
        """
        distributed = _distributed()
        kwargs.setdefault("processes", True)
        kwargs.setdefault("dashboard_address", None)
        cluster = distributed.LocalCluster(n_workers=n_workers, threads_per_worker=threads_per_worker, **kwargs)
        try:
            client = distributed.Client(cluster)
        except BaseException:
            cluster.close()
            raise
        self = cls(client, nthread=threads_per_worker)
        self._own_client = True
        self._cluster = cluster
        return self

    def map(self, fn: Callable, tasks: Sequence[dict], progress: Callable[[int], object] | None = None) -> list:
        """Run ``fn(task)`` for every task on the cluster; results in task order.

        ``progress``, if given, is called on the client with each finished task's size
        (:func:`pm_mujoco.sweep.task_size`).
        """
        from .sweep import task_size

        distributed = _distributed()
        tasks = [dict(t) for t in tasks]
        if self.nthread is not None:
            for t in tasks:
                t["nthread"] = self.nthread
        futures = self.client.map(fn, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list = [None] * len(futures)
        try:
            for future in distributed.as_completed(futures):
                i = index[future.key]
                results[i] = future.result()  # re-raises a task's exception here
                if progress is not None:
                    progress(task_size(tasks[i]))
        except BaseException:
            self.client.cancel(futures)
            raise
        return results

    def close(self) -> None:
        """Close the client (if this executor created it) and the local cluster (if any)."""
        if self._own_client:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
