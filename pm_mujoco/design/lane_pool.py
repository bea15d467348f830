"""A persistent pool of forked processes that share out the lanes of one batch.

:func:`pm_mujoco.design.tuning.tune` computes, per candidate, batches whose lanes are independent
(192 linearisations, 3 cost rollouts, 128 verification rollouts). A :class:`LanePool` of
``workers`` processes (this one and ``workers - 1`` helpers forked from it) runs one share
of the lanes in each process at once, every process on one thread, and returns the shares'
results in lane order; the caller joins them. Each lane is computed by the same code on the
same inputs wherever it runs (MuJoCo's batch is bit-identical to one simulation per
``MjData`` at any thread count, the control laws are element-wise on the lanes), so the
joined arrays equal the one-process ones to the bit; ``tests/test_lane_pool.py`` checks it.

The helpers are forked when the pool is made, so they inherit the operations (closures over
the controller factory, the model, ...) and receive only their arguments: gains, lane
ranges, arrays. They ignore SIGINT (a Ctrl-C in the terminal reaches the whole process
group; the tuning's own process decides), exit when their pipe closes and are terminated
by :meth:`LanePool.close`, which also runs when the pool is left by an exception (a stop
request). While it waits for the helpers, :meth:`LanePool.map` calls ``poll`` every 20 ms,
so a stop request is honoured within that time.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing
import os
import signal
import traceback
from collections.abc import Callable, Sequence

import numpy as np

from pm_mujoco.core.errors import ParameterError

__all__ = ["LanePool", "available_workers", "check_workers", "first_failure", "lane_shares"]

_POLL_S = 0.02


def available_workers() -> int:
    """The processes this process may run on: ``len(os.sched_getaffinity(0))`` (else ``os.cpu_count()``);
    1 where processes cannot be forked (Windows)."""
    if "fork" not in multiprocessing.get_all_start_methods():  # pragma: no cover - not on Linux
        return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def check_workers(workers) -> int:
    """``workers`` validated: an integer in [1, 64], or ``None`` for :func:`available_workers`.

    Raises
    ------
    ValueError
        Naming ``workers`` and the expected range.
    """
    if workers is None:
        return available_workers()
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or not 1 <= workers <= 64:
        raise ParameterError("workers", f"must be an integer in [1, 64] (processes), got {workers!r}")
    if workers > 1 and "fork" not in multiprocessing.get_all_start_methods():  # pragma: no cover - Windows
        raise ParameterError("workers", f"more than 1 needs processes started by fork (not here), got {workers}")
    return int(workers)


def lane_shares(n: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` contiguous ``(start, stop)`` ranges covering ``range(n)``, sizes differing by at most 1.

    Empty ranges are left out (fewer lanes than parts).
    """
    bounds = [round(i * n / parts) for i in range(parts + 1)]
    return [(a, b) for a, b in itertools.pairwise(bounds) if b > a]


def _helper(conn, ops: dict[str, Callable], slot: int, board) -> None:  # pragma: no cover - runs in a child
    """A helper's loop: ``(name, args)`` in, ``("ok", result)`` or ``("error", text)`` out."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            break
        if task is None:
            break
        name, args = task
        try:
            reply = ("ok", ops[name](*args, slot=slot, board=board))
        except ValueError as exc:  # the parent raises it, as if it had computed the share
            reply = ("value", ValueError(str(exc)))
        except BaseException as exc:
            reply = ("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        try:
            conn.send(reply)
        except (OSError, ValueError):  # the parent is gone
            break
    conn.close()
    os._exit(0)


class LanePool:
    """``workers`` processes, this one included, running shares of a batch at once.

    Parameters
    ----------
    workers : int
        Processes in all (>= 1); ``1`` makes no helper and runs everything here.
    ops : dict of str to callable
        The operations, called as ``ops[name](*args, slot=i, board=board)`` with ``i`` the
        process's index (0 here) and :attr:`board`; defined before the pool is made (the
        helpers get them, and the board, by fork).

    Attributes
    ----------
    workers : int
    board : multiprocessing array
        ``workers`` shared integers, one per process, initially huge: a share writes how far
        it got (e.g. the period of its first failure) for the others to read (see
        :func:`pm_mujoco.design.tuning.corner_rollouts`).
    """

    def __init__(self, workers: int, ops: dict[str, Callable]) -> None:
        self.workers = check_workers(workers)
        self.ops = dict(ops)
        self._helpers: list = []
        self._conns: list = []
        self._broken = False
        self._busy = False
        ctx = multiprocessing.get_context("fork")
        self.board = ctx.RawArray("q", self.workers)
        for i in range(1, self.workers):
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_helper, args=(child, self.ops, i, self.board), daemon=True, name=f"pm-mujoco-lane-{i}"
            )
            proc.start()
            child.close()
            self._helpers.append(proc)
            self._conns.append(parent)

    def __enter__(self) -> LanePool:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def reset_board(self) -> None:
        """Every process's entry on :attr:`board` back to "no news" (the largest int64)."""
        for i in range(self.workers):
            self.board[i] = np.iinfo(np.int64).max

    def map(self, name: str, shares: Sequence[tuple], poll: Callable[[], object] | None = None) -> list:
        """``ops[name](*shares[i])`` for every share, share ``i`` in process ``i``; the results in order.

        Share 0 runs here (it may call the caller's own callbacks, e.g. a stop check); the
        others run in the helpers meanwhile. ``poll`` is called every 20 ms while waiting for
        them. A ``ValueError`` of a share (e.g. a gain a controller refuses) is raised once
        every share is done, the first in share order, and the pool stays usable, as after
        the same error in one process; anything else (what ``poll`` raises, another error)
        ends the pool: the helpers are terminated and the exception propagates.

        Raises
        ------
        ValueError
            More shares than processes; or a share's own ``ValueError``.
        RuntimeError
            A helper failed (its traceback in the message), or the pool was ended before.
        """
        if len(shares) > self.workers:
            raise ParameterError("shares", f"at most {self.workers} (the pool's processes), got {len(shares)}")
        if self._broken:
            raise RuntimeError("LanePool: the pool was ended by an earlier error or stop")
        self.reset_board()
        self._busy = True
        try:
            for conn, args in zip(self._conns, shares[1:], strict=False):
                conn.send((name, tuple(args)))
            results, errors = [], []
            if shares:
                try:
                    results.append(self.ops[name](*shares[0], slot=0, board=self.board))
                except ValueError as exc:
                    errors.append(exc)
            for conn in self._conns[: max(0, len(shares) - 1)]:
                while not conn.poll(_POLL_S):
                    if poll is not None:
                        poll()
                try:
                    status, value = conn.recv()
                except (EOFError, OSError):  # the helper died: a signal to the process group, or a crash
                    if poll is not None:
                        poll()  # a stop request is reported as such
                    raise RuntimeError(f"LanePool: a helper process ended during {name!r}") from None
                if status == "value":
                    errors.append(value)
                elif status != "ok":
                    raise RuntimeError(f"LanePool: a helper failed in {name!r}: {value}")
                results.append(value)
        except BaseException:
            self.close()
            raise
        self._busy = False
        if errors:
            raise errors[0]
        return results

    def close(self) -> None:
        """End the helpers (terminated at once if a task was cut short); the pool cannot be used after."""
        self._broken = True
        for conn in self._conns:
            try:
                if not self._busy:
                    conn.send(None)
            except (OSError, ValueError):
                pass
            conn.close()
        for proc in self._helpers:
            if not self._busy:
                proc.join(timeout=1.0)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=1.0)
            if proc.is_alive():  # pragma: no cover - a helper that ignores SIGTERM
                proc.kill()
                proc.join()
        self._helpers, self._conns = [], []


def first_failure(board, slot: int) -> float:
    """The smallest entry of ``board`` but ``slot``'s (``inf`` if none was written)."""
    others = [board[i] for i in range(len(board)) if i != slot]
    best = min(others, default=np.iinfo(np.int64).max)
    return math.inf if best == np.iinfo(np.int64).max else float(best)
