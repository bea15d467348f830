"""Seeded muscles, excite -> identify -> tune (design) -> tracked on the true muscle: the numbers.

Usage::

    python scripts/tune_seeded.py            # seeds 1, 2, 3 (about 1-2 min of CPU per muscle)
    python scripts/tune_seeded.py 4 5 --rig  # other seeds; also tune --rig (the search, minutes)

The path of ``tests/test_tune_acceptance.py`` (which runs seeds 1, 2 and 3, ideal and rig), with
every number printed: per muscle the identified coefficients over the true
ones, the tuning box per coefficient (from ``ci95_relative``), and per controller the exit code,
the design's knobs and margin, and the tuned gains' sine RMS on the true muscle in the ideal
loop. The commands run in this process (``pm_mujoco.cli.main``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: The acceptance bounds of tests/test_tune_acceptance.py [mm].
RMS_BOUNDS_MM = {"ndobc": 0.03, "pid": 0.05}


def _quiet(argv: list[str]) -> tuple[int, str]:
    """``pm-mujoco ARGV`` in this process: (exit code, stdout)."""
    from pm_mujoco.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(argv)
    return code, out.getvalue()


def true_rms_mm(kind: str, gains_path: Path, truth) -> tuple[float, bool]:
    """The tuned gains (with the identified model) on the true muscle: sine RMS [mm] and safety stop."""
    from controllers.presets import make_controller
    from pm_mujoco.core.params import PlantConfig
    from pm_mujoco.core.references import Sine
    from pm_mujoco.design.gains_file import load_gains
    from pm_mujoco.sim.rollout import run_closed_loop

    tuned = load_gains(gains_path)
    controller = make_controller(kind, model=tuned.model, gains=tuned.gains, control_rate_hz=tuned.control_rate_hz)
    run = run_closed_loop(
        controller, Sine(), PlantConfig(muscle=truth), control_rate_hz=tuned.control_rate_hz, on_divergence="return"
    )
    return run.metrics().rms_mm, bool(run.diverged)


def main(argv: list[str] | None = None) -> int:
    from pm_mujoco.core.muscle_files import save_muscle
    from pm_mujoco.core.params import COEFFICIENT_NAMES, seeded_muscle

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seeds", type=int, nargs="*", default=[1, 2, 3])
    parser.add_argument("--rig", action="store_true", help="also tune --rig (ndobc, pid)")
    args = parser.parse_args(argv)
    failed = 0
    with tempfile.TemporaryDirectory(prefix="tune_seeded_") as tmp:
        for seed in args.seeds:
            root = Path(tmp) / f"seed_{seed}"
            root.mkdir()
            truth = seeded_muscle(seed)
            true_file = save_muscle(root / "true.json", truth, name=f"seeded muscle {seed}")
            t0 = time.process_time()
            _quiet(["excite", "--out", str(root / "rig.csv"), "--plant", str(true_file), "--duration", "30"])
            _quiet(["identify", str(root / "rig.csv"), "--out", str(root / "fit")])
            fit = json.loads((root / "fit" / "muscle.json").read_text())
            print(f"## seed {seed} (excite + identify {time.process_time() - t0:.1f} s CPU)")
            print("| | " + " | ".join(COEFFICIENT_NAMES) + " |")
            print("|---|" + "---|" * len(COEFFICIENT_NAMES))
            print("| true / C | " + " | ".join(f"{getattr(truth, n) / _c(n):.3f}" for n in COEFFICIENT_NAMES) + " |")
            print("| fit / true | " + " | ".join(f"{fit[n] / getattr(truth, n):.3f}" for n in COEFFICIENT_NAMES) + " |")
            print(
                "| ci95 [%] | " + " | ".join(f"{fit['ci95_relative'][n] * 100:.3g}" for n in COEFFICIENT_NAMES) + " |"
            )
            rows = []
            for kind in ("ndobc", "pid"):
                for rig in [False, True] if args.rig else [False]:
                    out = root / f"tune_{kind}{'_rig' if rig else ''}"
                    t0 = time.process_time()
                    code, _ = _quiet(
                        ["tune", "--controller", kind, "--model", str(root / "fit" / "muscle.json")]
                        + (["--rig"] if rig else [])
                        + ["--no-progress", "--out", str(out)]
                    )
                    cpu = time.process_time() - t0
                    doc = json.loads((out / "gains.json").read_text())
                    if rig:
                        rows.append(f"| {kind} | rig | {code} | {cpu:.1f} | {doc['verdict']} | | | |")
                        continue
                    tuning = doc["tuning"]
                    rms, stopped = true_rms_mm(kind, out / "gains.json", truth)
                    ok = code == 0 and not stopped and rms <= RMS_BOUNDS_MM[kind]
                    failed += not ok
                    gains = ", ".join(f"{n}={v:.4g}" for n, v in doc["gains"].items())
                    rows.append(
                        f"| {kind} | ideal | {code} | {cpu:.1f} | {doc['verdict']}, radius "
                        f"{tuning['worst_corner_radius']:.4f} (limit {doc['radius_limit']}) | {gains} | "
                        f"{'stopped' if stopped else f'{rms:.4f}'} | {'ok' if ok else 'FAILS'} |"
                    )
                    if kind == "ndobc":
                        box = tuning["box"]["relative_half_width"]
                        print("| box [%] | " + " | ".join(f"{box[n] * 100:.3g}" for n in COEFFICIENT_NAMES) + " |")
            print()
            print("| controller | loop | exit | CPU [s] | verdict | gains | true-muscle sine RMS [mm] | bound |")
            print("|---|---|---|---|---|---|---|---|")
            print("\n".join(rows) + "\n", flush=True)
    return 1 if failed else 0


def _c(name: str) -> float:
    from pm_mujoco.core.params import muscle_set

    return getattr(muscle_set("C"), name)


if __name__ == "__main__":
    sys.exit(main())
