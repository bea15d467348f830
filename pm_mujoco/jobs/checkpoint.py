"""Long jobs that survive faults: a checkpoint folder, a clean stop on signals, a task runner.

A long job (a sweep) is a list of independent tasks whose results are put back in task
order. This module makes such a job restartable:

:class:`Checkpoint`
    A folder holding ``manifest.json`` (the format ``version``, the job ``kind``, the number
    of tasks and the job's configuration, as JSON) and one file per finished task,
    ``chunks/<index>.npz``. Every file is written to a temporary name in the same folder,
    flushed to disk and then renamed over its final name (``os.replace``, atomic on POSIX
    and Windows): a reader sees a whole chunk or none, whenever the writer stops. Each chunk
    carries the SHA-256 of the manifest's configuration, so a chunk of another job is never
    mixed in.
:class:`StopOnSignals`
    A context manager that turns SIGINT (Ctrl-C) and SIGTERM into a request to stop. The
    job checks it between control periods and between tasks, abandons the task in
    progress and raises :class:`Interrupted`; the CLI (:mod:`pm_mujoco.jobs.runner`) turns
    that into one line ("kept N of M chunks in DIR; resume with: ...") and exit code 128 +
    signal number (130 for SIGINT, 143 for SIGTERM). A second signal restores the previous
    handlers and re-raises it (a second Ctrl-C ends the process at once).
:class:`ChunkSequence`
    The chunks of a job whose tasks are found as it runs (a search): chunk ``i`` answers the
    ``i``-th computation, so a deterministic job resumed replays the stored ones.
:func:`run_chunks`
    Runs the tasks that have no chunk yet, in this process or on any
    :class:`concurrent.futures.Executor` (a process pool, Dask's ``Client.get_executor()``),
    saves each result as soon as it arrives, and returns all results in task order. Tasks
    that are lost with a worker are re-run by the executor (Dask does this by itself); a
    result is kept only once it has arrived whole. On a stop, tasks running in threads, and
    on Dask workers reached through ``broadcast`` (``Client.run``), end at their next
    progress call, so the workers are free at once.

Resuming therefore gives exactly the result of an uninterrupted run as long as every task
is deterministic: a finished chunk is loaded bit for bit (``.npz``, no text round trip), and
the others run as they would have.

Example::

    with StopOnSignals() as stop:
        ckpt = Checkpoint.open("out", kind="demo", config={"n": 10}, n_chunks=10, resume=True)
        results = run_chunks(work, tasks, checkpoint=ckpt, stop=stop)
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import signal
import tempfile
import threading
import time
import uuid
import zipfile
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, wait
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CHECKPOINT_VERSION",
    "Checkpoint",
    "CheckpointError",
    "ChunkSequence",
    "Interrupted",
    "StopOnSignals",
    "atomic_write_bytes",
    "read_manifest",
    "request_stop",
    "run_chunks",
]

#: Format version of ``manifest.json`` and the chunk files.
CHECKPOINT_VERSION = 1

_MANIFEST = "manifest.json"
_CHUNKS = "chunks"
_ID_KEY = "__checkpoint_id__"
_SEP = "/"


class CheckpointError(ValueError):
    """A checkpoint cannot be used: missing, of another format, or of another configuration.

    The message is one line and names the parameter ``resume``.

    Attributes
    ----------
    directory : pathlib.Path
    setting : str or None
        The first differing setting, as a dotted path into the configuration (``"seed"``,
        ``"controllers[0].params.Kp"``), or ``None``.
    stored, current
        Its value in the checkpoint and now (``None`` without a ``setting``).
    """

    def __init__(
        self, message: str, directory: str | Path, setting: str | None = None, stored=None, current=None
    ) -> None:
        super().__init__(message)
        self.directory = Path(directory)
        self.setting = setting
        self.stored = stored
        self.current = current


class Interrupted(Exception):
    """A job stopped on a signal; the finished chunks are kept.

    Attributes
    ----------
    signum : int
        The signal received (``signal.SIGINT``, ``signal.SIGTERM``, ...).
    kept : int
        Chunks finished (on disk, if there is a checkpoint).
    total : int or None
        Chunks of the job; ``None`` when it is not known in advance (:class:`ChunkSequence`).
    directory : pathlib.Path or None
        The checkpoint folder (``None`` without one: nothing was kept).
    unit : str
        What a chunk is, for the message (default ``"chunks"``).
    detail : str or None
        What was kept, in words, e.g. ``"12 radii, 11 costs"`` (in parentheses after the count).
    exit_code : int
        ``128 + signum``, the shell's convention: 130 for SIGINT, 143 for SIGTERM.
    """

    def __init__(
        self,
        signum: int,
        *,
        kept: int,
        total: int | None = None,
        directory: str | Path | None = None,
        unit: str = "chunks",
        detail: str | None = None,
    ) -> None:
        self.signum = int(signum)
        self.kept = int(kept)
        self.total = None if total is None else int(total)
        self.directory = None if directory is None else Path(directory)
        self.unit = unit
        self.detail = detail
        self.exit_code = 128 + self.signum
        count = f"{self.kept}" if self.total is None else f"{self.kept} of {self.total}"
        what = f"{count} {unit}" + (f" ({detail})" if detail else "")
        where = f"in {self.directory}" if self.directory is not None else "(no checkpoint folder: nothing saved)"
        super().__init__(f"interrupted by {self.signal_name}: kept {what} {where}")

    @property
    def signal_name(self) -> str:
        """The signal's name, e.g. ``"SIGINT"``."""
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"


# -- files ----------------------------------------------------------------------------------------------
def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` so that readers see the old file or the new one, never a part.

    The bytes go to a temporary file in the same folder, are flushed and ``fsync``-ed, and
    the file is renamed over ``path`` with ``os.replace``.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def _jsonable(value: Any) -> Any:
    """``value`` as plain JSON types: tuples to lists, numpy scalars and arrays to Python,
    dataclasses (e.g. a controller's model) to dicts, functions and classes to their names."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if hasattr(value, "_asdict") and not isinstance(value, type):  # a named tuple (a law's parameters)
        return _jsonable(value._asdict())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _jsonable(dataclasses.asdict(value))
    if isinstance(value, type) or callable(value):
        return f"{getattr(value, '__module__', '?')}.{getattr(value, '__qualname__', repr(value))}"
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"checkpoint configuration: cannot store {type(value).__name__} {value!r} as JSON")


def _canonical(config: Mapping) -> str:
    return json.dumps(_jsonable(config), sort_keys=True, separators=(",", ":"), allow_nan=True)


def _first_difference(stored: Any, current: Any, path: str = "") -> tuple[str, Any, Any] | None:
    """The first setting (dotted path) where two JSON values differ, with both values."""
    if isinstance(stored, dict) and isinstance(current, dict):
        for key in list(stored) + [k for k in current if k not in stored]:
            sub = f"{path}.{key}" if path else key
            if key not in stored or key not in current:
                return sub, stored.get(key), current.get(key)
            found = _first_difference(stored[key], current[key], sub)
            if found:
                return found
        return None
    if isinstance(stored, list) and isinstance(current, list) and len(stored) == len(current):
        for i, (a, b) in enumerate(zip(stored, current, strict=True)):
            found = _first_difference(a, b, f"{path}[{i}]")
            if found:
                return found
        return None
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (stored, current))
    if numbers and (stored == current or (math.isnan(stored) and math.isnan(current))):
        return None  # 1 and 1.0 are the same setting
    if not numbers and type(stored) is type(current) and stored == current:
        return None
    return path or "(configuration)", stored, current


def _short(value: Any, limit: int = 60) -> str:
    text = json.dumps(value) if not isinstance(value, str) else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_manifest(directory: str | Path) -> dict:
    """The ``manifest.json`` of the checkpoint in ``directory``.

    Raises
    ------
    CheckpointError
        If there is none, or it cannot be read (one line naming ``resume`` and the folder).
    """
    directory = Path(directory)
    path = directory / _MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(
            f"Parameter `resume`: no checkpoint to resume in {str(directory)!r} (no {_MANIFEST})", directory
        ) from None
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"Parameter `resume`: cannot read {str(path)!r} ({exc})", directory) from None
    if not isinstance(manifest, dict) or manifest.get("format") != "pm-mujoco checkpoint":
        raise CheckpointError(f"Parameter `resume`: {str(path)!r} is not a pm-mujoco checkpoint manifest", directory)
    return manifest


def _flatten(payload: Mapping, prefix: str = "") -> dict[str, np.ndarray]:
    flat = {}
    for key, value in payload.items():
        if _SEP in str(key) or str(key) == _ID_KEY:
            raise ValueError(f"Parameter `payload`: key {key!r} is reserved or contains {_SEP!r}")
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + _SEP))
        else:
            array = np.asarray(value)
            if array.dtype == object:
                raise ValueError(f"Parameter `payload`: {name!r} is not a number, string or array of them")
            flat[name] = array
    return flat


def _unflatten(flat: Mapping[str, np.ndarray]) -> dict:
    payload: dict = {}
    for name, array in flat.items():
        *parents, leaf = name.split(_SEP)
        node = payload
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = array.item() if array.ndim == 0 else array
    return payload


class Checkpoint:
    """A checkpoint folder: ``manifest.json`` and ``chunks/<index>.npz``, one per finished task.

    Build it with :meth:`open`. Chunk ``i`` is a flat ``.npz`` of the task's result (a
    mapping of names to numbers, strings, arrays and nested mappings of them; nested keys
    are joined with ``/``), read back exactly: arrays as arrays, 0-d values as Python
    scalars.

    Attributes
    ----------
    directory : pathlib.Path
    kind : str
    config : dict
        The configuration, as JSON types.
    n_chunks : int
        Number of tasks of the job.
    checkpoint_id : str
        SHA-256 (hex) of ``kind``, the format version, ``n_chunks`` and ``config``.
    """

    def __init__(self, directory: Path, kind: str, config: dict, n_chunks: int) -> None:
        self.directory = Path(directory)
        self.kind = kind
        self.config = config
        self.n_chunks = int(n_chunks)
        text = _canonical({"kind": kind, "version": CHECKPOINT_VERSION, "n_chunks": self.n_chunks, "config": config})
        self.checkpoint_id = hashlib.sha256(text.encode()).hexdigest()

    # -- opening --------------------------------------------------------------------------------------
    @classmethod
    def open(
        cls, directory: str | Path, *, kind: str, config: Mapping, n_chunks: int, resume: bool = False
    ) -> Checkpoint:
        """Start a checkpoint in ``directory``, or reopen the one there.

        Parameters
        ----------
        directory : str or Path
            Created if needed (not with ``resume=True``).
        kind : str
            What the job is (``"sweep"``); a checkpoint of another kind is not resumed.
        config : mapping
            Everything the results depend on, as JSON-able values (tuples become lists).
        n_chunks : int
            Number of tasks, >= 0.
        resume : bool
            ``False`` (default): start over; chunks of an earlier job in the folder are
            deleted, then the manifest is written. ``True``: the folder must hold a
            checkpoint of the same ``kind``, version, ``n_chunks`` and ``config``; its
            chunks are kept.

        Raises
        ------
        CheckpointError
            With ``resume=True``: no checkpoint, another format version, or a different
            configuration (the message names the first differing setting and both values).
        """
        directory = Path(directory)
        config = json.loads(_canonical(config))
        if isinstance(n_chunks, bool) or not isinstance(n_chunks, (int, np.integer)) or n_chunks < 0:
            raise ValueError(f"Parameter `n_chunks`: must be an integer >= 0, got {n_chunks!r}")
        ckpt = cls(directory, kind, config, int(n_chunks))
        if resume:
            manifest = read_manifest(directory)
            if manifest.get("version") != CHECKPOINT_VERSION:
                raise CheckpointError(
                    f"Parameter `resume`: the checkpoint in {str(directory)!r} has format version "
                    f"{manifest.get('version')!r}; this pm-mujoco reads version {CHECKPOINT_VERSION}",
                    directory,
                )
            # Compared in this order: the kind of job, its settings, then the number of tasks.
            stored = {"kind": manifest.get("kind"), **manifest.get("config", {}), "n_chunks": manifest.get("n_chunks")}
            current = {"kind": kind, **config, "n_chunks": ckpt.n_chunks}
            diff = _first_difference(stored, current)
            if diff is not None:
                setting, old, new = diff
                raise CheckpointError(
                    f"Parameter `resume`: the checkpoint in {str(directory)!r} is of a different configuration: "
                    f"`{setting}` is {_short(old)} there, {_short(new)} now",
                    directory,
                    setting,
                    old,
                    new,
                )
            # The same settings (1 and 1.0 alike): the chunks are those of the stored manifest.
            ckpt.config = manifest.get("config", {})
            ckpt.checkpoint_id = manifest.get("checkpoint_id", ckpt.checkpoint_id)
            ckpt._chunk_dir.mkdir(exist_ok=True)
            ckpt._remove_temporaries()
            return ckpt
        directory.mkdir(parents=True, exist_ok=True)
        ckpt._chunk_dir.mkdir(exist_ok=True)
        ckpt._remove_temporaries()
        for path in ckpt._chunk_dir.glob("*.npz"):  # an earlier job's chunks: before the new manifest
            path.unlink()
        manifest = {
            "format": "pm-mujoco checkpoint",
            "version": CHECKPOINT_VERSION,
            "kind": kind,
            "n_chunks": ckpt.n_chunks,
            "checkpoint_id": ckpt.checkpoint_id,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "config": config,
        }
        atomic_write_bytes(directory / _MANIFEST, (json.dumps(manifest, indent=1) + "\n").encode())
        return ckpt

    # -- chunks ---------------------------------------------------------------------------------------
    @property
    def _chunk_dir(self) -> Path:
        return self.directory / _CHUNKS

    def _remove_temporaries(self) -> None:
        for path in self._chunk_dir.glob(".*.tmp"):  # left by a writer that was killed
            with contextlib.suppress(OSError):
                path.unlink()

    def chunk_path(self, index: int) -> Path:
        """The file of chunk ``index``: ``chunks/<index, 6 digits>.npz``."""
        if not 0 <= index < self.n_chunks:
            raise ValueError(f"Parameter `index`: must be in [0, {self.n_chunks}), got {index!r}")
        return self._chunk_dir / f"{index:06d}.npz"

    def save(self, index: int, payload: Mapping) -> Path:
        """Write chunk ``index`` atomically (temporary file, fsync, ``os.replace``)."""
        import io

        flat = _flatten(payload)
        flat[_ID_KEY] = np.asarray(self.checkpoint_id)
        buffer = io.BytesIO()
        np.savez(buffer, **flat)
        return atomic_write_bytes(self.chunk_path(index), buffer.getvalue())

    def load(self, index: int) -> dict | None:
        """Chunk ``index``, or ``None`` if it is missing, unreadable or of another job."""
        path = self.chunk_path(index)
        try:
            with np.load(path, allow_pickle=False) as data:
                flat = {name: data[name] for name in data.files}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
            return None
        ident = flat.pop(_ID_KEY, None)
        if ident is None or ident.item() != self.checkpoint_id:
            return None
        return _unflatten(flat)

    def finished(self) -> list[int]:
        """Indices of the chunk files present (not yet checked for readability)."""
        found = []
        for path in self._chunk_dir.glob("*.npz"):
            if path.stem.isdigit() and int(path.stem) < self.n_chunks:
                found.append(int(path.stem))
        return sorted(found)

    def load_finished(self) -> dict[int, dict]:
        """Every readable chunk of this job, by index."""
        loaded = {}
        for index in self.finished():
            payload = self.load(index)
            if payload is not None:
                loaded[index] = payload
        return loaded


# -- signals --------------------------------------------------------------------------------------------
class StopOnSignals:
    """Turn SIGINT and SIGTERM into a stop request, for the duration of a ``with`` block.

    Inside the block the first of these signals only records itself in :attr:`signum` (the
    job polls it, see :func:`run_chunks`); a second one restores the previous handlers and
    is re-raised, so a second Ctrl-C stops at once. Handlers can only be installed in the
    main thread; elsewhere the object still works as a flag, set by :meth:`request`.

    Attributes
    ----------
    signum : int or None
        The first signal received (or requested), ``None`` before.
    time_s : float or None
        ``time.monotonic()`` when it arrived [s].
    """

    def __init__(self, signals: Iterable[int] = (signal.SIGINT, signal.SIGTERM)) -> None:
        self.signals = tuple(signals)
        self.signum: int | None = None
        self.time_s: float | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopOnSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.signals:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc_info) -> None:
        self._restore()

    def _restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame) -> None:
        if self.signum is None:
            self.request(signum)
            return
        self._restore()  # the second signal: the default behaviour, now
        signal.raise_signal(signum)

    def request(self, signum: int = signal.SIGINT) -> None:
        """Ask the job to stop, as if ``signum`` had arrived."""
        if self.signum is None:
            self.signum = int(signum)
            self.time_s = time.monotonic()

    @property
    def requested(self) -> bool:
        """True once a stop was asked for."""
        return self.signum is not None

    def check(self, *, kept: int, total: int, directory: str | Path | None = None) -> None:
        """Raise :class:`Interrupted` (with these counts) if a stop was asked for."""
        if self.signum is not None:
            raise Interrupted(self.signum, kept=kept, total=total, directory=directory)


class _Abandon(Exception):
    """Raised from a progress callback to abandon the task in progress."""


#: Tokens of jobs asked to stop, in this process: :func:`request_stop` adds one (run on Dask
#: workers by ``Client.run``), and the job's tasks running here end at their next progress call.
#: Tokens are never removed (a task may still be about to look), one per stopped job.
_STOPPED: set[str] = set()


def request_stop(token: str) -> None:
    """Make the tasks of job ``token`` running in this process stop at their next progress call.

    :func:`run_chunks` calls it here (for thread pools) and through ``broadcast`` on every
    worker (for Dask: ``Client.run``) when a stop is requested.
    """
    _STOPPED.add(token)


def _run_stoppable(fn: Callable[..., Mapping], task, token: str) -> Mapping:
    """``fn(task, progress)`` on an executor; ``progress`` raises once job ``token`` is stopped."""

    def report(amount: float) -> None:
        if token in _STOPPED:
            raise _Abandon(f"job {token} was stopped")

    return fn(task, report)


# -- the runner -----------------------------------------------------------------------------------------
def run_chunks(
    fn: Callable[..., Mapping],
    tasks: Sequence,
    *,
    checkpoint: Checkpoint | None = None,
    executor: Executor | None = None,
    stop: StopOnSignals | None = None,
    progress: Callable[[float], object] | None = None,
    task_size: Callable[[Any], float] | None = None,
    broadcast: Callable[..., object] | None = None,
    poll_s: float = 0.1,
) -> list:
    """Run ``fn`` on every task that has no chunk yet; return all results in task order.

    Parameters
    ----------
    fn : callable
        ``fn(task, progress)``: ``progress(amount)`` is to be called as work gets done (in
        this process it also feeds ``progress`` below); it raises to abandon the task once a
        stop is requested. Returns a mapping that :meth:`Checkpoint.save` can store. On an
        executor, ``fn`` must be picklable there.
    tasks : sequence
        Task ``i`` is chunk ``i`` of ``checkpoint``.
    checkpoint : Checkpoint, optional
        Finished chunks are loaded instead of run; new results are saved as they arrive.
    executor : concurrent.futures.Executor, optional
        Where the tasks run (default: one after the other in this process). Results are
        saved and placed by task index, whatever order they finish in.
    stop : StopOnSignals, optional
        Polled between control periods (in-process, through ``progress``), between tasks
        and every ``poll_s`` while waiting for an executor. Once set, the task in progress
        is abandoned (executor tasks are cancelled and, where ``progress`` reaches them, end
        at their next call; results that have already arrived are still saved) and
        :class:`Interrupted` is raised.
    progress : callable, optional
        ``progress(amount)``: the amount of work done (``task_size`` units); finished
        chunks count when loaded, executor tasks when they arrive.
    task_size : callable, optional
        ``task_size(task)``, the work of a task for ``progress`` (default 1).
    broadcast : callable, optional
        ``broadcast(request_stop, token)`` runs :func:`request_stop` wherever tasks run, on
        a stop: for Dask, ``client.run`` (without it, running Dask tasks finish first). Thread
        pools need none.
    poll_s : float
        How often an executor wait wakes up to poll ``stop`` [s] (default 0.1).

    Returns
    -------
    list
        ``fn``'s result for each task (loaded ones as :meth:`Checkpoint.load` returns them).

    Raises
    ------
    Interrupted
        On a stop request; every result that had arrived is on disk.
    Exception
        The first exception of a task, re-raised here (finished chunks stay on disk).
    """
    n = len(tasks)
    if checkpoint is not None and checkpoint.n_chunks != n:
        raise ValueError(f"Parameter `checkpoint`: holds {checkpoint.n_chunks} chunks for {n} tasks")
    size = task_size or (lambda task: 1)
    outputs: list = [None] * n
    done = [False] * n
    if checkpoint is not None:
        for i, payload in checkpoint.load_finished().items():
            outputs[i], done[i] = payload, True
            if progress is not None:
                progress(size(tasks[i]))
    where = None if checkpoint is None else checkpoint.directory

    def keep(i: int, out: Mapping) -> None:
        if checkpoint is not None:
            checkpoint.save(i, out)
        outputs[i], done[i] = out, True

    def check() -> None:
        if stop is not None:
            stop.check(kept=sum(done), total=n, directory=where)

    todo = [i for i in range(n) if not done[i]]
    check()
    if executor is None:

        def report(amount: float) -> None:
            if stop is not None and stop.requested:
                raise _Abandon
            if progress is not None:
                progress(amount)

        for i in todo:
            check()
            try:
                out = fn(tasks[i], report)
            except _Abandon:
                check()
                raise
            keep(i, out)
        return outputs

    token = uuid.uuid4().hex
    pending = {executor.submit(_run_stoppable, fn, tasks[i], token): i for i in todo}
    try:
        while pending:
            finished, _ = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
            stopping = stop is not None and stop.requested
            for future in sorted(finished, key=pending.__getitem__):
                i = pending.pop(future)
                if stopping:
                    if not future.cancelled() and future.exception() is None:
                        keep(i, future.result())  # arrived whole: keep it; errors no longer matter
                    continue
                keep(i, future.result())  # re-raises a task's exception here
                if progress is not None:
                    progress(size(tasks[i]))
            if stopping:
                for future in pending:
                    future.cancel()
                request_stop(token)  # tasks in threads of this process
                if broadcast is not None:  # and on the workers, waiting 1 s at most for them
                    messenger = threading.Thread(target=_quietly, args=(broadcast, request_stop, token), daemon=True)
                    messenger.start()
                    messenger.join(1.0)
                for future in [f for f in pending if f.done()]:
                    i = pending.pop(future)
                    if not future.cancelled() and future.exception() is None:
                        keep(i, future.result())
                check()
    finally:
        for future in pending:
            future.cancel()  # no-op on finished futures
    return outputs


def _quietly(call: Callable, *args) -> None:
    with contextlib.suppress(Exception):  # a worker may be gone: there is nothing to stop there
        call(*args)


# -- a job whose tasks are found as it runs -------------------------------------------------------------
class ChunkSequence:
    """The chunk store of a job whose tasks are not known in advance (a search): chunk ``i`` is computation ``i``.

    Call it as ``sequence(what, key, compute)`` for every computation, in the job's order:
    on a resume the stored chunks answer the computations in turn (each checked to be of the
    same ``what`` and ``key``: a deterministic job asks for the same ones again); the first one
    missing is computed, saved at once, and so on. With a ``stop``, every call (and
    :meth:`check_stop`, for the job's progress callback) raises :class:`Interrupted` once a stop
    is requested.

    Parameters
    ----------
    checkpoint : Checkpoint or None
        Where the chunks are (``None``: nothing is saved, every computation runs).
    stop : StopOnSignals, optional
    newest_only : sequence of str
        Payload keys that only the newest chunk holding them needs: when a chunk with one is
        saved, the previous chunk that had it is rewritten without it (a stop between the two
        writes leaves both, which is harmless).
    words : mapping of str to (str, str), optional
        The singular and plural word of each ``what``, for :meth:`describe` (default ``what``
        and ``what + "s"``), in the order to list them.
    unit : str
        What a computation is, in :class:`Interrupted`'s message (default ``"computed steps"``).

    Attributes
    ----------
    done : int
        Computations answered so far (loaded or computed; all on disk with a checkpoint).
    loaded, computed : collections.Counter
        By ``what``: answered from disk, computed now.
    """

    def __init__(
        self,
        checkpoint: Checkpoint | None,
        *,
        stop: StopOnSignals | None = None,
        newest_only: Sequence[str] = (),
        words: Mapping[str, tuple[str, str]] | None = None,
        unit: str = "computed steps",
    ) -> None:
        self.checkpoint = checkpoint
        self.stop = stop
        self.newest_only = tuple(newest_only)
        self.words = dict(words or {})
        self.unit = unit
        self._stored = {} if checkpoint is None else checkpoint.load_finished()
        self._newest = {
            key: max((i for i, payload in self._stored.items() if key in payload), default=None)
            for key in self.newest_only
        }
        self.done = 0
        self.loaded: Counter = Counter()
        self.computed: Counter = Counter()

    @property
    def directory(self) -> Path | None:
        """The checkpoint folder, or ``None``."""
        return None if self.checkpoint is None else self.checkpoint.directory

    def check_stop(self) -> None:
        """Raise :class:`Interrupted` (kept: the computations on disk) if a stop was asked for."""
        if self.stop is not None and self.stop.requested:
            kept = 0 if self.checkpoint is None else self.done
            raise Interrupted(
                self.stop.signum,
                kept=kept,
                directory=self.directory,
                unit=self.unit,
                detail=None if self.checkpoint is None else self.describe(),
            )

    def __call__(self, what: str, key: Sequence[float], compute: Callable[[], Mapping]) -> Mapping:
        """The payload of computation ``what`` at ``key``: the stored chunk, or ``compute()`` (then saved)."""
        self.check_stop()
        index = self.done
        stored = self._stored.pop(index, None)
        if stored is not None:
            same = stored.get("what") == what and np.atleast_1d(stored.get("key")).tolist() == [float(k) for k in key]
            if not same:
                raise CheckpointError(
                    f"Parameter `resume`: chunk {index} in {str(self.directory)!r} holds the {stored.get('what')} "
                    "of another computation than the job asks for now (the checkpoint is of another run)",
                    self.directory,
                )
            self.done += 1
            self.loaded[what] += 1
            return stored
        payload = compute()
        if self.checkpoint is not None:
            self.checkpoint.save(index, {"what": what, "key": np.asarray(key, dtype=float), **payload})
            for name in self.newest_only:
                if name in payload:
                    self._drop_older(name, index)
        self.done += 1
        self.computed[what] += 1
        return payload

    def _drop_older(self, name: str, index: int) -> None:
        previous, self._newest[name] = self._newest[name], index
        if previous is None or previous == index:
            return
        payload = self.checkpoint.load(previous)
        if payload is not None and name in payload:
            del payload[name]
            self.checkpoint.save(previous, payload)

    def describe(self) -> str:
        """What was answered, in words: ``"12 radii, 11 costs, 1 verification"``."""
        total = self.loaded + self.computed
        kinds = list(self.words) + [k for k in total if k not in self.words]
        parts = []
        for kind in kinds:
            one, many = self.words.get(kind, (kind, kind + "s"))
            parts.append(f"{total[kind]} {one if total[kind] == 1 else many}")
        return ", ".join(parts)
