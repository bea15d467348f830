"""Helpers of the tests that interrupt a real CLI job with a signal (imported by those tests)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import pm_mujoco

__all__ = ["STOP_LATENCY_S", "chunk_files", "interrupt_after"]

#: The bound on how soon a job stops after SIGINT or SIGTERM [s]: "within a second or two".
STOP_LATENCY_S = 2.0


def chunk_files(folder: Path) -> list[Path]:
    """The chunk files a job has written to ``folder/chunks``, in order."""
    return sorted((folder / "chunks").glob("*.npz"))


def interrupt_after(argv: list[str], chunk_dir: Path, n: int, cwd: Path) -> tuple[subprocess.CompletedProcess, float]:
    """Start the CLI with ``argv``, send SIGINT once ``n`` chunks are in ``chunk_dir``; (result, latency [s])."""
    # The subprocess imports the pm_mujoco under test (a source tree or an installed copy).
    root = str(Path(pm_mujoco.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
    proc = subprocess.Popen(
        [sys.executable, "-m", "pm_mujoco.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env=env,
    )
    deadline = time.monotonic() + 120
    while len(chunk_files(chunk_dir)) < n:
        if proc.poll() is not None:
            pytest.fail(f"the job ended before {n} chunks were written: {proc.communicate()}")
        if time.monotonic() > deadline:
            pytest.fail(f"fewer than {n} chunks in {chunk_dir} after 120 s")
        time.sleep(0.005)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err), time.monotonic() - t0
