"""Make the README's pictures of the rig: ``docs/rig.png`` (a still) and ``docs/rig.gif`` (a short loop).

Both show NDOBC (the ``100hz`` preset) tracking the seed's sine on plant C, rendered headless
by :func:`pm_mujoco.views.video.render_trajectory` (the same code as ``pm-mujoco render``): the
muscle widening with the pressure, the reference as a green ghost, the end stops in red, and
the panel of x, xr and P. Usage: ``python scripts/make_rig_media.py`` (MUJOCO_GL as for
``pm-mujoco render``; about 30 s on 2 cores).
"""

from __future__ import annotations

import sys
from pathlib import Path

from controllers import make_controller
from pm_mujoco import PlantConfig
from pm_mujoco.core.references import Sine
from pm_mujoco.sim.rollout import run_closed_loop
from pm_mujoco.views.gl_backend import select_backend
from pm_mujoco.views.video import render_trajectory

DOCS = Path(__file__).resolve().parent.parent / "docs"


def main() -> int:
    backend = select_backend()
    print(backend.describe())
    config = PlantConfig()
    title = "NDOBC (100hz), sine, plant C"
    still = run_closed_loop(make_controller("ndobc"), Sine(), config, duration_s=2.5)
    r = render_trajectory(still, config, DOCS / "rig.png", view_size=(480, 480), title=title, backend=backend)
    print(f"wrote {r.path} ({r.size[0]}x{r.size[1]} px, {r.path.stat().st_size / 1e3:.0f} kB)")
    loop = run_closed_loop(make_controller("ndobc"), Sine(), config, duration_s=2.1)  # one period is 2.09 s
    r = render_trajectory(loop, config, DOCS / "rig.gif", fps=10.0, view_size=(320, 320), title=title, backend=backend)
    print(f"wrote {r.path} ({r.frames} frames, {r.size[0]}x{r.size[1]} px, {r.path.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
