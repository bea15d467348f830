"""The MJCF file and build_model (pm_mujoco.sim.model): pinned to the parameter objects."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

import pm_mujoco
from pm_mujoco.core import params
from pm_mujoco.core.params import MuscleParams, PlantConfig, muscle_set
from pm_mujoco.sim.model import MODEL_FILENAME, build_model, model_path

OBJ = mujoco.mjtObj


@pytest.fixture(scope="module")
def xml_model() -> mujoco.MjModel:
    """The MJCF file loaded by MuJoCo on its own, without pm_mujoco touching it."""
    return mujoco.MjModel.from_xml_path(str(pm_mujoco.model_path()))


def _prm(model: mujoco.MjModel, field: str) -> tuple[float, ...]:
    return tuple(float(v) for v in getattr(model, field)[0, :3])


# -- the file holds the defaults ------------------------------------------------------------------


def test_mjcf_holds_the_default_numbers(xml_model):
    m = xml_model
    mp = MuscleParams()
    cfg = PlantConfig()
    c = muscle_set("C")
    assert m.nv == 1 and m.nu == 1 and m.na == 0
    body = mujoco.mj_name2id(m, OBJ.mjOBJ_BODY, "load")
    assert m.body_mass[body] == mp.mass_kg
    assert np.array_equal(m.opt.gravity, [0.0, 0.0, -mp.gravity_m_per_s2])
    assert _prm(m, "actuator_gainprm") == (c.F1, -c.K1, -c.B1)
    assert _prm(m, "actuator_biasprm") == (c.F0, -c.K0, -c.B0)
    assert np.all(m.actuator_gainprm[0, 3:] == 0.0) and np.all(m.actuator_biasprm[0, 3:] == 0.0)
    assert m.actuator_gaintype[0] == mujoco.mjtGain.mjGAIN_AFFINE
    assert m.actuator_biastype[0] == mujoco.mjtBias.mjBIAS_AFFINE
    assert m.actuator_dyntype[0] == mujoco.mjtDyn.mjDYN_NONE
    assert m.actuator_trntype[0] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_gear[0, 0] == 1.0
    assert m.actuator_ctrllimited[0] == 1
    assert tuple(m.actuator_ctrlrange[0]) == (cfg.pressure_min_pa, cfg.pressure_max_pa)
    assert m.actuator_forcelimited[0] == 0  # tension_only defaults to False
    assert m.dof_frictionloss[0] == cfg.coulomb_friction_n
    assert m.dof_damping[0] == cfg.viscous_friction_ns_per_m
    assert m.jnt_limited[0] == 1
    assert tuple(m.jnt_range[0]) == params.SLIDER_RANGE_M
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_SLIDE
    assert tuple(m.jnt_axis[0]) == (0.0, 0.0, 1.0)  # x positive up, against gravity
    assert m.opt.timestep == cfg.timestep_s
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and cfg.integrator == "RK4"


def test_build_model_default_equals_the_file(xml_model):
    built = build_model(PlantConfig(), "native")
    fields_model = [
        "body_mass",
        "dof_frictionloss",
        "dof_damping",
        "dof_solref",
        "dof_solimp",
        "jnt_range",
        "jnt_solref",
        "actuator_gainprm",
        "actuator_biasprm",
        "actuator_ctrlrange",
        "actuator_dyntype",
        "actuator_forcelimited",
        "actuator_forcerange",
    ]
    for f in fields_model:
        assert np.array_equal(getattr(built, f), getattr(xml_model, f)), f
    for f in ("timestep", "integrator", "noslip_iterations", "gravity"):
        assert np.array_equal(getattr(built.opt, f), getattr(xml_model.opt, f)), f


def _named_counts(m: mujoco.MjModel) -> dict[str, tuple[int, int, int]]:
    """(object type, first id, count) for every kind of element that must be named."""
    return {
        "body": (OBJ.mjOBJ_BODY, 1, m.nbody),  # body 0 is the world
        "joint": (OBJ.mjOBJ_JOINT, 0, m.njnt),
        "geom": (OBJ.mjOBJ_GEOM, 0, m.ngeom),
        "site": (OBJ.mjOBJ_SITE, 0, m.nsite),
        "camera": (OBJ.mjOBJ_CAMERA, 0, m.ncam),
        "light": (OBJ.mjOBJ_LIGHT, 0, m.nlight),
        "actuator": (OBJ.mjOBJ_ACTUATOR, 0, m.nu),
        "sensor": (OBJ.mjOBJ_SENSOR, 0, m.nsensor),
        "tendon": (OBJ.mjOBJ_TENDON, 0, m.ntendon),
        "material": (OBJ.mjOBJ_MATERIAL, 0, m.nmat),
        "texture": (OBJ.mjOBJ_TEXTURE, 0, m.ntex),
    }


def test_every_element_is_named(xml_model):
    m = xml_model
    for kind, (objtype, first, count) in _named_counts(m).items():
        assert count > first, f"the model has no {kind}"  # otherwise the check below is vacuous
        names = [mujoco.mj_id2name(m, objtype, i) for i in range(first, count)]
        assert all(names), f"unnamed {kind}: {names}"
        assert len(set(names)) == len(names), f"duplicate {kind} names: {names}"
    # The names the package relies on exist.
    assert mujoco.mj_name2id(m, OBJ.mjOBJ_JOINT, "slider") == 0
    assert mujoco.mj_name2id(m, OBJ.mjOBJ_ACTUATOR, "muscle") == 0
    assert mujoco.mj_name2id(m, OBJ.mjOBJ_GEOM, "load_mass") >= 0
    assert mujoco.mj_name2id(m, OBJ.mjOBJ_CAMERA, "front") >= 0


def test_sensors_read_the_state(xml_model):
    m = xml_model
    d = mujoco.MjData(m)
    d.qpos[0], d.qvel[0], d.ctrl[0] = 0.012, -0.03, 2.1e5
    mujoco.mj_forward(m, d)
    pos = d.sensor("contraction").data[0]
    vel = d.sensor("contraction_velocity").data[0]
    frc = d.sensor("muscle_force").data[0]
    assert (pos, vel) == (0.012, -0.03)
    expected = pm_mujoco.muscle_force(MuscleParams(), 2.1e5, 0.012, -0.03)
    assert frc == pytest.approx(expected, rel=1e-13, abs=1e-12)


# -- rendering -----------------------------------------------------------------------------------

_RENDER_SCRIPT = r"""
import json, sys
import mujoco, numpy as np
import pm_mujoco
m = mujoco.MjModel.from_xml_path(str(pm_mujoco.model_path()))
d = mujoco.MjData(m)
out = {}
with mujoco.Renderer(m, 240, 320) as r:
    for x in (0.0, 0.04):
        d.qpos[0] = x
        mujoco.mj_forward(m, d)
        r.update_scene(d, camera="front")
        img = r.render()
        out[str(x)] = img
shape = list(out["0.0"].shape)
a, b = out["0.0"].astype(float), out["0.04"].astype(float)
ncolors = int(len(np.unique(a.reshape(-1, 3), axis=0)))
moved = float(np.abs(a - b).max())
print(json.dumps({"shape": shape, "std": float(a.std()), "ncolors": ncolors, "moved": moved}))
"""


def _render_with(backend: str) -> dict | None:
    env = dict(os.environ, MUJOCO_GL=backend)
    if backend == "osmesa":
        env["PYOPENGL_PLATFORM"] = "osmesa"
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _RENDER_SCRIPT], env=env, capture_output=True, text=True, timeout=120
        )
    except subprocess.TimeoutExpired:
        return None
    if proc.returncode != 0:
        return None
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_renders_from_front_camera():
    result, tried = None, []
    for backend in ("egl", "osmesa"):
        result = _render_with(backend)
        tried.append(backend)
        if result is not None:
            break
    if result is None:
        pytest.skip(f"no OpenGL backend available for offscreen rendering (tried MUJOCO_GL={tried})")
    assert result["shape"] == [240, 320, 3]
    assert result["std"] > 5.0  # not a constant image
    assert result["ncolors"] > 20
    assert result["moved"] > 50.0  # the load is visible: moving it by 40 mm changes the picture


# -- build_model ------------------------------------------------------------------------------------


def test_build_model_reflects_config():
    mp = muscle_set("C2").scaled(K1=0.95)
    cfg = PlantConfig(
        muscle=MuscleParams(**{**mp.coefficients(), "mass_kg": 1.3, "gravity_m_per_s2": 9.5}),
        coulomb_friction_n=3.5,
        viscous_friction_ns_per_m=12.0,
        pressure_min_pa=1.0e5,
        pressure_max_pa=4.0e5,
        timestep_s=5.0e-4,
        integrator="Euler",
    )
    m = build_model(cfg, "native")
    p = cfg.muscle
    assert m.body_mass[1] == 1.3
    assert np.array_equal(m.opt.gravity, [0.0, 0.0, -9.5])
    assert m.dof_frictionloss[0] == 3.5 and m.dof_damping[0] == 12.0
    assert tuple(m.actuator_ctrlrange[0]) == (1.0e5, 4.0e5)
    assert m.opt.timestep == 5.0e-4 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert _prm(m, "actuator_gainprm") == (p.F1, -p.K1, -p.B1)
    assert _prm(m, "actuator_biasprm") == (p.F0, -p.K0, -p.B0)
    assert tuple(m.jnt_range[0]) == params.SLIDER_RANGE_M
    assert m.na == 0 and m.actuator_forcelimited[0] == 0
    # The friction model's settings are kept from the file.
    assert tuple(m.dof_solref[0]) == (0.002, 1.0) and m.dof_solimp[0, 0] == 0.9999
    assert m.opt.noslip_iterations == 3
    for name, enum in (("implicit", "mjINT_IMPLICIT"), ("implicitfast", "mjINT_IMPLICITFAST")):
        assert build_model(PlantConfig(integrator=name)).opt.integrator == getattr(mujoco.mjtIntegrator, enum)


def test_build_model_hook_backend_zeroes_the_actuator_force():
    m = build_model(PlantConfig(), "hook")
    assert np.all(m.actuator_gainprm[0] == 0.0) and np.all(m.actuator_biasprm[0] == 0.0)
    assert tuple(m.actuator_ctrlrange[0]) == (0.0, 6.0e5)  # it still carries the clamped pressure
    d = mujoco.MjData(m)
    d.qpos[0], d.qvel[0], d.ctrl[0] = 0.01, 0.02, 3e5
    mujoco.mj_forward(m, d)
    assert d.actuator_force[0] == 0.0 and d.qfrc_actuator[0] == 0.0


@pytest.mark.parametrize("backend", ["native", "hook"])
@pytest.mark.parametrize(("integrator", "dyn"), [("RK4", "mjDYN_FILTER"), ("Euler", "mjDYN_FILTEREXACT")])
def test_valve_lag_adds_one_activation(backend, integrator, dyn):
    assert build_model(PlantConfig(integrator=integrator), backend).na == 0
    m = build_model(PlantConfig(valve_time_constant_s=0.02, integrator=integrator), backend)
    assert m.na == 1
    assert m.actuator_dyntype[0] == getattr(mujoco.mjtDyn, dyn)
    assert m.actuator_dynprm[0, 0] == 0.02
    assert m.actuator_actnum[0] == 1


def test_tension_only_sets_forcerange_on_native():
    m = build_model(PlantConfig(tension_only=True), "native")
    assert m.actuator_forcelimited[0] == 1
    lo, hi = m.actuator_forcerange[0]
    assert lo == 0.0 and hi >= 1e9
    d = mujoco.MjData(m)
    d.ctrl[0] = 0.0  # F0 = -103 N at zero pressure: clipped to 0
    mujoco.mj_forward(m, d)
    assert d.actuator_force[0] == 0.0
    d.ctrl[0] = 3e5
    mujoco.mj_forward(m, d)
    expected = pm_mujoco.muscle_force(MuscleParams(), 3e5, 0.0, 0.0)
    assert expected > 0.0
    assert d.actuator_force[0] == pytest.approx(expected, rel=1e-14)


def test_native_rejects_asymmetric_damping():
    cfg = PlantConfig(muscle=MuscleParams(B0d=80.0))
    with pytest.raises(ValueError, match="`backend`"):
        build_model(cfg, "native")
    with pytest.raises(ValueError, match="`backend`"):
        pm_mujoco.Plant(PlantConfig(muscle=MuscleParams(B1d=-2e-4)), "native")
    assert build_model(cfg, "hook").nu == 1  # the hook supports it


def test_unknown_backend_raises():
    with pytest.raises(ValueError, match="`backend`"):
        build_model(PlantConfig(), "warp")


# -- packaging -----------------------------------------------------------------------------------


def test_model_path_is_package_data(tmp_path):
    """The installed distribution carries the MJCF as package data ``pm_mujoco.models``.

    Run from another directory, so the installed package is imported rather than the checkout
    (``python -m pytest`` at the repository root puts the source tree first on ``sys.path``).
    """
    script = (
        "import importlib.resources, pathlib, mujoco, pm_mujoco\n"
        "r = importlib.resources.files('pm_mujoco.models').joinpath('pneumatic_muscle.xml')\n"
        "assert r.is_file(), r\n"
        "assert pm_mujoco.model_path() == pathlib.Path(str(r))\n"
        "m = mujoco.MjModel.from_xml_string(r.read_text())\n"
        "print(*m.actuator_gainprm[0, :3])\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    c = params.TABLE1_C
    assert tuple(float(v) for v in proc.stdout.split()) == (c["F1"], -c["K1"], -c["B1"])
    assert model_path().name == MODEL_FILENAME and model_path().is_file()


def test_model_loads_from_another_directory(tmp_path):
    script = (
        "import mujoco, pm_mujoco, pathlib; p = pm_mujoco.model_path(); "
        "m = mujoco.MjModel.from_xml_path(str(p)); print(p.is_absolute(), m.nu, m.body_mass[1])"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["True", "1", "0.829"]
