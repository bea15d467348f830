"""Long jobs that survive faults (issue 14): checkpoints, a clean stop on signals, resuming.

The sweep of ``ARGS`` (2 controllers x 2 references x 70 plants, 1 s runs) is cut into 36
tasks of 8 plants. It is interrupted for real: SIGINT and SIGTERM sent to a ``pm-mujoco
sweep`` subprocess, and on Dask SIGINT to the whole process group (a Ctrl-C in a terminal)
and SIGKILL to one worker process. Every resumed run must write ``summary.json`` and
``runs.csv`` byte for byte equal to those of the uninterrupted run. ``pm-mujoco compare``
(one chunk per episode) is interrupted and resumed the same way.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from pm_mujoco.cli import main
from pm_mujoco.jobs.checkpoint import (
    CHECKPOINT_VERSION,
    Checkpoint,
    CheckpointError,
    Interrupted,
    StopOnSignals,
    read_manifest,
    run_chunks,
)
from pm_mujoco.jobs.sweep import SweepConfig, run_sweep

from interrupting import STOP_LATENCY_S, chunk_files

SETTINGS = {
    "--controllers": "ndobc,pid",
    "--references": "step,sine",
    "--monte-carlo": "4",
    "--coulomb": "0,5",
    "--viscous": "5",
    "--duration": "1",
    "--t-start": "0.2",
    "--chunk-size": "8",
}
ARGS = [item for pair in SETTINGS.items() for item in pair] + ["--no-plots", "--no-progress"]
CONFIG = SweepConfig(
    controllers=("ndobc", "pid"),
    references=("step", "sine"),
    n_monte_carlo=4,
    coulomb_grid_n=(0.0, 5.0),
    viscous_grid_ns_per_m=(5.0,),
    duration_s=1.0,
    t_start_s=0.2,
    chunk_size=8,
)
N_CHUNKS = 2 * 2 * 9  # 70 plants in tasks of 8
RESULT_FILES = ("summary.json", "runs.csv")


def _start_sweep(out: Path, *extra: str, **popen) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "pm_mujoco.cli", "sweep", *ARGS, "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=out.parent,
        **popen,
    )


def _wait_forchunk_files(out: Path, n: int, proc: subprocess.Popen | None = None, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while len(chunk_files(out)) < n:
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"the sweep ended before {n} chunks were written: {proc.communicate()}")
        if time.monotonic() > deadline:
            pytest.fail(f"fewer than {n} chunks in {out} after {timeout_s} s")
        time.sleep(0.005)


def _stop(proc: subprocess.Popen, send) -> tuple[float, str, str]:
    """Send a signal with ``send()``; the seconds until the process has exited, its stdout, stderr."""
    t0 = time.monotonic()
    send()
    out, err = proc.communicate(timeout=60)
    return time.monotonic() - t0, out, err


def _assert_kept_and_valid(out: Path, err: str, signame: str) -> int:
    kept = len(chunk_files(out))
    assert 0 < kept < N_CHUNKS, (kept, err)
    line = (
        f"pm-mujoco sweep: interrupted by {signame}: kept {kept} of {N_CHUNKS} chunks in {out}; "
        f"resume with: pm-mujoco sweep --out {out} --resume"
    )
    assert line in err, err
    assert "Traceback" not in err
    assert not list((out / "chunks").glob(".*")), "a temporary file was left behind"
    ckpt = Checkpoint.open(out, kind="sweep", config=read_manifest(out)["config"], n_chunks=N_CHUNKS, resume=True)
    assert sorted(ckpt.load_finished()) == [int(p.stem) for p in chunk_files(out)]  # every kept chunk is readable
    return kept


def _assert_same_files(out: Path, expected: Path) -> None:
    for name in RESULT_FILES:
        assert (out / name).read_bytes() == (expected / name).read_bytes(), name


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    """The reference: the same sweep, run once without interruption (in this process)."""
    out = tmp_path_factory.mktemp("uninterrupted") / "sweep"
    assert main(["sweep", *ARGS, "--out", str(out)]) == 0
    assert len(chunk_files(out)) == N_CHUNKS
    return out


# -- the acceptance tests -------------------------------------------------------------------------------
def test_sigint_then_resume_equals_the_uninterrupted_run(tmp_path, uninterrupted, capsys):
    out = tmp_path / "sweep"
    proc = _start_sweep(out)
    _wait_forchunk_files(out, 3, proc)
    latency, _, err = _stop(proc, lambda: proc.send_signal(signal.SIGINT))
    assert proc.returncode == 130, err
    assert latency < STOP_LATENCY_S, latency
    kept = _assert_kept_and_valid(out, err, "SIGINT")
    assert not (out / "summary.json").exists()
    capsys.readouterr()
    assert main(["sweep", "--out", str(out), "--resume", "--no-progress", "--no-plots"]) == 0
    assert f"{len(CONFIG.controller_kinds) * 70 * 2} runs" in capsys.readouterr().out
    _assert_same_files(out, uninterrupted)
    print(f"SIGINT: stopped {latency:.3f} s after the signal, {kept} of {N_CHUNKS} chunks kept")


def test_sigterm_exits_143_and_resumes_exactly(tmp_path, uninterrupted):
    out = tmp_path / "sweep"
    proc = _start_sweep(out)
    _wait_forchunk_files(out, 2, proc)
    latency, _, err = _stop(proc, lambda: proc.send_signal(signal.SIGTERM))
    assert proc.returncode == 143, err
    assert latency < STOP_LATENCY_S, latency
    _assert_kept_and_valid(out, err, "SIGTERM")
    result = run_sweep(CONFIG, checkpoint=out, resume=True)  # the Python API resumes it too
    result.to_json(out / "summary.json")
    result.to_csv(out / "runs.csv")
    _assert_same_files(out, uninterrupted)
    print(f"SIGTERM: stopped {latency:.3f} s after the signal")


def test_dask_sigint_then_resume_with_a_worker_killed(tmp_path, uninterrupted):
    from pm_mujoco.jobs.distributed import dask_client

    out = tmp_path / "sweep"
    # A Ctrl-C in a terminal: SIGINT to the whole process group (the CLI and its Dask cluster).
    proc = _start_sweep(out, "--dask-workers", "2", start_new_session=True)
    _wait_forchunk_files(out, 3, proc)
    latency, _, err = _stop(proc, lambda: os.killpg(proc.pid, signal.SIGINT))
    assert proc.returncode == 130, err
    kept = len(chunk_files(out))
    assert 0 < kept < N_CHUNKS and f"kept {kept} of {N_CHUNKS} chunks in {out}" in err, err
    assert f"resume with: pm-mujoco sweep --out {out} --resume --dask-workers 2" in err

    # Resume on a fresh cluster, and kill one worker while it runs a task: Dask re-runs it.
    killed = {}
    with dask_client(n_workers=2, threads_per_worker=1) as client:
        pids = client.run(os.getpid)
        assert len(set(pids.values())) == 2

        def kill_a_busy_worker():
            _wait_forchunk_files(out, kept + 2)
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                busy = {w: keys for w, keys in client.processing().items() if keys}
                if busy:
                    worker, keys = next(iter(busy.items()))
                    os.kill(pids[worker], signal.SIGKILL)
                    killed.update(pid=pids[worker], tasks=list(keys), chunks_before=len(chunk_files(out)))
                    return
                time.sleep(0.005)

        killer = threading.Thread(target=kill_a_busy_worker, daemon=True)
        killer.start()
        config = dataclasses.replace(CONFIG, nthread=1)
        result = run_sweep(config, executor=client.get_executor(), checkpoint=out, resume=True)
        killer.join(10)
        assert killed, "no worker was busy to be killed"
        assert killed["tasks"] and killed["chunks_before"] < N_CHUNKS  # it died with a task in progress
        assert killed["pid"] not in client.run(os.getpid).values()  # the nanny started a new process
    assert len(chunk_files(out)) == N_CHUNKS
    result.to_json(out / "summary.json")
    result.to_csv(out / "runs.csv")
    _assert_same_files(out, uninterrupted)
    print(f"Dask: stopped (with the cluster) {latency:.3f} s after SIGINT, {kept} chunks kept")


def test_resume_refuses_a_different_configuration(uninterrupted, capsys):
    before = [p.stat().st_mtime_ns for p in chunk_files(uninterrupted)]
    code = main(["sweep", "--out", str(uninterrupted), "--resume", "--monte-carlo", "5", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert f"--resume: the sweep in '{uninterrupted}' was run with --monte-carlo 4, not 5" in err
    # A setting without a flag is named by its path in the configuration (Python API).
    other_plant = dataclasses.replace(CONFIG, base_plant=CONFIG.base_plant.replace(coulomb_friction_n=3.0))
    with pytest.raises(CheckpointError, match=r"`sweep.base_plant.coulomb_friction_n` is 2.0 there, 3.0 now") as info:
        run_sweep(other_plant, checkpoint=uninterrupted, resume=True)
    assert info.value.setting == "sweep.base_plant.coulomb_friction_n"
    assert [p.stat().st_mtime_ns for p in chunk_files(uninterrupted)] == before  # a refusal changes nothing
    # Settings left out are taken from the checkpoint; a finished one is only assembled again.
    files = {name: (uninterrupted / name).read_bytes() for name in RESULT_FILES}
    assert main(["sweep", "--out", str(uninterrupted), "--resume", "--seed", "0", "--no-plots"]) == 0
    assert {name: (uninterrupted / name).read_bytes() for name in RESULT_FILES} == files


def test_resume_without_a_checkpoint(tmp_path, capsys):
    code = main(["sweep", "--out", str(tmp_path / "empty"), "--resume"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "--resume: no checkpoint to resume in" in err and "manifest.json" in err


# -- pm-mujoco compare ----------------------------------------------------------------------------------
COMPARE_ARGS = ["--controllers", "pid", "ndobc", "--plants", "C", "C1", "C2", "--duration", "3", "--no-plot", "--quiet"]
COMPARE_FILES = ("compare.csv", "compare.md")


def test_compare_sigint_then_resume_equals_the_uninterrupted_run(tmp_path, capsys):
    expected = tmp_path / "uninterrupted"
    assert main(["compare", *COMPARE_ARGS, "--out", str(expected)]) == 0
    n = len(chunk_files(expected))
    assert n == 2 * 4 * 3  # one chunk per episode
    out = tmp_path / "compare"
    out.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-m", "pm_mujoco.cli", "compare", *COMPARE_ARGS, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    _wait_forchunk_files(out, 3, proc)
    latency, _, err = _stop(proc, lambda: proc.send_signal(signal.SIGINT))
    assert proc.returncode == 130 and latency < STOP_LATENCY_S, (latency, err)
    kept = len(chunk_files(out))
    assert 0 < kept < n
    assert (
        f"pm-mujoco compare: interrupted by SIGINT: kept {kept} of {n} chunks in {out}; "
        f"resume with: pm-mujoco compare --out {out} --resume"
    ) in err
    capsys.readouterr()
    assert main(["compare", "--out", str(out), "--resume", "--quiet", "--no-plot"]) == 0
    for name in COMPARE_FILES:
        assert (out / name).read_bytes() == (expected / name).read_bytes(), name
    assert main(["compare", "--out", str(out), "--resume", "--seed", "1"]) == 2
    assert f"--resume: the comparison in '{out}' was run with --seed 0, not 1" in capsys.readouterr().err
    print(f"compare: stopped {latency:.3f} s after SIGINT, {kept} of {n} episodes kept")


# -- the checkpoint folder ------------------------------------------------------------------------------
def _payload(i: int) -> dict:
    return {
        "index": i,
        "name": f"task {i}",
        "values": np.array([1.0 / 3.0, np.inf, -np.inf, np.nan, 5e-324]),
        "flags": np.array([True, False]),
        "nested": {"ints": [1, 2, 3], "x": np.arange(4.0) * 0.1},
    }


def test_chunks_round_trip_exactly_and_atomically(tmp_path):
    ckpt = Checkpoint.open(tmp_path / "c", kind="demo", config={"n": 3, "grid": (0.1, 0.2)}, n_chunks=3)
    manifest = read_manifest(tmp_path / "c")
    assert manifest["version"] == CHECKPOINT_VERSION and manifest["config"] == {"n": 3, "grid": [0.1, 0.2]}
    ckpt.save(1, _payload(1))
    assert ckpt.finished() == [1] and ckpt.chunk_path(1).name == "000001.npz"
    assert not [p for p in ckpt.chunk_path(1).parent.iterdir() if p.name.startswith(".")]
    back = ckpt.load(1)
    assert back["index"] == 1 and isinstance(back["index"], int) and back["name"] == "task 1"
    assert back["values"].tobytes() == _payload(1)["values"].tobytes()  # bit for bit, NaN and subnormal included
    np.testing.assert_array_equal(back["flags"], [True, False])
    np.testing.assert_array_equal(back["nested"]["ints"], [1, 2, 3])
    assert back["nested"]["x"].tobytes() == (np.arange(4.0) * 0.1).tobytes()
    assert ckpt.load(0) is None


def test_foreign_broken_and_temporary_files_are_ignored(tmp_path):
    a = Checkpoint.open(tmp_path, kind="demo", config={"seed": 1}, n_chunks=4)
    a.save(0, _payload(0))
    a.save(1, _payload(1))
    a.chunk_path(2).write_bytes(b"PK\x03\x04 half a zip")  # a broken file: treated as missing
    (a.chunk_path(3).parent / ".000003.npz.x.tmp").write_bytes(b"partial")  # left by a killed writer
    again = Checkpoint.open(tmp_path, kind="demo", config={"seed": 1}, n_chunks=4, resume=True)
    assert sorted(again.load_finished()) == [0, 1]
    assert not list(tmp_path.glob("chunks/.*"))  # temporaries are cleaned up
    # A chunk written for another configuration is never mixed in.
    other = Checkpoint(tmp_path, "demo", {"seed": 2}, 4)
    assert other.load(0) is None
    # Without resume, a new job starts over: the old chunks go before the new manifest is written.
    fresh = Checkpoint.open(tmp_path, kind="demo", config={"seed": 2}, n_chunks=4)
    assert fresh.finished() == [] and read_manifest(tmp_path)["config"] == {"seed": 2}


def test_resume_names_the_first_differing_setting(tmp_path):
    config = {"sweep": {"seed": 0, "grid": [0.0, 5.0]}, "controllers": [{"params": {"Kp": 775.41}}]}
    Checkpoint.open(tmp_path, kind="demo", config=config, n_chunks=2)
    changed = {"sweep": {"seed": 0, "grid": [0.0, 5.0]}, "controllers": [{"params": {"Kp": 800.0}}]}
    with pytest.raises(CheckpointError, match=r"`controllers\[0\].params.Kp` is 775.41 there, 800.0 now"):
        Checkpoint.open(tmp_path, kind="demo", config=changed, n_chunks=2, resume=True)
    with pytest.raises(CheckpointError, match=r"`n_chunks` is 2 there, 3 now"):
        Checkpoint.open(tmp_path, kind="demo", config=config, n_chunks=3, resume=True)
    with pytest.raises(CheckpointError, match=r"`kind` is 'demo' there, 'sweep' now"):
        Checkpoint.open(tmp_path, kind="sweep", config=config, n_chunks=2, resume=True)
    with pytest.raises(CheckpointError, match=r"Parameter `resume`: no checkpoint to resume"):
        Checkpoint.open(tmp_path / "nothing", kind="demo", config=config, n_chunks=2, resume=True)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    (tmp_path / "manifest.json").write_text(json.dumps({**manifest, "version": 99}))
    with pytest.raises(CheckpointError, match="format version 99"):
        Checkpoint.open(tmp_path, kind="demo", config=config, n_chunks=2, resume=True)


# -- stopping -------------------------------------------------------------------------------------------
def test_a_signal_becomes_a_stop_request_and_a_second_one_stops_at_once():
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # Python's own Ctrl-C
    try:
        _signal_twice()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    finally:
        signal.signal(signal.SIGINT, previous)
    assert Interrupted(signal.SIGTERM, kept=0, total=1).exit_code == 143


def _signal_twice():
    with StopOnSignals() as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)
        assert stop.signum == signal.SIGINT  # no KeyboardInterrupt: only a request
        with pytest.raises(Interrupted) as info:
            stop.check(kept=3, total=9, directory="out")
        assert info.value.exit_code == 130 and str(info.value) == "interrupted by SIGINT: kept 3 of 9 chunks in out"
        with pytest.raises(KeyboardInterrupt):  # the second Ctrl-C: Python's default, now
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)


def _square(task, progress=None):
    end = time.monotonic() + task["sleep_s"]
    while time.monotonic() < end:  # "control periods" of 10 ms
        time.sleep(0.01)
        if progress is not None:
            progress(1)
    return {"i": task["i"], "y": float(task["i"]) ** 2}


def test_run_chunks_abandons_the_task_in_progress(tmp_path):
    tasks = [{"i": i, "sleep_s": 0.0} for i in range(5)]
    ckpt = Checkpoint.open(tmp_path, kind="demo", config={}, n_chunks=5)
    stop = StopOnSignals()

    def work(task, progress):
        for _ in range(100):  # 100 "control periods"
            progress(1)
            if task["i"] == 2:
                stop.request(signal.SIGTERM)  # arrives while task 2 runs
        return _square(task)

    with pytest.raises(Interrupted) as info:
        run_chunks(work, tasks, checkpoint=ckpt, stop=stop)
    assert (info.value.kept, info.value.total, info.value.exit_code) == (2, 5, 143)
    assert ckpt.finished() == [0, 1]  # task 2 was abandoned at its next period
    out = run_chunks(work, tasks, checkpoint=ckpt, stop=StopOnSignals())
    assert [o["y"] for o in out] == [0.0, 1.0, 4.0, 9.0, 16.0]


def test_run_chunks_on_an_executor_keeps_what_arrived(tmp_path):
    tasks = [{"i": i, "sleep_s": 0.05 if i < 2 else 3.0} for i in range(5)]
    ckpt = Checkpoint.open(tmp_path, kind="demo", config={}, n_chunks=5)
    stop = StopOnSignals()
    threading.Timer(0.3, stop.request).start()
    pool = ThreadPoolExecutor(max_workers=4)
    t0 = time.monotonic()
    try:
        with pytest.raises(Interrupted) as info:
            run_chunks(_square, tasks, checkpoint=ckpt, executor=pool, stop=stop, poll_s=0.05)
        stopped = time.monotonic() - t0
    finally:
        pool.shutdown(wait=True, cancel_futures=True)  # the running tasks end at their next period
    assert stopped < 1.0 and time.monotonic() - t0 < 1.0  # nobody waits for the 3 s tasks
    assert info.value.kept == 2 and ckpt.finished() == [0, 1]


def test_equal_settings_spelled_differently_resume(tmp_path):
    a = Checkpoint.open(tmp_path, kind="demo", config={"duration_s": 1}, n_chunks=2)
    a.save(0, _payload(0))
    b = Checkpoint.open(tmp_path, kind="demo", config={"duration_s": 1.0}, n_chunks=2, resume=True)
    assert sorted(b.load_finished()) == [0]


# -- a job found as it runs; the command line's resumable job --------------------------------------------
def test_a_chunk_sequence_replays_its_chunks_and_refuses_another_run(tmp_path):
    from pm_mujoco.jobs.checkpoint import ChunkSequence

    calls = []

    def compute(v):
        return lambda: calls.append(v) or {"y": float(v), "big": np.arange(3.0)}

    ckpt = Checkpoint.open(tmp_path, kind="demo", config={}, n_chunks=4)
    seq = ChunkSequence(ckpt, newest_only=("big",), words={"step": ("step", "steps")})
    seq("step", (1.0,), compute(1))
    seq("step", (2.0,), compute(2))
    assert "big" not in ckpt.load(0) and "big" in ckpt.load(1)  # only the newest chunk keeps it
    again = ChunkSequence(Checkpoint.open(tmp_path, kind="demo", config={}, n_chunks=4, resume=True))
    assert again("step", (1.0,), compute(9))["y"] == 1.0 and calls == [1, 2]  # loaded, not computed
    with pytest.raises(CheckpointError, match=r"chunk 1 in .* of another computation"):
        again("step", (3.0,), compute(3))
    seq.stop = StopOnSignals()
    seq.stop.request(signal.SIGINT)
    with pytest.raises(Interrupted) as info:
        seq("step", (3.0,), compute(3))
    assert str(info.value) == f"interrupted by SIGINT: kept 2 computed steps (2 steps) in {tmp_path}"
    assert calls == [1, 2]


def test_a_resumable_job_names_the_flag_and_reports_the_stop(tmp_path, capsys):
    import argparse

    from pm_mujoco.jobs.runner import ResumableJob, Setting

    job = ResumableJob("demo", kind="demo", noun="demo", settings=(Setting("seed", "--seed", "seed", 0),))
    assert job.settings(argparse.Namespace(resume=False, seed=None), tmp_path) == {"seed": 0}
    with pytest.raises(ValueError, match=r"^--resume: no checkpoint to resume in"):
        job.settings(argparse.Namespace(resume=True, seed=None), tmp_path)
    Checkpoint.open(tmp_path, kind="demo", config={"demo": {"seed": 3}, "grid": [1, 2]}, n_chunks=1)
    assert job.settings(argparse.Namespace(resume=True, seed=None), tmp_path) == {"seed": 3}
    for config, words in (
        ({"demo": {"seed": 1}, "grid": [1, 2]}, "was run with --seed 3, not 1;"),
        ({"demo": {"seed": 3}, "grid": [1, 5]}, "was run with a different `grid[1]` (2 there, 5 now);"),
    ):
        with pytest.raises(CheckpointError) as info:
            Checkpoint.open(tmp_path, kind="demo", config=config, n_chunks=1, resume=True)
        assert f"--resume: the demo in {str(tmp_path)!r} {words}" in job.refusal(info.value, tmp_path)
    with pytest.raises(ValueError, match=r"^--resume: the demo in .* was run with --seed 3, not 1;"):
        with job.session(tmp_path, resume=True):
            other = {"demo": {"seed": 1}, "grid": [1, 2]}
            Checkpoint.open(tmp_path, kind="demo", config=other, n_chunks=1, resume=True)
    capsys.readouterr()
    with job.session(tmp_path, resume=True, resume_flags=["--seed", "3"]) as session:
        session.stop.request(signal.SIGTERM)
        session.check()
    assert session.exit_code == 143
    assert capsys.readouterr().err == (
        f"pm-mujoco demo: interrupted by SIGTERM: kept 0 of 0 chunks in {tmp_path}; "
        f"resume with: pm-mujoco demo --out {tmp_path} --resume --seed 3\n"
    )
