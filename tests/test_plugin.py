"""Plug-in controllers (controllers.plugin): loading, the factory's keywords, errors, lanes."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from controllers import Controller
from controllers.plugin import PluginError, has_law, is_plugin_spec, load_factory, make_plugin
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.references import Sine
from pm_mujoco.sim.batch import run_closed_loop_batch
from pm_mujoco.sim.rollout import run_closed_loop

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "my_controller.py"

COMPUTE_ONLY = '''
from controllers import Controller


class Hold(Controller):
    """Overrides compute() only: one lane at a time."""

    def compute(self, t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2):
        return self._finish(2.0e5)


def make():
    return Hold(name="hold")


def kwargs_factory(**kw):
    global SEEN
    SEEN = kw
    return Hold(dt_s=kw["dt_s"])


class SerialPD(Controller):
    """A PD about the model's feedforward, by compute() alone."""

    def compute(self, t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2):
        from pm_mujoco.core.force_law import inverse_model_pressure
        from pm_mujoco.core.params import MuscleParams

        ff = inverse_model_pressure(MuscleParams(), xr_m, xrd_m_per_s, xrdd_m_per_s2)
        return self._finish(ff - 5e6 * (x_m - xr_m) - 5e4 * (xd_m_per_s - xrd_m_per_s))


def serial():
    return SerialPD(name="serial PD")


NOT_A_FACTORY = 3


def not_a_controller():
    return 42


def raises():
    raise RuntimeError("no gains\\nsecond line")
'''


@pytest.fixture
def plugin_dir(tmp_path):
    (tmp_path / "hold.py").write_text(textwrap.dedent(COMPUTE_ONLY))
    (tmp_path / "broken.py").write_text("def make(:\n")
    (tmp_path / "example_copy.py").write_text(EXAMPLE.read_text())
    return tmp_path


def test_a_spec_is_a_plugin_when_it_names_a_factory():
    assert is_plugin_spec("my.py:make")
    assert is_plugin_spec("pkg.mod:make")
    assert not is_plugin_spec("ndobc")


def test_the_example_file_gives_a_law_controller_with_the_offered_period_and_model(plugin_dir):
    model = muscle_set("C1")
    ctrl = make_plugin(f"{plugin_dir / 'example_copy.py'}:make", dt_s=0.005, model=model)
    assert isinstance(ctrl, Controller)
    assert has_law(ctrl)
    assert ctrl.dt_s == 0.005
    assert ctrl.params.model is model


def test_a_module_spec_loads_through_the_import_system(plugin_dir, monkeypatch):
    monkeypatch.syspath_prepend(str(plugin_dir))
    factory = load_factory("hold:make")
    assert factory().name == "hold"
    sys.modules.pop("hold", None)


def test_keywords_go_to_a_factory_that_takes_them_all(plugin_dir):
    ctrl = make_plugin(f"{plugin_dir / 'hold.py'}:kwargs_factory", dt_s=0.02, model=None, pressure_limits_pa=(0, 1))
    module = sys.modules[type(ctrl).__module__]
    assert module.SEEN == {"dt_s": 0.02, "model": None, "pressure_limits_pa": (0, 1)}
    assert not has_law(ctrl)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("nope.py:make", r"controller file 'nope.py' does not exist"),
        ("{dir}/hold.py:missing", r"controller file '.*hold.py' has no attribute 'missing'"),
        ("{dir}/hold.py:NOT_A_FACTORY", r"'NOT_A_FACTORY' is a int, not a callable factory"),
        ("{dir}/hold.py:not_a_controller", r"the factory returned a int, not a controllers.Controller"),
        ("{dir}/hold.py:raises", r"the factory raised RuntimeError: no gains$"),
        ("{dir}/broken.py:make", r"controller file '.*broken.py' failed to import: SyntaxError"),
        ("no_such_package_xyz.mod:make", r"controller module 'no_such_package_xyz.mod' is not installed"),
        ("{dir}/hold.py", r"expected FILE.py:FACTORY"),
        ("{dir}/hold.py:1bad", r"FACTORY a Python name"),
    ],
)
def test_bad_specs_raise_one_line_naming_what_is_wrong(plugin_dir, spec, message):
    with pytest.raises(PluginError, match=message) as info:
        make_plugin(spec.format(dir=plugin_dir))
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


def test_unknown_factory_keywords_are_refused_naming_the_known_ones():
    with pytest.raises(ValueError, match="unknown factory keywords"):
        make_plugin(f"{EXAMPLE}:make", speed=1)


def test_the_law_plugin_in_a_batch_equals_its_one_lane_runs_to_the_bit():
    spec = f"{EXAMPLE}:make"
    plants = [PlantConfig(muscle=muscle_set(name)) for name in ("C", "C1", "C2")]
    batch = run_closed_loop_batch(make_plugin(spec), Sine(), plants, duration_s=2.0, nthread=1)
    for lane, plant in enumerate(plants):
        single = run_closed_loop(make_plugin(spec), Sine(), plant, duration_s=2.0)
        assert np.array_equal(batch.x_m[lane], single.x_m)
        assert np.array_equal(batch.pressure_pa[lane], single.pressure_pa)


def test_the_example_tracks_the_sine_below_half_a_millimetre_on_c():
    rms_mm = run_closed_loop(make_plugin(f"{EXAMPLE}:make"), Sine(), PlantConfig()).metrics().rms_mm
    assert rms_mm < 0.5


# -- the commands ------------------------------------------------------------------------------
@pytest.fixture
def outside_file(tmp_path):
    """A controller file written outside the repository, in a temporary folder."""
    path = tmp_path / "elsewhere" / "mine.py"
    path.parent.mkdir()
    path.write_text(EXAMPLE.read_text())
    return path


def _cli(argv, capsys):
    from pm_mujoco.cli import main

    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_rollout_runs_a_plugin_file_and_its_metrics_equal_the_python_run(outside_file, capsys):
    import json

    code, out, _ = _cli(["rollout", "--controller", f"{outside_file}:make", "--json", "--duration", "3"], capsys)
    assert code == 0
    result = json.loads(out)
    direct = run_closed_loop(make_plugin(f"{outside_file}:make"), Sine(), PlantConfig(), duration_s=3.0)
    assert result["rms_mm"] == direct.metrics().rms_mm
    assert result["controller"] == f"{outside_file}:make"


def test_compare_sweep_and_margins_run_a_plugin_file(outside_file, tmp_path, capsys):
    spec = f"{outside_file}:make"
    code, out, _ = _cli(
        ["compare", "--controller", spec, "--tasks", "sine", "--plants", "C", "--duration", "3",
         "--out", tmp_path / "cmp", "--no-plot"],
        capsys,
    )  # fmt: skip
    assert code == 0
    assert spec in out
    code, out, _ = _cli(
        ["sweep", "--controller", spec, "--references", "sine", "--monte-carlo", "2", "--coulomb", "2",
         "--viscous", "5", "--duration", "2", "--out", tmp_path / "sw", "--no-plots", "--no-progress"],
        capsys,
    )  # fmt: skip
    assert code == 0
    assert "model PD" in out
    code, out, _ = _cli(["margins", "--controller", spec, "--plant", "C"], capsys)
    assert code == 0
    assert f"| {spec} | 100hz | C |" in out


def test_render_runs_a_plugin_file(outside_file, tmp_path, capsys):
    from pm_mujoco.views.gl_backend import NoBackendError, select_backend

    try:
        select_backend()
    except NoBackendError as exc:
        pytest.skip(f"rendering skipped: no OpenGL backend works here ({exc})")
    code, _, _ = _cli(["render", "--controller", f"{outside_file}:make", "--out", tmp_path / "still.png"], capsys)
    assert code == 0
    assert (tmp_path / "still.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("{dir}/missing.py:make", "controller file '{dir}/missing.py' does not exist"),
        ("{dir}/hold.py:nope", "has no attribute 'nope'"),
        ("{dir}/hold.py:not_a_controller", "the factory returned a int, not a controllers.Controller"),
    ],
)
@pytest.mark.parametrize("command", ["rollout", "compare", "sweep", "margins", "render"])
def test_bad_plugin_specs_exit_2_with_one_line(plugin_dir, command, spec, message, capsys):
    from pm_mujoco.cli import main

    argv = [command, "--controller", spec.format(dir=plugin_dir)]
    argv += ["--out", str(plugin_dir / ("o.png" if command == "render" else "out"))] if command != "margins" else []
    try:
        code = main(argv)  # found after argparse: one line, exit 2
    except SystemExit as exc:  # found by argparse
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1
    assert message.format(dir=plugin_dir) in err


def test_tune_refuses_a_plugin_without_tunable_gains_in_one_line(plugin_dir, capsys):
    from pm_mujoco.cli import main

    with pytest.raises(SystemExit) as info:
        main(["tune", "--controller", f"{plugin_dir / 'hold.py'}:make"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.count("\n") == 1
    assert "declares no TUNABLE_GAINS" in err


def test_tune_searches_a_plugins_declared_gains_within_their_bounds(outside_file, tmp_path, capsys):
    import json

    spec = f"{outside_file}:make"
    code, _, _ = _cli(
        ["tune", "--controller", spec, "--max-evaluations", "3", "--out", tmp_path / "t", "--no-progress"], capsys
    )
    assert code == 0
    doc = json.loads((tmp_path / "t" / "gains.json").read_text())
    assert doc["controller"] == spec and doc["verdict"] == "meets the margin"
    bounds = load_factory(spec).TUNABLE_GAINS
    assert set(doc["gains"]) == set(bounds)
    assert all(bounds[k][0] <= v <= bounds[k][1] for k, v in doc["gains"].items())
    # the tuned file is read back by rollout for the same plug-in
    code, out, _ = _cli(["rollout", "--controller", spec, "--gains", tmp_path / "t" / "gains.json", "--json"], capsys)
    assert code == 0 and json.loads(out)["gains"] == doc["gains"]


def test_a_compute_only_plugin_runs_lane_by_lane_in_a_batch_equal_to_its_one_lane_runs(plugin_dir):
    from controllers.vectorized import SerialLanes, controller_lanes

    spec = f"{plugin_dir / 'hold.py'}:serial"
    assert isinstance(controller_lanes(make_plugin(spec), 3), SerialLanes)
    plants = [PlantConfig(muscle=muscle_set(name)) for name in ("C", "C1", "C2")]
    batch = run_closed_loop_batch(make_plugin(spec), Sine(), plants, duration_s=2.0, nthread=1)
    for lane, plant in enumerate(plants):
        single = run_closed_loop(make_plugin(spec), Sine(), plant, duration_s=2.0)
        assert np.array_equal(batch.x_m[lane], single.x_m)
        assert np.array_equal(batch.pressure_cmd_pa[lane], single.pressure_cmd_pa)
