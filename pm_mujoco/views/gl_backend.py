"""Choose an OpenGL backend for MuJoCo's offscreen renderer, headless.

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is first imported, and PyOpenGL fixes
its platform (``PYOPENGL_PLATFORM``) when it is first imported; neither can be switched inside
a process afterwards. So :func:`select_backend` does not guess in-process:

* if ``MUJOCO_GL`` is set, that backend is used (and only that one);
* otherwise each of :data:`HEADLESS_BACKENDS` (``egl``, then ``osmesa``) is tried in a child
  process that creates a context and renders one frame; the first that works is used.

:func:`gl_context` then creates the chosen backend's ``GLContext`` directly (``mujoco.egl``
or ``mujoco.osmesa``), so the rendering process needs no environment variable of its own.
On a CPU-only Linux machine ``egl`` runs through Mesa's software rasteriser.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass

__all__ = ["HEADLESS_BACKENDS", "Backend", "NoBackendError", "gl_context", "select_backend"]

#: Backends tried in order when ``MUJOCO_GL`` is unset.
HEADLESS_BACKENDS = ("egl", "osmesa")
_KNOWN = ("egl", "osmesa", "glfw")
_PROBE_TIMEOUT_S = 30.0

_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="0.1"/></worldbody></mujoco>')
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, 16, 16)
r.update_scene(d)
assert r.render().shape == (16, 16, 3)
r.close()
"""


class NoBackendError(RuntimeError):
    """No OpenGL backend can render here; the message says what was tried and why it failed."""


@dataclass(frozen=True)
class Backend:
    """The chosen backend.

    Attributes
    ----------
    name : str
        ``"egl"``, ``"osmesa"`` or ``"glfw"``.
    source : str
        ``"MUJOCO_GL"`` (set by the user) or ``"auto"`` (probed).
    """

    name: str
    source: str

    def describe(self) -> str:
        """One line for the terminal, e.g. ``"GL backend: egl (auto: first of egl, osmesa that works)"``."""
        if self.source == "MUJOCO_GL":
            return f"GL backend: {self.name} (from MUJOCO_GL)"
        return f"GL backend: {self.name} (auto: first of {', '.join(HEADLESS_BACKENDS)} that works)"


_CHOSEN: Backend | None = None


def _probe(name: str) -> str | None:
    """Render one frame with backend ``name`` in a child process: None if it works, else why not."""
    env = {**os.environ, "MUJOCO_GL": name, "PYOPENGL_PLATFORM": name}
    if name == "glfw":
        env.pop("PYOPENGL_PLATFORM")
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=_PROBE_TIMEOUT_S
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return str(exc)
    if done.returncode == 0:
        return None
    lines = [line for line in done.stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit code {done.returncode}"


def select_backend() -> Backend:
    """The backend to render with (probed once per process, then cached).

    Raises
    ------
    NoBackendError
        ``MUJOCO_GL`` names a backend that does not work (or an unknown one), or none of
        :data:`HEADLESS_BACKENDS` works.
    """
    global _CHOSEN
    if _CHOSEN is not None:
        return _CHOSEN
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if requested:
        if requested not in _KNOWN:
            raise NoBackendError(f"MUJOCO_GL={requested!r}: must be one of {', '.join(_KNOWN)} to render")
        why = _probe(requested)
        if why is not None:
            raise NoBackendError(f"MUJOCO_GL={requested!r} cannot render here: {why}")
        _CHOSEN = Backend(requested, "MUJOCO_GL")
        return _CHOSEN
    failures = []
    for name in HEADLESS_BACKENDS:
        why = _probe(name)
        if why is None:
            _CHOSEN = Backend(name, "auto")
            return _CHOSEN
        failures.append(f"{name}: {why}")
    raise NoBackendError("no OpenGL backend can render here (" + "; ".join(failures) + ")")


def gl_context(backend: Backend, width: int, height: int):
    """A current OpenGL context of ``backend`` for an offscreen ``width`` x ``height`` buffer.

    The caller frees it with ``free()``.
    """
    if backend.name in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", backend.name)
    if backend.name == "egl":
        from mujoco.egl import GLContext
    elif backend.name == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    context = GLContext(width, height)
    context.make_current()
    return context
