"""Faults in the closed loop: divergence, exceptions inside the force hook, threads.

tests/test_plant.py covers the plant alone (MuJoCo's silent reset, repeated divergences, the
hook's scoping and an exception inside it under ``Plant.step``). Here the same faults are
raised *inside* :func:`pm_mujoco.sim.rollout.run_closed_loop` (also with
``on_divergence="return"``, which must truncate cleanly and never swallow other exceptions),
and threads: native plants run side by side, while a hook plant steps other MuJoCo work in
another thread is refused (the hook path is single-threaded). (That the batched, threaded loop refuses
the hook backend is tests/test_batch.py::test_refuses_hook_backend.)
"""

from __future__ import annotations

import contextlib
import math
import threading

import mujoco
import numpy as np
import pytest

from controllers import Controller
from controllers.presets import make_controller
from pm_mujoco.core.errors import DivergenceError
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.sim.model import build_model
from pm_mujoco.sim.plant import Plant
from pm_mujoco.sim.rollout import run_closed_loop


@pytest.fixture(autouse=True)
def _clean_process(monkeypatch, tmp_path):
    """No control callback before or after; MuJoCo's warning log goes to a temp directory."""
    monkeypatch.chdir(tmp_path)
    assert mujoco.get_mjcb_control() is None
    yield
    installed = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(None)
    assert installed is None, "a test left a global control callback installed"


def _sine_run(backend: str = "native", plant: str = "C", duration_s: float = 1.0, **kw):
    config = PlantConfig(muscle=muscle_set(plant))
    return run_closed_loop(make_controller("ndobc"), Sine(), config, backend=backend, duration_s=duration_s, **kw)


def _same(a, b) -> bool:
    return all(
        np.array_equal(getattr(a, n), getattr(b, n), equal_nan=True)
        for n in ("t_s", "x_m", "xd_m_per_s", "pressure_cmd_pa", "pressure_pa", "disturbance_estimate_n")
    )


# -- divergence --------------------------------------------------------------------------------
def test_unstable_loop_raises_divergence_error_with_time_and_state():
    """The seed's gains at 100 Hz (docs/design.md, "The 100 Hz finding"): the safety stop, never NaN results."""
    reference = _sine_run()
    ctrl = make_controller("ndobc", preset="paper")
    end_stop = r"diverged at t=\d+\.\d{3} s: end stop: the mass reached an end stop"
    with pytest.raises(DivergenceError, match=end_stop) as info:
        run_closed_loop(ctrl, Step(), duration_s=2.0)
    err = info.value
    assert 0.0 < err.time_s < 1.0
    assert math.isfinite(err.x_m) and math.isfinite(err.xd_m_per_s)
    assert err.x_m <= -0.0095 or err.x_m >= 0.0495  # at an end stop (0.5 mm margin)
    assert f"x={err.x_m * 1e3:.3f} mm" in str(err)

    traj = run_closed_loop(ctrl, Step(), duration_s=2.0, on_divergence="return")
    assert traj.diverged and traj.divergence == str(err) and traj.divergence_time_s == err.time_s
    assert 0 < traj.t_s.size < 201 and traj.t_s[-1] < err.time_s
    for name in ("x_m", "xd_m_per_s", "pressure_cmd_pa", "pressure_pa", "muscle_force_n"):
        assert np.all(np.isfinite(getattr(traj, name))), name
    # The process keeps working: the next run equals one made before the failure.
    assert _same(_sine_run(), reference)


class _Saboteur(Controller):
    """Wraps a controller and corrupts the plant's velocity at one sample (a forced blow-up)."""

    def __init__(self, inner: Controller, plant: Plant, at_sample: int, value: float) -> None:
        super().__init__(dt_s=inner.dt_s, name="saboteur")
        self.inner, self.plant, self.at_sample, self.value = inner, plant, at_sample, value
        self.k = 0

    def reset(self) -> None:
        super().reset()
        self.inner.reset()
        self.k = 0

    def compute(self, t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2) -> float:
        p = self.inner.compute(t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2)
        if self.k == self.at_sample:
            self.plant.data.qvel[0] = self.value
        self.k += 1
        return self._finish(p)


@pytest.mark.parametrize("backend", ["native", "hook"])
@pytest.mark.parametrize("value", [1e30, math.nan], ids=["huge", "nan"])
def test_numerical_blow_up_mid_run_is_reported_not_silently_reset(backend, value):
    plant = Plant(PlantConfig(), backend)
    saboteur = _Saboteur(make_controller("ndobc"), plant, at_sample=50, value=value)
    kind = "non-finite state" if math.isnan(value) else "MuJoCo instability"
    with pytest.raises(DivergenceError, match=kind) as info:
        run_closed_loop(saboteur, Sine(), plant=plant, duration_s=1.0)
    err = info.value
    assert err.kind == kind
    assert err.time_s == pytest.approx(0.5, abs=1e-12)
    assert err.xd_m_per_s == value or (math.isnan(value) and math.isnan(err.xd_m_per_s))
    assert math.isfinite(err.x_m) and err.x_m > 0.001  # the last state, not MuJoCo's reset (x = 0)

    traj = run_closed_loop(saboteur, Sine(), plant=plant, duration_s=1.0, on_divergence="return")
    assert traj.diverged and traj.t_s.size == 51 and traj.t_s[-1] == pytest.approx(0.5)
    assert np.all(np.diff(traj.t_s) > 0)  # no restart at t = 0 appended after the reset
    assert np.all(np.isfinite(traj.x_m)) and np.all(traj.x_m[10:] > 0.001)
    # The same plant, reset by the next run, gives the clean run bit for bit.
    assert _same(run_closed_loop(make_controller("ndobc"), Sine(), plant=plant, duration_s=1.0), _sine_run(backend))


# -- an exception inside the force hook --------------------------------------------------------
class _Boom(Exception):
    pass


@pytest.mark.parametrize("on_divergence", ["raise", "return"])
def test_exception_in_hook_reaches_the_caller_of_run_closed_loop(monkeypatch, on_divergence):
    reference = _sine_run("hook")
    plant = Plant(PlantConfig(), "hook")
    force = plant._hook._force
    calls = {"n": 0}

    def flaky(mode):
        calls["n"] += 1
        if calls["n"] == 2000:  # mid-run, inside an RK4 stage of mj_step
            raise _Boom("force law failed")
        return force(mode)

    monkeypatch.setattr(plant._hook, "_force", flaky)
    with pytest.raises(_Boom, match="force law failed"):
        run_closed_loop(make_controller("ndobc"), Sine(), plant=plant, duration_s=1.0, on_divergence=on_divergence)
    assert calls["n"] == 2000
    assert mujoco.get_mjcb_control() is None
    assert build_model(PlantConfig(), "hook").nu == 1  # compiling would fail with a callback left
    assert _same(_sine_run("hook"), reference)  # a fresh run in the same process
    monkeypatch.undo()
    assert _same(run_closed_loop(make_controller("ndobc"), Sine(), plant=plant, duration_s=1.0), reference)


# -- threads -----------------------------------------------------------------------------------
def _in_threads(*jobs):
    """Run the callables concurrently; return their results (or the exception each raised)."""
    results: list = [None] * len(jobs)
    barrier = threading.Barrier(len(jobs))

    def work(i, job):
        barrier.wait()
        try:
            results[i] = job()
        except Exception as exc:  # reported to the test, which fails on it
            results[i] = exc

    threads = [threading.Thread(target=work, args=(i, job)) for i, job in enumerate(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    return results


def _run_on(plant: Plant, duration_s: float = 2.0):
    return run_closed_loop(make_controller("ndobc"), Sine(), plant=plant, duration_s=duration_s)


def _plants(*specs: tuple[str, str]) -> list[Plant]:
    """Plants built here, in the main thread."""
    return [Plant(PlantConfig(muscle=muscle_set(s)), backend) for backend, s in specs]


def test_native_plants_in_two_threads_equal_sequential_runs():
    specs = (("native", "C1"), ("native", "C2"))
    seq = [_run_on(p) for p in _plants(*specs)]
    assert not np.array_equal(seq[0].x_m, seq[1].x_m)
    a, b = _plants(*specs)
    got = _in_threads(lambda: _run_on(a), lambda: _run_on(b))
    for result, expected in zip(got, seq, strict=True):
        assert not isinstance(result, Exception), repr(result)
        assert _same(result, expected)


@contextlib.contextmanager
def _hook_run_paused_in_a_thread():
    """A hook plant's closed loop in another thread, paused inside its hook (mid ``mj_step``) for the block.

    On leaving, the run resumes; it must equal the same run alone, bit for bit.
    """
    plant = Plant(PlantConfig(), "hook")
    expected = _run_on(Plant(PlantConfig(), "hook"))
    force = plant._hook._force
    inside, resume = threading.Event(), threading.Event()
    calls = {"n": 0}

    def paused(mode):
        calls["n"] += 1
        if calls["n"] == 1000:
            inside.set()
            resume.wait(60)
        return force(mode)

    plant._hook._force = paused
    out: list = [None]

    def work():
        try:
            out[0] = _run_on(plant)
        except Exception as exc:  # reported below
            out[0] = exc

    thread = threading.Thread(target=work)
    thread.start()
    try:
        assert inside.wait(60), "the hook run never reached its pause"
        assert mujoco.get_mjcb_control() is plant._hook
        yield
    finally:
        resume.set()
        thread.join(120)
    assert not isinstance(out[0], Exception), repr(out[0])
    assert _same(out[0], expected)
    assert mujoco.get_mjcb_control() is None


def _second_thread_work():
    """``name -> (prepare, work)``: MuJoCo work tried while a hook plant steps in another thread."""
    from pm_mujoco.envs import suite
    from pm_mujoco.sim.batch import run_closed_loop_batch

    def env_step():
        env = suite.load("sine", {"random": 0})
        env.reset()
        return lambda: env.step([2.0e5])

    def plant_step(backend):
        plant = Plant(PlantConfig(), backend)
        return lambda: plant.step(1)

    return {
        "hook plant": (lambda: plant_step("hook"), "a hook plant cannot step"),
        "native plant": (lambda: plant_step("native"), "needs no control callback"),
        "compile": (lambda: lambda: build_model(PlantConfig()), "needs no control callback"),
        "batched loop": (
            lambda: lambda: run_closed_loop_batch(make_controller("ndobc"), Sine(), n=2, duration_s=0.1),
            "needs no control callback",
        ),
        "native suite environment": (env_step, "needs no control callback"),
    }


@pytest.mark.parametrize("name", list(_second_thread_work()))
def test_work_in_a_second_thread_is_refused_while_a_hook_plant_steps(name):
    """The hook path is single-threaded: while a hook plant steps (its callback is the process's), other
    MuJoCo work in another thread is refused with an error naming the native path, and the hook run
    is unharmed; once the hook plant is done the same work runs."""
    from pm_mujoco.sim.hook import HookThreadError

    prepare, message = _second_thread_work()[name]
    work = prepare()
    with _hook_run_paused_in_a_thread(), pytest.raises(HookThreadError, match=f"{message}.*backend='native'"):
        work()
    prepare()()  # after the hook run: no error
    assert mujoco.get_mjcb_control() is None
