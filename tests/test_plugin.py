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
        make_plugin(f"{EXAMPLE}:make", gains=1)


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
