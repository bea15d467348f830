"""Time ``pm-mujoco tune`` per controller, loop and model, and check that a tune repeats to the byte.

Usage::

    python scripts/bench_tune.py                    # the table (about 10-20 min on 2 shared cores)
    python scripts/bench_tune.py --no-rig           # the ideal loop only (the design's rows)
    python scripts/bench_tune.py --repeat-check     # one tune twice: is gains.json byte-identical?

Each row runs ``pm-mujoco tune`` in a subprocess (the command as a user runs it, the method its
default: :func:`pm_mujoco.jobs.tune.default_method`) with a fresh ``--out`` in a temporary
folder, for ndobc, pid, pid-plain and adrc in the ideal loop and ndobc and pid with ``--rig``,
on set C and on a seeded muscle (:func:`pm_mujoco.core.params.seeded_muscle`: every coefficient
independently 0.8-1.2 x set C's, written with :func:`pm_mujoco.core.muscle_files.save_muscle`).
The table gives the exit code (0 meets the margin, 3 best effort), the wall and CPU time [s]
(the CPU time of the subprocess, user + system, less sensitive to a shared machine's load) and
the verdict of ``gains.json``. Times depend on the machine and its load: the script prints, it
asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # this checkout's pm_mujoco, here and in the subprocesses (PYTHONPATH)
    sys.path.insert(0, str(ROOT))
#: The rows: (controller, rig?).
ROWS = (
    ("ndobc", False),
    ("pid", False),
    ("pid-plain", False),
    ("adrc", False),
    ("ndobc", True),
    ("pid", True),
)


def _tune(
    controller: str, rig: bool, model: str, out: Path, extra: tuple[str, ...] = ()
) -> tuple[int, float, float, str]:
    """One ``pm-mujoco tune``: (exit code, wall time [s], CPU time [s], verdict or the last stderr line)."""
    argv = [sys.executable, "-m", "pm_mujoco", "tune", "--controller", controller, "--model", model]
    argv += [*(["--rig"] if rig else []), *extra, "--no-progress", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    t0, cpu0 = time.perf_counter(), _children_cpu_s()
    done = subprocess.run(argv, capture_output=True, text=True, env=env, check=False)
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
    gains = out / "gains.json"
    if gains.exists():
        verdict = json.loads(gains.read_text())["verdict"]
    else:
        lines = done.stderr.strip().splitlines()
        verdict = lines[-1] if lines else "no gains.json"
    return done.returncode, wall, cpu, verdict


def _children_cpu_s() -> float:
    """User + system CPU time of the finished child processes [s]."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _seeded_file(folder: Path, seed: int) -> Path:
    from pm_mujoco.core.muscle_files import save_muscle
    from pm_mujoco.core.params import seeded_muscle

    return save_muscle(folder / f"seeded_{seed}.json", seeded_muscle(seed), name=f"seeded muscle {seed}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1, help="seed of the muscle file's muscle (default 1)")
    parser.add_argument("--no-rig", action="store_true", help="leave out the --rig rows")
    parser.add_argument(
        "--repeat-check", action="store_true", help="run one tune (ndobc on set C) twice and compare gains.json"
    )
    parser.add_argument("--controller", default="ndobc", help="the --repeat-check's controller (default ndobc)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_tune_") as tmp:
        root = Path(tmp)
        if args.repeat_check:
            results = [_tune(args.controller, False, "C", root / name) for name in ("a", "b")]
            same = (root / "a" / "gains.json").read_bytes() == (root / "b" / "gains.json").read_bytes()
            for name, (code, wall, cpu, verdict) in zip("ab", results, strict=True):
                print(f"run {name}: exit {code}, {wall:.1f} s wall, {cpu:.1f} s CPU, {verdict}")
            print(f"gains.json byte-identical: {'yes' if same else 'NO'}")
            return 0 if same else 1
        muscle = _seeded_file(root, args.seed)
        models = (("C", "C"), (f"seeded {args.seed}", str(muscle)))
        print("| controller | loop | model | exit code | wall time [s] | CPU time [s] | verdict |")
        print("|---|---|---|---|---|---|---|")
        for label, model in models:
            for i, (controller, rig) in enumerate(ROWS):
                if rig and args.no_rig:
                    continue
                out = root / f"{label.replace(' ', '_')}_{i}"
                code, wall, cpu, verdict = _tune(controller, rig, model, out)
                loop = "rig" if rig else "ideal"
                print(f"| {controller} | {loop} | {label} | {code} | {wall:.1f} | {cpu:.1f} | {verdict} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
