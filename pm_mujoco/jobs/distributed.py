"""Run the robustness sweep on a Dask cluster (optional extra ``pm-mujoco[distributed]``).

Why Dask (and not Ray): the sweep is a bag of independent, CPU-bound tasks with small
inputs and outputs (a controller, a reference and some plant configurations in; a few
arrays out), so it needs only ``submit`` and ``as_completed``. ``dask.distributed`` is pure
Python, installs from PyPI or conda-forge wherever numpy does, starts a local cluster in a
second or two (the tests start one), and connects to clusters that already exist: a
scheduler address, SSH, Kubernetes, or SLURM/PBS through ``dask-jobqueue``. Ray would bring
an ~80 MB wheel with its own object store and daemons, and wheels that lag new Python
versions, for features (actors, a shared object store) that this workload does not use.

The sweep code does not change: :func:`pm_mujoco.jobs.sweep.run_sweep` takes any
:class:`concurrent.futures.Executor`, and ``distributed.Client.get_executor()`` is one. Each
task runs the batched loop on a worker exactly as it runs locally, and a lane of the batched
loop does not depend on its batch-mates, so the numbers equal the local run's to the bit
(``tests/test_distributed.py``). Workers must have ``pm-mujoco`` installed (the same version
as the client).

Example::

    from pm_mujoco.jobs.distributed import dask_client
    from pm_mujoco.jobs.sweep import run_sweep

    with dask_client("tcp://scheduler:8786") as client:   # or dask_client(n_workers=4)
        result = run_sweep(executor=client.get_executor(), progress=True)
"""

from __future__ import annotations

from pm_mujoco.core.errors import ParameterError

__all__ = ["dask_available", "dask_client"]

_MISSING = "the Dask backend needs the optional extra: pip install 'pm-mujoco[distributed]' (dask[distributed])"

#: Preload (Python source) of the workers of a local cluster: they ignore SIGINT. A Ctrl-C in a
#: terminal reaches the whole process group; the client alone handles it (the sweep stops and
#: keeps its finished tasks, pm_mujoco.jobs.checkpoint) and then closes the cluster, instead of every
#: worker dying with a KeyboardInterrupt traceback.
_IGNORE_SIGINT = """
import signal, threading
if threading.current_thread() is threading.main_thread():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
"""


def dask_available() -> bool:
    """True if ``dask.distributed`` can be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def dask_client(address: str | None = None, *, n_workers: int = 2, threads_per_worker: int = 1):
    """A ``distributed.Client``: of the scheduler at ``address``, or of a new local cluster.

    Parameters
    ----------
    address : str, optional
        A scheduler address such as ``"tcp://host:8786"``. ``None`` (default) starts a
        ``distributed.LocalCluster`` of ``n_workers`` processes with ``threads_per_worker``
        threads each (no dashboard), which closes with the client. Its workers ignore SIGINT:
        a Ctrl-C is the client's to handle (it closes the cluster).

    Raises
    ------
    ImportError
        If the optional extra is not installed (the message says how to install it).

    Notes
    -----
    Use the client as a context manager (or call its ``close()``); pass
    ``client.get_executor()`` to :func:`pm_mujoco.jobs.sweep.run_sweep`.
    """
    try:
        import distributed
    except ImportError as exc:
        raise ImportError(_MISSING) from exc
    if address is None:
        return distributed.Client(
            n_workers=n_workers,
            threads_per_worker=threads_per_worker,
            processes=True,
            dashboard_address=None,
            preload=[_IGNORE_SIGINT],
        )
    if not isinstance(address, str):
        raise ParameterError("address", f"must be a scheduler address (str), got {address!r}")
    return distributed.Client(address)
