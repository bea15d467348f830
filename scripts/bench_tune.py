"""Time ``pm-mujoco tune`` per controller, loop and model, and check that a tune repeats to the byte.

Usage::

    python scripts/bench_tune.py                    # the table (about 10 min on 2 idle cores)
    python scripts/bench_tune.py --seeds 1          # set C and one identified muscle
    python scripts/bench_tune.py --no-rig           # the ideal loop only
    python scripts/bench_tune.py --repeat-check     # one tune twice: is gains.json byte-identical?

Each row runs ``pm-mujoco tune`` in a subprocess (the command as a user runs it, the method its
default: :func:`pm_mujoco.jobs.tune.default_method`) with a fresh ``--out`` in a temporary
folder. On set C: ndobc, pid, pid-plain and adrc in the ideal loop, and ndobc and pid with
``--rig``, without and with ``--friction-comp`` (the +-10 % box). Then for each seed the path of
tests/test_tune_acceptance.py: a muscle with every coefficient independently 0.8-1.2 x set C's
(:func:`pm_mujoco.core.params.seeded_muscle`), a 30 s ``pm-mujoco excite`` log of it, ``pm-mujoco
identify`` (whose intervals give tune its box, at least +-2 %), and on the fitted file ndobc and
pid in the ideal loop and with ``--rig --friction-comp`` (the test's tunes) and pid-plain and adrc
in the ideal loop; the excite and identify row gives their time together. The table gives the exit
code (0 meets the margin, 3 best effort), the wall and CPU time [s] (the CPU time of the
subprocess, user + system, less sensitive to a shared machine's load) and the verdict of
``gains.json``. Times depend on the machine and its load: the script prints, it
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
#: The rows on set C: (controller, extra tune arguments).
SET_C_ROWS = (
    ("ndobc", ()),
    ("pid", ()),
    ("pid-plain", ()),
    ("adrc", ()),
    ("ndobc", ("--rig",)),
    ("pid", ("--rig",)),
    ("ndobc", ("--rig", "--friction-comp")),
    ("pid", ("--rig", "--friction-comp")),
)
#: The rows on an identified muscle: tests/test_tune_acceptance.py's tunes, and pid-plain and adrc.
IDENTIFIED_ROWS = (
    ("ndobc", ()),
    ("pid", ()),
    ("pid-plain", ()),
    ("adrc", ()),
    ("ndobc", ("--rig", "--friction-comp")),
    ("pid", ("--rig", "--friction-comp")),
)


def _tune(controller: str, model: str, out: Path, extra: tuple[str, ...] = ()) -> tuple[int, float, float, str]:
    """One ``pm-mujoco tune``: (exit code, wall time [s], CPU time [s], verdict or the last stderr line)."""
    done, wall, cpu = _run(
        ["tune", "--controller", controller, "--model", model, *extra, "--no-progress", "--out", str(out)]
    )
    gains = out / "gains.json"
    if gains.exists():
        verdict = json.loads(gains.read_text())["verdict"]
    else:
        lines = done.stderr.strip().splitlines()
        verdict = lines[-1] if lines else "no gains.json"
    return done.returncode, wall, cpu, verdict


def _run(args: list[str]) -> tuple[subprocess.CompletedProcess, float, float]:
    """``python -m pm_mujoco ARGS`` on this checkout: (the finished process, wall time [s], CPU time [s])."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    t0, cpu0 = time.perf_counter(), _children_cpu_s()
    done = subprocess.run(
        [sys.executable, "-m", "pm_mujoco", *args], capture_output=True, text=True, env=env, check=False
    )
    return done, time.perf_counter() - t0, _children_cpu_s() - cpu0


def _children_cpu_s() -> float:
    """User + system CPU time of the finished child processes [s]."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _identified_file(folder: Path, seed: int) -> tuple[Path, float, float]:
    """Seeded muscle ``seed`` excited for 30 s and identified: (fit/muscle.json, wall [s], CPU [s] of both)."""
    from pm_mujoco.core.muscle_files import save_muscle
    from pm_mujoco.core.params import seeded_muscle

    true_file = save_muscle(folder / "true.json", seeded_muscle(seed), name=f"seeded muscle {seed}")
    log, fit = folder / "rig.csv", folder / "fit"
    wall = cpu = 0.0
    for args in (
        ["excite", "--out", str(log), "--plant", str(true_file), "--duration", "30"],
        ["identify", str(log), "--out", str(fit)],
    ):
        done, w, c = _run(args)
        if done.returncode != 0:
            raise SystemExit(f"{args[0]} failed for seed {seed}: {done.stderr.strip()}")
        wall, cpu = wall + w, cpu + c
    return fit / "muscle.json", wall, cpu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--seeds", type=int, nargs="*", default=[1, 2, 3], help="seeds of the identified muscles (default 1 2 3)"
    )
    parser.add_argument("--no-rig", action="store_true", help="leave out the --rig rows")
    parser.add_argument(
        "--repeat-check", action="store_true", help="run one tune (ndobc on set C) twice and compare gains.json"
    )
    parser.add_argument("--controller", default="ndobc", help="the --repeat-check's controller (default ndobc)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_tune_") as tmp:
        root = Path(tmp)
        if args.repeat_check:
            results = [_tune(args.controller, "C", root / name) for name in ("a", "b")]
            same = (root / "a" / "gains.json").read_bytes() == (root / "b" / "gains.json").read_bytes()
            for name, (code, wall, cpu, verdict) in zip("ab", results, strict=True):
                print(f"run {name}: exit {code}, {wall:.1f} s wall, {cpu:.1f} s CPU, {verdict}")
            print(f"gains.json byte-identical: {'yes' if same else 'NO'}")
            return 0 if same else 1
        print("| controller | loop | model | exit code | wall time [s] | CPU time [s] | verdict |")
        print("|---|---|---|---|---|---|---|")

        def rows(label: str, model: str, table) -> None:
            for i, (controller, extra) in enumerate(table):
                if "--rig" in extra and args.no_rig:
                    continue
                code, wall, cpu, verdict = _tune(controller, model, root / f"{label.replace(' ', '_')}_{i}", extra)
                loop = " ".join(a.removeprefix("--") for a in extra) or "ideal"
                print(f"| {controller} | {loop} | {label} | {code} | {wall:.1f} | {cpu:.1f} | {verdict} |", flush=True)

        rows("C", "C", SET_C_ROWS)
        for seed in args.seeds:
            folder = root / f"seeded_{seed}"
            folder.mkdir()
            fit, wall, cpu = _identified_file(folder, seed)
            print(
                f"| (excite 30 s + identify) | ideal | seeded {seed} | 0 | {wall:.1f} | {cpu:.1f} | fitted |",
                flush=True,
            )
            rows(f"seeded {seed}, identified", str(fit), IDENTIFIED_ROWS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
