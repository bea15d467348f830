"""Benchmark of the simulation paths, in one run on one model and integrator.

Measured (wall time, best of ``repeat``; steps/s count physics steps of all trajectories; the
CPU time of this process is shown too, as steps per CPU-second, which a busy machine
disturbs less than wall time):

(a) ``bare``: a Python loop of single ``mujoco.mj_step`` calls that replays the pressures
    (b) applied, period by period (recorded in an untimed run first), so that (a) and (b)
    simulate the same motion and differ only in the closed loop around it.
(b) ``native``: :func:`pm_mujoco.sim.rollout.run_closed_loop` (NDOBC on the seed's sine), one
    ``duration_s`` run on the native force path (the plant is built beforehand).
(c) ``hook``: the same on the Python hook path.
(d) ``batched``: :func:`pm_mujoco.sim.batch.run_closed_loop_batch`, ``n`` trajectories of the
    same plant (includes compiling it and building the batch).
(e) ``rollout``: open-loop ``mujoco.rollout`` of the same ``n`` trajectories, same model and
    thread count, replaying the pressures (d) applied (recorded in an untimed run first), so
    that (d) and (e) simulate the same motion and differ only in closing the loop. Calls of
    1000 steps into reused output arrays (one call for the whole run would need ~0.5 GB of
    outputs at n = 1000); the controls are built before timing.

(d3) ``batched_realistic``: the rig NDOBC (``preset="rig"``) on the rig profile, batched, on the
    realistic physics profile (:mod:`pm_mujoco.core.physics`: the regulated chamber and the
    hysteresis stepped on arrays between single ``mujoco.batch`` steps), against (d4)
    ``batched_rig``, the same loop on the seed's physics. (The ideal ``100hz`` presets stop on the
    chamber within 0.2 s, so they cannot time it.) Every lane must run to the end: a lane that
    stopped would make the steps per second meaningless, and the bench refuses it.

Also, for information: (d2) the batched loop with ``n`` distinct plants (a Monte Carlo
sample of the +-10 % box, one compiled model each; compile time included) and (e2)
open-loop ``mujoco.batch.Batch.step`` of ``n`` trajectories at constant pressure, one call.

(f) ``threads``: ``threads_runs`` native closed loops (b) one after another, and the same
    runs on a pool of 2 threads; the ratio is the throughput gained by the second thread.

Targets: (b)/(a) <= 1.3, (c)/(b) <= 2.5, (d) at least 85 % of (e)'s steps per second, (d3)
at least 50 % of (d4)'s, and two threads of native closed loops at least 1.5x the throughput
of one. (d), (e), (d3), (d2), (e2) run in interleaved rounds (``batch_repeat`` of them), so that a change
of load hits them alike. Wall times on a shared machine are noisy: the load average is
printed with the results.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mujoco
import numpy as np

__all__ = ["BenchLine", "BenchResult", "add_arguments", "main", "run_benchmark"]

#: Targets of the issue: (b)/(a) <= 1.3, (c)/(b) <= 2.5, (d)/(e) steps/s >= 0.85.
TARGETS = {
    "native/bare": 1.3,
    "hook/native": 2.5,
    "batched/rollout": 0.85,
    "realistic/seed": 0.5,
    "threads/one": 1.5,
}
#: Ratios where higher is better (the others are wall-time ratios, lower is better).
_HIGHER_IS_BETTER = ("batched/rollout", "realistic/seed", "threads/one")


@dataclass
class BenchLine:
    """One measurement: the best wall time of its repetitions, and that run's CPU time."""

    key: str
    label: str
    wall_s: float
    steps: int
    cpu_s: float = math.nan

    @property
    def steps_per_s(self) -> float:
        """Physics steps per wall-clock second."""
        return self.steps / self.wall_s if self.wall_s > 0 else math.nan

    @property
    def steps_per_cpu_s(self) -> float:
        """Physics steps per CPU second of this process (all threads)."""
        return self.steps / self.cpu_s if self.cpu_s > 0 else math.nan


@dataclass
class BenchResult:
    """All measurements of :func:`run_benchmark` and the ratios of the targets."""

    lines: dict[str, BenchLine]
    settings: dict = field(default_factory=dict)

    @property
    def ratios(self) -> dict[str, float]:
        """``native/bare`` and ``hook/native`` (wall-time ratios, lower is better) and
        ``batched/rollout`` (steps-per-second ratio, higher is better)."""
        lines = self.lines
        out = {}
        if "bare" in lines and "native" in lines:
            out["native/bare"] = lines["native"].wall_s / lines["bare"].wall_s
        if "native" in lines and "hook" in lines:
            out["hook/native"] = lines["hook"].wall_s / lines["native"].wall_s
        if "batched" in lines and "rollout" in lines:
            out["batched/rollout"] = lines["batched"].steps_per_s / lines["rollout"].steps_per_s
        if "batched_rig" in lines and "batched_realistic" in lines:
            out["realistic/seed"] = lines["batched_realistic"].steps_per_s / lines["batched_rig"].steps_per_s
        if "threads" in lines and "sequential" in lines:
            out["threads/one"] = lines["threads"].steps_per_s / lines["sequential"].steps_per_s
        return out

    def passed(self) -> dict[str, bool]:
        """Whether each ratio meets its target."""
        out = {}
        for key, value in self.ratios.items():
            target = TARGETS[key]
            out[key] = value >= target if key in _HIGHER_IS_BETTER else value <= target
        return out

    def format(self) -> str:
        """A text report."""
        s = self.settings
        rows = [
            f"pm-mujoco bench: {s.get('integrator')} at {s.get('timestep_s', 0) * 1e3:g} ms, "
            f"{s.get('duration_s'):g} s simulated, n = {s.get('n')}, {s.get('nthread')} thread(s), "
            f"mujoco {s.get('mujoco')}, {s.get('cpu_count')} CPUs, load average {s.get('load_average')}",
            f"{'':5}{'path':<62}{'wall [s]':>10}{'steps/s':>12}{'steps/CPU-s':>13}",
        ]
        for key, line in self.lines.items():
            rows.append(
                f"{'(' + key_letter(key) + ')':<5}{line.label:<62}{line.wall_s:>10.4f}"
                f"{line.steps_per_s:>12.4g}{line.steps_per_cpu_s:>13.4g}"
            )
        passed = self.passed()
        for key, value in self.ratios.items():
            op = ">=" if key in _HIGHER_IS_BETTER else "<="
            verdict = "ok" if passed[key] else "MISSED"
            rows.append(f"ratio {key:<16} {value:7.3f}   (target {op} {TARGETS[key]:g}: {verdict})")
        lines = self.lines
        if "batched" in lines and "rollout" in lines:
            cpu_ratio = lines["batched"].steps_per_cpu_s / lines["rollout"].steps_per_cpu_s
            rows.append(f"      batched/rollout per CPU-second {cpu_ratio:7.3f}   (information: insensitive to load)")
        return "\n".join(rows)

    def to_dict(self) -> dict:
        return {
            "settings": self.settings,
            "lines": {k: {**asdict(v), "steps_per_s": v.steps_per_s} for k, v in self.lines.items()},
            "ratios": self.ratios,
            "passed": self.passed(),
        }


_LETTERS = {
    "bare": "a",
    "native": "b",
    "hook": "c",
    "batched": "d",
    "rollout": "e",
    "batched_realistic": "d3",
    "batched_rig": "d4",
    "batched_distinct": "d2",
    "batch_open_loop": "e2",
    "sequential": "f1",
    "threads": "f2",
}


def _whole(result):
    """``result`` if every lane ran to the end; a lane that stopped makes a step count meaningless."""
    if np.any(result.diverged):
        raise RuntimeError(
            "bench: a lane of the realistic-physics comparison stopped early; its steps per second mean nothing"
        )
    return result


def key_letter(key: str) -> str:
    return _LETTERS.get(key, "?")


def _time(fn: Callable[[], object]) -> tuple[float, float]:
    """(wall, CPU) seconds of one call."""
    c0, t0 = time.process_time(), time.perf_counter()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def _best(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """(wall, CPU) of the fastest of ``repeat`` calls."""
    return min(_time(fn) for _ in range(repeat))


def run_benchmark(
    *,
    n: int = 1000,
    duration_s: float = 10.0,
    nthread: int | None = None,
    repeat: int = 3,
    batch_repeat: int = 1,
    extras: bool = True,
    threads_runs: int = 4,
    log: Callable[[str], object] | None = None,
) -> BenchResult:
    """Run the measurements (a)-(e) and (d3) (and (d2), (e2) with ``extras``); see the module docstring.

    Parameters
    ----------
    n : int
        Trajectories of (d) and (e).
    duration_s : float
        Simulated time of every measurement [s].
    nthread : int, optional
        Threads of (d) and (e); default ``min(2, os.cpu_count())``.
    repeat, batch_repeat : int
        Repetitions of (a)-(c) and of (d)-(e); the best wall time is kept.
    extras : bool
        Also measure (d2) and (e2).
    threads_runs : int
        Native closed loops of (f), run one after another and on 2 threads.
    log : callable, optional
        Called with a line before each measurement.
    """
    from controllers import make_controller
    from pm_mujoco.core.params import COEFFICIENT_NAMES, PlantConfig
    from pm_mujoco.core.references import Sine
    from pm_mujoco.sim.batch import default_nthread, run_closed_loop_batch
    from pm_mujoco.sim.engine import control_substeps
    from pm_mujoco.sim.model import build_model
    from pm_mujoco.sim.plant import Plant
    from pm_mujoco.sim.rollout import run_closed_loop

    say = log or (lambda _msg: None)
    nthread = default_nthread() if nthread is None else int(nthread)
    config = PlantConfig()
    dt = config.timestep_s
    nsteps = round(duration_s / dt)
    nsub = control_substeps(100.0, dt)  # physics steps per control period (the presets run at 100 Hz)
    controller = make_controller("ndobc")
    reference = Sine()
    p_hold = controller.model.holding_pressure_pa(0.0)  # (e2)'s constant pressure
    lines: dict[str, BenchLine] = {}

    # (a) bare mj_step loop replaying the pressures of (b)
    model = build_model(config, "native")
    data = mujoco.MjData(model)
    replay = run_closed_loop(controller, reference, config, duration_s=duration_s).pressure_pa[:-1].tolist()

    def bare() -> None:
        mujoco.mj_resetData(model, data)
        step = mujoco.mj_step
        ctrl = data.ctrl
        for p in replay:
            ctrl[0] = p
            for _ in range(nsub):
                step(model, data)

    say("(a) bare mj_step loop, replaying (b)'s pressures")
    wall, cpu = _best(bare, repeat)
    lines["bare"] = BenchLine("bare", "bare mj_step loop, replaying (b)'s pressures", wall, nsteps, cpu)

    # (b), (c) our single rollouts
    for key, backend in (("native", "native"), ("hook", "hook")):
        plant = Plant(config, backend=backend)
        say(f"({key_letter(key)}) run_closed_loop on the {backend} path")
        wall, cpu = _best(
            lambda plant=plant: run_closed_loop(controller, reference, plant=plant, duration_s=duration_s),
            repeat,
        )
        lines[key] = BenchLine(key, f"run_closed_loop, NDOBC on the sine, {backend} path", wall, nsteps, cpu)

    # (f) native closed loops one after another, and on 2 threads
    from concurrent.futures import ThreadPoolExecutor

    runs = [(make_controller("ndobc"), Plant(config, "native")) for _ in range(threads_runs)]

    def one(run) -> None:
        run_closed_loop(run[0], reference, plant=run[1], duration_s=duration_s)

    def sequential() -> None:
        for run in runs:
            one(run)

    def threaded() -> None:
        with ThreadPoolExecutor(2) as pool:
            list(pool.map(one, runs))

    for key, label, fn in (
        ("sequential", f"{threads_runs} native closed loops, one thread", sequential),
        ("threads", f"the same {threads_runs} closed loops on 2 threads", threaded),
    ):
        say(f"({key_letter(key)}) {label}")
        wall, cpu = _best(fn, repeat)
        lines[key] = BenchLine(key, label, wall, threads_runs * nsteps, cpu)

    from pm_mujoco.core.rig_profile import RIG

    rig_controller = make_controller("ndobc", preset="rig", rig=RIG)

    def rig_run(physics: str):
        return run_closed_loop_batch(
            rig_controller, reference, config, n=n, duration_s=duration_s, nthread=nthread, rig=RIG, physics=physics
        )

    # (d), (e) [and (d2), (e2)]: interleaved rounds, so that load changes hit all alike
    say(f"(d) recording the pressures of the batched loop for (e), n = {n}")
    recorded = run_closed_loop_batch(controller, reference, config, n=n, duration_s=duration_s, nthread=nthread)
    controls = _replay_controls(recorded.pressure_pa[:, :-1], nsub)
    del recorded
    big: dict[str, tuple[str, Callable[[], object]]] = {
        "batched": (
            f"run_closed_loop_batch, n = {n}, same plant",
            lambda: run_closed_loop_batch(controller, reference, config, n=n, duration_s=duration_s, nthread=nthread),
        ),
        "rollout": (
            f"open-loop mujoco.rollout of (d)'s pressures, n = {n}, {nthread} thr.",
            lambda: _open_loop_rollout(model, controls, nthread),
        ),
        "batched_realistic": (
            f"run_closed_loop_batch, n = {n}, rig NDOBC on the rig profile, realistic physics",
            lambda: _whole(rig_run("realistic")),
        ),
        "batched_rig": (
            f"run_closed_loop_batch, n = {n}, rig NDOBC on the rig profile, seed physics",
            lambda: _whole(rig_run("seed")),
        ),
    }
    if extras:
        rng = np.random.default_rng(0)
        scales = rng.uniform(0.9, 1.1, size=(n, 6))
        plants = [
            config.replace(muscle=config.muscle.scaled(**dict(zip(COEFFICIENT_NAMES, map(float, row), strict=True))))
            for row in scales
        ]
        big["batched_distinct"] = (
            f"run_closed_loop_batch, n = {n} distinct plants (+ compile)",
            lambda: run_closed_loop_batch(controller, reference, plants, duration_s=duration_s, nthread=nthread),
        )
        big["batch_open_loop"] = (
            f"open-loop mujoco.batch.Batch.step, const. pressure, n = {n}",
            lambda: _open_loop_batch(model, n, nsteps, nthread, p_hold),
        )
    best: dict[str, tuple[float, float]] = {}
    for r in range(batch_repeat):
        for key, (label, fn) in big.items():
            say(f"({key_letter(key)}) {label} [round {r + 1}/{batch_repeat}]")
            best[key] = min(best.get(key, (math.inf, math.nan)), _time(fn))
    for key, (label, _fn) in big.items():
        lines[key] = BenchLine(key, label, best[key][0], n * nsteps, best[key][1])

    try:
        load = tuple(round(v, 2) for v in os.getloadavg())
    except OSError:  # pragma: no cover - not on every platform
        load = None
    settings = {
        "n": n,
        "duration_s": duration_s,
        "nthread": nthread,
        "repeat": repeat,
        "batch_repeat": batch_repeat,
        "timestep_s": dt,
        "integrator": config.integrator,
        "mujoco": mujoco.__version__,
        "cpu_count": os.cpu_count(),
        "load_average": load,
    }
    return BenchResult(lines, settings)


def _replay_controls(pressures: np.ndarray, nsub: int, chunk_periods: int = 100) -> list[np.ndarray]:
    """Per-step open-loop controls ``(n, steps, 1)`` of the held ``pressures`` ``(n, periods)``,
    cut into C-contiguous chunks of ``chunk_periods`` periods (built before timing)."""
    chunks = []
    for k0 in range(0, pressures.shape[1], chunk_periods):
        block = pressures[:, k0 : k0 + chunk_periods]
        chunks.append(np.ascontiguousarray(np.repeat(block, nsub, axis=1)[:, :, None]))
    return chunks


def _open_loop_rollout(model, controls: list[np.ndarray], nthread: int) -> None:
    """Open-loop ``mujoco.rollout`` of ``controls`` from rest at x = 0, chained chunk by chunk."""
    from mujoco import rollout

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    n = controls[0].shape[0]
    datas = [mujoco.MjData(model) for _ in range(max(1, nthread))]
    nstate = mujoco.mj_stateSize(model, spec)
    state0 = np.empty((n, nstate))
    mujoco.mj_getState(model, datas[0], state0[0], spec)
    state0[:] = state0[0]
    outputs = {}
    with rollout.Rollout(nthread=nthread if nthread > 1 else 0) as pool:
        for control in controls:
            steps = control.shape[1]
            if steps not in outputs:
                outputs[steps] = (np.empty((n, steps, nstate)), np.empty((n, steps, model.nsensordata)))
            state, sensordata = outputs[steps]
            pool.rollout(model, datas, state0, control, state=state, sensordata=sensordata)
            state0 = state[:, -1].copy()


def _open_loop_batch(model, n: int, nsteps: int, nthread: int, pressure_pa: float) -> None:
    from mujoco import batch as mj_batch

    b = mj_batch.Batch(model, n, nthread=nthread)
    b.bind("ctrl")[:, 0] = pressure_pa
    b.step(nstep=nsteps)


# -- command line ---------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The benchmark's options (shared by ``pm-mujoco bench`` and ``scripts/bench.py``)."""
    parser.add_argument("--n", type=int, default=1000, help="trajectories of (d) and (e) (default 1000)")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s] (default 10)")
    parser.add_argument("--nthread", type=int, default=None, help="threads of (d), (e) (default min(2, CPUs))")
    parser.add_argument("--repeat", type=int, default=3, help="repetitions of (a)-(c), best kept (default 3)")
    parser.add_argument("--batch-repeat", type=int, default=1, help="repetitions of (d)-(e) (default 1)")
    parser.add_argument("--no-extras", action="store_true", help="skip (d2) distinct plants and (e2) Batch.step")
    parser.add_argument("--json", type=Path, default=None, help="also write the results as JSON here")


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def run_from_args(args: argparse.Namespace) -> int:
    """Run with parsed options; print the report; exit code 0.

    Raises
    ------
    ValueError
        Bad options, or a ``--json`` path that cannot be written (checked before running).
    """
    for name in ("n", "repeat", "batch_repeat"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')}: must be >= 1, got {getattr(args, name)}")
    if not (math.isfinite(args.duration) and 0.01 <= args.duration <= 1000.0):
        raise ValueError(f"--duration: must be in [0.01, 1000] s, got {args.duration}")
    if args.nthread is not None and args.nthread < 1:
        raise ValueError(f"--nthread: must be >= 1, got {args.nthread}")
    if args.json is not None:  # fail now, not after minutes of benchmarking
        try:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            with args.json.open("a"):
                pass
        except OSError as exc:
            raise ValueError(f"--json {str(args.json)!r}: cannot write ({exc.strerror or exc})") from None
    result = run_benchmark(
        n=args.n,
        duration_s=args.duration,
        nthread=args.nthread,
        repeat=args.repeat,
        batch_repeat=args.batch_repeat,
        extras=not args.no_extras,
        log=lambda msg: print(msg, file=sys.stderr, flush=True),
    )
    print(result.format())
    if args.json is not None:
        args.json.write_text(json.dumps(_json_safe(result.to_dict()), indent=1, allow_nan=False) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``scripts/bench.py``."""
    parser = argparse.ArgumentParser(prog="bench", description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_from_args(args)
    except ValueError as exc:
        print(f"bench: error: {exc}", file=sys.stderr)
        return 2
