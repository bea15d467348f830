"""Pictures of the rig: the visual-only MJCF elements leave the dynamics untouched; the
renderer, the film and the ``pm-mujoco render`` command (skipped without an OpenGL backend)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pm_mujoco import cli
from pm_mujoco.sim.model import build_model, model_path
from pm_mujoco.views import gl_backend
from pm_mujoco.views.scene import MUSCLE_RADIUS_M, VISUAL_ONLY, RigView
from pm_mujoco.views.video import frame_indices

OBJ = mujoco.mjtObj


def _backend_or_skip():
    try:
        return gl_backend.select_backend()
    except gl_backend.NoBackendError as exc:
        pytest.skip(f"rendering skipped: no OpenGL backend works here ({exc})")


def _without_visual_only() -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(model_path()))
    for kind, name in VISUAL_ONLY:
        spec.delete(getattr(spec, kind)(name))
    return spec.compile()


def test_visual_only_elements_have_no_mass_contact_or_dof():
    m = mujoco.MjModel.from_xml_path(str(model_path()))
    assert m.nv == 1 and m.nq == 1 and m.nmocap == 1
    for kind, name in VISUAL_ONLY:
        if kind == "geom":
            g = mujoco.mj_name2id(m, OBJ.mjOBJ_GEOM, name)
            assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 and m.geom_bodyid[g] == 0, name
    ghost = mujoco.mj_name2id(m, OBJ.mjOBJ_BODY, "reference_ghost")
    assert m.body_mocapid[ghost] == 0 and m.body_dofnum[ghost] == 0 and m.body_mass[ghost] == 0.0
    for g in np.flatnonzero(m.geom_bodyid == ghost):
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
    load = mujoco.mj_name2id(m, OBJ.mjOBJ_BODY, "load")
    assert m.body_mass[load] == 0.829


def test_dynamics_bit_identical_without_the_visual_elements():
    """3 s of changing pressures, through both stops: qpos, qvel and the actuator force agree to the bit."""
    full = mujoco.MjModel.from_xml_path(str(model_path()))
    bare = _without_visual_only()
    assert bare.nbody == full.nbody - 1 and bare.ngeom == full.ngeom - 5 and bare.nsite == full.nsite - 1
    runs = []
    for m in (full, bare):
        d = mujoco.MjData(m)
        out = []
        for k in range(3000):
            d.ctrl[0] = 6.0e5 if (k // 400) % 2 else 1.0e5 + 20.0 * k
            mujoco.mj_step(m, d)
            out.append((d.qpos[0], d.qvel[0], d.actuator_force[0], d.efc_force.sum() if d.nefc else 0.0))
        runs.append(np.array(out))
    assert np.array_equal(runs[0], runs[1])
    assert runs[0][:, 0].min() < -0.0095 and runs[0][:, 0].max() > 0.0495  # both end stops were reached


def test_frame_indices():
    t = np.arange(201) * 0.01
    idx = frame_indices(t, 25.0)
    assert idx.size == 51 and idx[0] == 0 and idx[-1] == 200 and np.all(np.diff(idx) == 4)
    with pytest.raises(ValueError, match="Parameter `fps`"):
        frame_indices(t, 0.0)


def test_rig_view_draws_the_state_reference_and_pressure():
    backend = _backend_or_skip()
    model = build_model()
    with RigView(model, 64, 96, backend=backend) as view:
        base = view.frame(0.0, 0.0, 1.5e5)
        assert base.shape == (96, 64, 3) and base.dtype == np.uint8 and base.std() > 5.0
        assert not np.array_equal(base, view.frame(0.02, 0.0, 1.5e5))  # the mass moved
        assert not np.array_equal(base, view.frame(0.0, 0.02, 1.5e5))  # the ghost moved
        assert not np.array_equal(base, view.frame(0.0, 0.0, 5.0e5))  # the muscle swelled
        assert np.array_equal(base, view.frame(0.0, 0.0, 1.5e5))  # same state, same picture
        assert view.muscle_radius_m(0.0) == MUSCLE_RADIUS_M[0] and view.muscle_radius_m(9e9) == MUSCLE_RADIUS_M[1]
    assert model.tendon_width[0] == build_model().tendon_width[0]  # the simulation's model is untouched


def test_render_command_writes_a_film_and_a_still(tmp_path, capsys):
    backend = _backend_or_skip()
    import imageio.v3 as iio

    film = tmp_path / "x.mp4"
    args = ["render", "--reference", "sine", "--duration", "2", "--fps", "10", "--size", "96x96"]
    assert cli.main([*args, "--out", str(film)]) == 0
    out = capsys.readouterr().out
    assert f"GL backend: {backend.name}" in out and "21 frames at 10 fps" in out
    frames = iio.imread(film)
    meta = iio.immeta(film)
    assert frames.ndim == 4 and frames.shape[0] >= 21
    assert frames.shape[0] / meta["fps"] >= 2.0  # at least 2 s of frames
    differences = [np.abs(frames[i].astype(int) - frames[0].astype(int)).max() for i in range(frames.shape[0])]
    assert max(differences) > 30  # not all equal: the mass, the ghost and the panel move
    still = tmp_path / "x.png"
    assert cli.main([*args, "--out", str(still)]) == 0
    image = iio.imread(still)
    assert image.ndim == 3 and image.shape[0] == 96 and image.shape[2] in (3, 4)


def test_render_command_without_a_backend_says_why(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(gl_backend, "_CHOSEN", None)
    monkeypatch.setenv("MUJOCO_GL", "no-such-backend")
    assert cli.main(["render", "--duration", "0.1", "--out", str(tmp_path / "x.png")]) == 3
    assert "MUJOCO_GL='no-such-backend'" in capsys.readouterr().err


def test_render_command_checks_its_arguments(tmp_path, capsys):
    assert cli.main(["render", "--out", str(tmp_path / "x.avi")]) == 2
    assert "must end in .mp4, .gif, .png" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["render", "--size", "8x8", "--out", str(tmp_path / "x.png")])
    assert exc.value.code == 2
