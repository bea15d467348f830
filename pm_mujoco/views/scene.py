"""Pictures of the rig: MuJoCo's offscreen renderer on a render-only copy of the plant.

:class:`RigView` draws the state ``(x, P)`` and the reference ``xr`` of a plant:

* the mass on its slider, at ``x``;
* the muscle (the tendon ``muscle_path``), its radius growing linearly with the pressure
  from :data:`MUSCLE_RADIUS_M` ``[0]`` at the lower supply limit to ``[1]`` at the upper;
* the reference as a translucent ghost of the mass with a green pointer (the mocap body
  ``reference_ghost``), at ``xr``;
* the end stops (red blocks) where the pointer on the mass meets them, at -10 mm and +50 mm.

It owns a copy of the model and its own ``MjData``: it writes ``qpos``, the mocap position and
the tendon width there, never in the simulation's model or data, so drawing cannot change a
run. Every element it relies on is visual only (no mass, no contact, no degree of freedom), so
the dynamics are the same bit for bit as without them (``tests/test_rig_view.py``).
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.sim.hook import callback_free
from pm_mujoco.views.gl_backend import Backend, gl_context, select_backend

__all__ = ["DEFAULT_CAMERA", "MUSCLE_RADIUS_M", "VISUAL_ONLY", "RigView"]

#: Camera of the MJCF used by default.
DEFAULT_CAMERA = "rig"
#: Drawn muscle radius at the lower and the upper supply pressure [m].
MUSCLE_RADIUS_M = (0.004, 0.016)
#: The MJCF elements that exist only to be seen: (kind, name).
VISUAL_ONLY = (
    ("geom", "end_stop_low"),
    ("geom", "end_stop_high"),
    ("geom", "scale"),
    ("site", "pointer"),
    ("body", "reference_ghost"),
)


class RigView:
    """Offscreen frames of the rig for a given plant model.

    Parameters
    ----------
    model : mujoco.MjModel
        The plant's model (:func:`pm_mujoco.sim.model.build_model`); copied.
    width, height : int
        Frame size [pixels], each in [16, 4096]; at most the model's offscreen buffer
        (``visual/global offwidth, offheight``: 640 x 480) unless that is enlarged here.
    camera : str
        A camera of the MJCF (``"rig"``, ``"close"``, ``"front"``).
    backend : Backend, optional
        Default :func:`pm_mujoco.views.gl_backend.select_backend`.

    Raises
    ------
    ValueError
        Bad size or unknown camera.
    NoBackendError
        No OpenGL backend works here.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = 640,
        height: int = 480,
        camera: str = DEFAULT_CAMERA,
        backend: Backend | None = None,
    ) -> None:
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 16 <= value <= 4096:
                raise ParameterError(name, f"must be an integer in [16, 4096] pixels, got {value!r}")
        self._model = copy.deepcopy(model)
        m = self._model
        m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), int(width))
        m.vis.global_.offheight = max(int(m.vis.global_.offheight), int(height))
        self._cam_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self._cam_id < 0:
            names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(m.ncam)]
            raise ParameterError("camera", f"must be one of {', '.join(names)}, got {camera!r}")
        self._data = mujoco.MjData(m)
        self._tendon = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, "muscle_path")
        ghost = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "reference_ghost")
        self._mocap = int(m.body_mocapid[ghost])
        self._ghost_home = np.array(m.body_pos[ghost])
        lo, hi = m.actuator_ctrlrange[0]
        self._p_range = (float(lo), float(hi))
        self.width, self.height = int(width), int(height)
        self.backend = select_backend() if backend is None else backend
        self._context = gl_context(self.backend, self.width, self.height)
        self._mjr = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._scene = mujoco.MjvScene(m, maxgeom=200)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = self._cam_id
        self._option = mujoco.MjvOption()
        self._viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self._pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def muscle_radius_m(self, pressure_pa: float) -> float:
        """The drawn muscle radius for a pressure [m] (linear over the supply range, clamped)."""
        lo, hi = self._p_range
        share = min(max((float(pressure_pa) - lo) / (hi - lo), 0.0), 1.0)
        r0, r1 = MUSCLE_RADIUS_M
        return r0 + share * (r1 - r0)

    def frame(self, x_m: float, xr_m: float, pressure_pa: float) -> np.ndarray:
        """One RGB frame, shape ``(height, width, 3)`` uint8 (a new array).

        Parameters
        ----------
        x_m : float
            Contraction [m] (the slider position).
        xr_m : float
            Reference [m] (the ghost); NaN hides the ghost.
        pressure_pa : float
            Muscle pressure [Pa] (the muscle's drawn radius).
        """
        m, d = self._model, self._data
        d.qpos[0] = float(x_m)
        d.qvel[0] = 0.0
        ghost = self._ghost_home.copy()
        if np.isfinite(xr_m):
            ghost[2] += float(xr_m)
        else:
            ghost[2] = -10.0  # below the floor: out of sight
        d.mocap_pos[self._mocap] = ghost
        m.tendon_width[self._tendon] = self.muscle_radius_m(pressure_pa)
        with callback_free():
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_camlight(m, d)
            mujoco.mj_tendon(m, d)
        self._context.make_current()
        mujoco.mjv_updateScene(m, d, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        mujoco.mjr_render(self._viewport, self._scene, self._mjr)
        mujoco.mjr_readPixels(self._pixels, None, self._viewport, self._mjr)
        return np.flipud(self._pixels).copy()

    def close(self) -> None:
        """Free the GL context (the view cannot draw afterwards)."""
        if self._context is not None:
            self._mjr.free()
            self._context.free()
            self._context = None

    def __enter__(self) -> RigView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
