"""Friction in the controller's model (pm_mujoco.core.friction): the law, its use by every controller, the switch.

The acceptance numbers of issue 20 (ideal loop at 100 Hz, the seed's sine, plants C, C1, C2, the
controller's model set C with the plant's friction 2 N and 5 N*s/m): NDOBC ``100hz`` <= 0.012 mm
sine RMS and the fair PID <= 0.02 mm; on the rig profile NDOBC (``rig``) <= 0.10 mm.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from controllers.estimated import Estimated
from controllers.estimator import estimator_params
from controllers.ndobc import NDOBC, h0_h1
from controllers.pid import PID
from controllers.presets import FRICTION_KINDS, NDOBC_PRESETS, PID_GAINS, RIG_PRESETS, make_controller
from controllers.vectorized import ControllerLanes
from pm_mujoco.core.force_law import inverse_model_pressure
from pm_mujoco.core.friction import (
    DEFAULT_COULOMB_N,
    DEFAULT_VISCOUS_NS_PER_M,
    DEFAULT_WIDTH_M_PER_S,
    FrictionModel,
    friction_force,
    friction_model,
)
from pm_mujoco.core.muscle_files import resolve_muscle
from pm_mujoco.core.params import MuscleParams, PlantConfig, muscle_set
from pm_mujoco.core.references import Sine
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.sim.rollout import run_closed_loop

FRICTION = FrictionModel()
PLANTS = ("C", "C1", "C2")
NDOBC_GAINS = NDOBC_PRESETS["100hz"]
PID_GAINS_ = PID_GAINS
RIG_PID_GAINS = RIG_PRESETS["pid"]


def _sine_rms_mm(controller, plant: str, rig=None) -> float:
    traj = run_closed_loop(controller, Sine(), PlantConfig(muscle=muscle_set(plant)), rig=rig)
    return traj.metrics().rms_mm


# -- the law --------------------------------------------------------------------------------------
def test_defaults_are_set_c_plant_friction():
    plant = PlantConfig()
    assert (DEFAULT_COULOMB_N, DEFAULT_VISCOUS_NS_PER_M) == (plant.coulomb_friction_n, plant.viscous_friction_ns_per_m)
    assert FRICTION == (2.0, 5.0, DEFAULT_WIDTH_M_PER_S)
    assert DEFAULT_WIDTH_M_PER_S == 0.001


def test_friction_force_values():
    f = friction_model(2.0, 5.0, 0.003)
    assert friction_force(f, 0.0) == 0.0
    assert friction_force(f, 0.003) == pytest.approx(2.0 * math.tanh(1.0) + 5.0 * 0.003, rel=1e-15)
    assert friction_force(f, -0.003) == -friction_force(f, 0.003)
    # far from zero: the full Coulomb level plus the viscous term
    assert friction_force(f, 0.045) == pytest.approx(2.0 + 5.0 * 0.045, abs=1e-12)
    assert friction_force(f, -0.045) == pytest.approx(-2.0 - 5.0 * 0.045, abs=1e-12)


def test_friction_force_lanes_equal_scalars_bitwise():
    f = FRICTION
    xrd = np.random.default_rng(3).normal(scale=0.01, size=500)
    lanes = friction_force(f, xrd)
    assert lanes.shape == xrd.shape
    assert all(lanes[i] == friction_force(f, float(v)) for i, v in enumerate(xrd))


@pytest.mark.parametrize(
    ("args", "name"),
    [((-1.0, 5.0, 0.001), "coulomb_n"), ((2.0, -0.1, 0.001), "viscous_ns_per_m"), ((2.0, 5.0, 0.0), "width_m_per_s")],
)
def test_friction_model_checks_ranges(args, name):
    with pytest.raises(ValueError, match=f"`{name}`"):
        friction_model(*args)


def test_from_spec_uses_the_file_else_set_c(tmp_path):
    assert FrictionModel.from_spec(resolve_muscle("C1")) == FRICTION
    path = tmp_path / "muscle.json"
    path.write_text(
        '{"F0": -120.3, "F1": 0.0536, "K0": 1.07e4, "K1": 0.951, "B0": 182, "B1": 2.32e-4,'
        ' "coulomb_n": 1.5, "viscous_ns_per_m": 7.0}'
    )
    assert FrictionModel.from_spec(resolve_muscle(str(path)), 0.002) == (1.5, 7.0, 0.002)


# -- the controllers --------------------------------------------------------------------------------
def test_off_by_default():
    for kind in ("ndobc", "ndobc-no-observer", "pid"):
        assert make_controller(kind).friction is None
        assert make_controller(kind, preset="rig").friction is None
    assert make_controller("ndobc", friction=True).friction == FRICTION
    assert make_controller("pid", friction=False).friction is None


@pytest.mark.parametrize("kind", ["pid-plain", "constant", "adrc"])
def test_kinds_without_a_model_refuse_friction(kind):
    assert kind not in FRICTION_KINDS
    with pytest.raises(ValueError, match="`friction`"):
        make_controller(kind, friction=True)


def test_bad_friction_values_are_refused():
    with pytest.raises(ValueError, match="`friction`"):
        make_controller("ndobc", friction=(2.0, 5.0, 0.001))
    with pytest.raises(ValueError, match="`friction`"):
        NDOBC(Kp=1.0, K=1.0, c1=1.0, c2=1.0, friction=2.0)
    with pytest.raises(ValueError, match="`friction`"):
        PID(kp=1.0, ki=0.0, kd=0.0, feedforward="constant", friction=FRICTION)


def test_ndobc_h0_has_the_model_friction():
    plain = make_controller("ndobc").params
    with_f = make_controller("ndobc", friction=FRICTION).params
    for xrd in (-0.03, -0.0005, 0.0, 0.002, 0.04):
        h0, h1 = h0_h1(plain, 0.011, 0.02, 0.01, xrd, 0.1)
        h0f, h1f = h0_h1(with_f, 0.011, 0.02, 0.01, xrd, 0.1)
        assert h1f == h1
        assert h0f - h0 == pytest.approx(friction_force(FRICTION, xrd), abs=1e-12)


def test_pid_feedforward_has_the_model_friction():
    model = MuscleParams()
    for xrd in (-0.03, 0.0, 0.04):
        plain = inverse_model_pressure(model, 0.01, xrd, 0.1)
        with_f = inverse_model_pressure(model, 0.01, xrd, 0.1, friction_force(FRICTION, xrd))
        gain = model.F1 - model.B1 * xrd - model.K1 * 0.01
        assert with_f - plain == pytest.approx(friction_force(FRICTION, xrd) / gain, rel=1e-9, abs=1e-9)


def test_observer_estimates_only_what_the_model_leaves_out():
    """On set C with the plant's friction equal to the model's, the observer's estimate shrinks."""
    cfg = PlantConfig()
    out = {}
    for friction in (None, FRICTION):
        traj = run_closed_loop(make_controller("ndobc", friction=friction), Sine(), cfg)
        keep = np.asarray(traj.t_s) >= 1.0
        out[friction is not None] = float(np.sqrt(np.mean(np.asarray(traj.disturbance_estimate_n)[keep] ** 2)))
    print(f"RMS of the observer's estimate: without friction model {out[False]:.3f} N, with {out[True]:.3f} N")
    assert out[True] < 0.5 * out[False]


@pytest.mark.parametrize(("kind", "preset"), [("ndobc", "100hz"), ("pid", "100hz"), ("ndobc", "rig"), ("pid", "rig")])
def test_lanes_equal_the_scalar_controller_bitwise(kind, preset):
    ctrl = make_controller(kind, preset=preset, friction=FRICTION)
    lanes = ControllerLanes(ctrl, 3)
    rng = np.random.default_rng(7)
    scalars = [make_controller(kind, preset=preset, friction=FRICTION) for _ in range(3)]
    for k in range(40):
        t = k * 0.01
        x = 0.015 + 0.001 * rng.normal(size=3)
        xd = 0.01 * rng.normal(size=3)
        xr, xrd, xrdd = 0.015 + 0.015 * math.sin(3 * t), 0.045 * math.cos(3 * t), -0.135 * math.sin(3 * t)
        p = lanes.compute(t, x, xd, xr, xrd, xrdd)
        for i, c in enumerate(scalars):
            assert c.compute(t, x[i], xd[i], xr, xrd, xrdd) == p[i]


def test_with_friction_the_rig_ndobc_takes_its_designed_preset():
    """The ``rig`` NDOBC (both NDOBC kinds) runs :data:`RIG_FRICTION_PRESETS` with a friction model and
    :data:`RIG_PRESETS` without; the PIDs keep :data:`RIG_PRESETS` either way; explicit gains override."""
    from controllers.presets import RIG_FRICTION_PRESETS, RIG_PRESETS, rig_gains

    designed, searched = RIG_FRICTION_PRESETS["ndobc"], RIG_PRESETS["ndobc"]
    assert designed["Kp"] != searched["Kp"]
    for kind in ("ndobc", "ndobc-no-observer"):
        assert make_controller(kind, preset="rig", friction=FRICTION).inner.Kp == designed["Kp"]
        assert make_controller(kind, preset="rig").inner.Kp == searched["Kp"]
        assert rig_gains(kind, friction=True) == designed and rig_gains(kind) == searched
    for kind in ("pid", "pid-plain"):
        assert rig_gains(kind, friction=True) == rig_gains(kind) == RIG_PRESETS["pid"]
    override = make_controller("ndobc", preset="rig", friction=FRICTION, gains={"Kp": 2000.0})
    assert override.inner.Kp == 2000.0 and override.inner.K == designed["K"]
    rig_gains("ndobc", friction=True)["Kp"] = 0.0  # a copy
    assert RIG_FRICTION_PRESETS["ndobc"]["Kp"] == designed["Kp"]
    with pytest.raises(ValueError, match="kind"):
        rig_gains("adrc")


def test_rig_estimator_friction_is_an_input():
    """The estimator's gain is the same with the friction in its model; its state pickles."""
    model = MuscleParams()
    plain = estimator_params(model, dt_s=0.01, bandwidth_rad_s=150.0, delay_samples=2)
    with_f = estimator_params(model, dt_s=0.01, bandwidth_rad_s=150.0, delay_samples=2, friction=True)
    assert (with_f.l1, with_f.l2, with_f.l3) == (plain.l1, plain.l2, plain.l3)
    ctrl = make_controller("ndobc", preset="rig", friction=FRICTION)
    assert isinstance(ctrl, Estimated) and ctrl.friction == FRICTION and ctrl.inner.friction == FRICTION
    for k in range(5):
        ctrl.compute(k * 0.01, 0.0, 0.0, 0.0, 0.02, 0.0)
    state = ctrl.get_state()
    assert RIG.delay_samples >= 1
    assert {f"f{RIG.delay_samples}", "est_friction_n"} <= set(state)
    assert state["est_friction_n"] != 0.0
    assert "est_friction_n" not in make_controller("ndobc", preset="rig").get_state()
    copy = pickle.loads(pickle.dumps(ctrl._state))
    assert tuple(copy) == tuple(ctrl._state) and type(copy) is type(ctrl._state)


# -- acceptance (issue 20) -------------------------------------------------------------------------
#: The rows of the table on docs/results.md: (label, kind, preset, friction, rig).
TABLE_ROWS = (
    ("NDOBC `100hz`", "ndobc", "100hz", None, None),
    ("NDOBC `100hz` + friction model", "ndobc", "100hz", FRICTION, None),
    ("fair PID", "pid", "100hz", None, None),
    ("fair PID + friction model", "pid", "100hz", FRICTION, None),
    ("rig NDOBC, rig profile", "ndobc", "rig", None, RIG),
    ("rig NDOBC + friction model, rig profile", "ndobc", "rig", FRICTION, RIG),
    ("rig fair PID, rig profile", "pid", "rig", None, RIG),
    ("rig fair PID + friction model, rig profile", "pid", "rig", FRICTION, RIG),
)


@pytest.fixture(scope="module")
def sine_rms_table():
    """Sine RMS [mm] of every row of :data:`TABLE_ROWS` on C, C1, C2."""
    return {
        label: [_sine_rms_mm(make_controller(kind, preset=preset, friction=f), p, rig=rig) for p in PLANTS]
        for label, kind, preset, f, rig in TABLE_ROWS
    }


def test_the_friction_table_on_the_results_page_is_the_measured_one(sine_rms_table):
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "results.md").read_text()
    for label, values in sine_rms_table.items():
        row = f"| {label} | " + " | ".join(f"{v:.4f}" for v in values) + " |"
        assert row in page, row


def test_friction_model_helps_ndobc_and_pid(sine_rms_table):
    for name in ("NDOBC `100hz`", "fair PID", "rig NDOBC"):
        without = sine_rms_table[name if "rig" not in name else "rig NDOBC, rig profile"]
        with_f = sine_rms_table[f"{name} + friction model" + (", rig profile" if "rig" in name else "")]
        assert all(w < 0.7 * wo for w, wo in zip(with_f, without, strict=True)), name


@pytest.mark.parametrize("plant", PLANTS)
def test_ndobc_100hz_with_friction_model_meets_0p012_mm(sine_rms_table, plant):
    assert sine_rms_table["NDOBC `100hz` + friction model"][PLANTS.index(plant)] <= 0.012


def test_the_100hz_floor_on_c2_without_friction():
    plant = PlantConfig(muscle=muscle_set("C2"), coulomb_friction_n=0.0, viscous_friction_ns_per_m=0.0)
    rms = run_closed_loop(make_controller("ndobc"), Sine(), plant).metrics().rms_mm
    assert f"{rms:.4f}" == "0.0114"


@pytest.mark.parametrize("plant", PLANTS)
def test_fair_pid_with_friction_model_meets_0p02_mm(sine_rms_table, plant):
    assert sine_rms_table["fair PID + friction model"][PLANTS.index(plant)] <= 0.02


@pytest.mark.parametrize("plant", PLANTS)
def test_rig_ndobc_with_friction_model_meets_0p10_mm(sine_rms_table, plant):
    assert sine_rms_table["rig NDOBC + friction model, rig profile"][PLANTS.index(plant)] <= 0.10


# -- the switch everywhere: suite, Gymnasium, compare, sweep, tune, margins, render --------------
def test_suite_keyword_friction_comp():
    from pm_mujoco.envs import suite

    assert suite.load("sine").task.controller_friction("ndobc") is None
    task = suite.load("sine", {"friction_comp": True}).task
    assert task.controller_friction("ndobc") == FRICTION and task.controller_friction("pid") == FRICTION
    assert task.controller_friction("pid-plain") is None and task.controller_friction("adrc") is None
    own = friction_model(1.0, 2.0, 0.002)
    assert suite.load("step", {"friction_comp": own}).task.controller_friction("ndobc") == own
    with pytest.raises(ValueError, match="`friction_comp`"):
        suite.load("sine", {"friction_comp": "yes"})


def test_gymnasium_keyword_friction_comp():
    gymnasium = pytest.importorskip("gymnasium")
    import pm_mujoco  # noqa: F401  (registers the ids)

    env = gymnasium.make("pm_mujoco/Sine-v0", friction_comp=True)
    try:
        assert env.unwrapped.dm_env.task.controller_friction("ndobc") == FRICTION
    finally:
        env.close()


def test_compare_gives_the_friction_to_the_kinds_with_a_model():
    from pm_mujoco.jobs.compare import checkpoint_config, run_comparison

    kinds = ("ndobc", "pid-plain")
    config = checkpoint_config(kinds, ("sine",), ("C",), 1.0, 0, "native", False, {"friction_comp": FRICTION})
    names = [c["name"] for c in config["controllers"]]
    assert names == ["NDOBC (100hz) + friction model", "PID plain"]
    without = run_comparison(["ndobc"], ["sine"], ["C"], duration_s=3.0)[0]
    with_f = run_comparison(["ndobc"], ["sine"], ["C"], duration_s=3.0, task_kwargs={"friction_comp": FRICTION})[0]
    rms = [episode.error_stats_mm()[0] for episode in (without, with_f)]
    print(f"compare, NDOBC on the sine task, 3 s: RMS {rms[0]:.4f} -> {rms[1]:.4f} mm")
    assert rms[1] < 0.7 * rms[0]


def test_sweep_builds_its_controllers_with_the_friction():
    from pm_mujoco.jobs.sweep import SweepConfig, build_tasks, checkpoint_config

    config = SweepConfig(controllers=("ndobc", "pid-plain"), references=("sine",), n_monte_carlo=0, friction=FRICTION)
    tasks = build_tasks(config)
    frictions = {t["controller"].name: getattr(t["controller"], "friction", None) for t in tasks}
    assert frictions == {"NDOBC (100hz) + friction model": FRICTION, "PID plain": None}
    assert checkpoint_config(config, tasks)["sweep"]["friction"] == FRICTION.to_dict()
    assert "friction" not in checkpoint_config(SweepConfig(controllers=("ndobc",), n_monte_carlo=0))["sweep"]
    with pytest.raises(ValueError, match="`friction`"):
        SweepConfig(friction=True)


def test_tune_records_the_friction():
    from pm_mujoco.jobs.tune import controller_factory, run_tuning, tuning_config

    model = muscle_set("C")
    assert controller_factory("ndobc", model, 100.0, None, FRICTION)(NDOBC_GAINS).friction == FRICTION
    assert controller_factory("pid", model, 100.0, RIG, FRICTION)(RIG_PID_GAINS).friction == FRICTION
    assert tuning_config("ndobc", "C", model, 100.0, 10, None, FRICTION)["tune"]["friction"] == FRICTION.to_dict()
    assert "friction" not in tuning_config("ndobc", "C", model, 100.0, 10)["tune"]
    with pytest.raises(ValueError, match="`friction`"):
        run_tuning("pid-plain", friction=FRICTION)


def test_gains_file_records_the_friction(tmp_path):
    from pm_mujoco.design.gains_file import check_gains_match, gains_document, load_gains, write_gains

    model = muscle_set("C")
    doc = gains_document("pid", PID_GAINS_, control_rate_hz=100.0, model_name="C", model=model, friction=FRICTION)
    assert doc["friction"] == FRICTION.to_dict()
    assert "friction" not in gains_document("pid", PID_GAINS_, control_rate_hz=100.0, model_name="C", model=model)
    loaded = load_gains(write_gains(tmp_path / "gains.json", doc))
    assert loaded.friction == FRICTION
    check_gains_match(loaded, kind="pid", control_rate_hz=100.0, model=model, friction=FRICTION)
    with pytest.raises(ValueError, match="add --friction-comp"):
        check_gains_match(loaded, kind="pid", control_rate_hz=100.0, model=model)
    with pytest.raises(ValueError, match="friction model"):
        check_gains_match(
            loaded, kind="pid", control_rate_hz=100.0, model=model, friction=FRICTION._replace(coulomb_n=1.0)
        )
    doc["friction"] = {"coulomb_n": -1.0, "viscous_ns_per_m": 5.0, "width_m_per_s": 0.001}
    with pytest.raises(ValueError, match="key `friction`"):
        load_gains(write_gains(tmp_path / "bad.json", doc))
    doc["friction"] = {"coulomb_n": 2.0}
    with pytest.raises(ValueError, match="key `friction`"):
        load_gains(write_gains(tmp_path / "bad.json", doc))


@pytest.mark.parametrize(
    ("command", "message"),
    [
        ("render", "--friction-comp: only for ndobc, ndobc-no-observer, pid"),
        ("tune", "--friction-comp: pid-plain has no model along the reference"),
    ],
)
def test_cli_refuses_friction_comp_for_a_kind_without_a_model(command, message, tmp_path, capsys):
    from pm_mujoco.cli import main

    argv = [command, "--controller", "pid-plain", "--friction-comp", "--out", str(tmp_path / "x.png")]
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err


def test_margins_with_friction_keeps_the_radius():
    from pm_mujoco.core.params import PlantConfig as _PC
    from pm_mujoco.design.margins import _worst_radius

    configs = [_PC(muscle=muscle_set(p)) for p in PLANTS]
    plain = _worst_radius(make_controller("ndobc"), configs, None)
    with_f = _worst_radius(make_controller("ndobc", friction=FRICTION), configs, None)
    assert np.array_equal(plain, with_f)  # the friction is a function of the reference: not in the period map
