"""Films and stills of a closed-loop run: the rendered rig beside a panel of x, xr and P.

:func:`render_trajectory` replays a :class:`~pm_mujoco.sim.rollout.Trajectory` (the output of the
one closed loop, :func:`pm_mujoco.sim.rollout.run_closed_loop`): every frame shows the rig at one
control sample (:class:`pm_mujoco.views.scene.RigView`), and a side panel (one matplotlib
figure in the package's style, :mod:`pm_mujoco.views.style`) with the position ``x`` and
reference ``xr`` [mm] and the pressure ``P`` [kPa] over the run, a cursor at the frame's time
and the current values as text. The traces are drawn once; each frame only moves the cursor
and the text (matplotlib blitting), so the panel costs a few milliseconds per frame.

Output by extension: ``.mp4`` (H.264 through imageio-ffmpeg, whose wheel carries ffmpeg),
``.gif`` (looping), ``.png`` (one frame: the last sample). imageio is the optional extra
``pip install "pm-mujoco[render]"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import PlantConfig
from pm_mujoco.sim.model import build_model
from pm_mujoco.sim.rollout import Trajectory
from pm_mujoco.views.gl_backend import Backend
from pm_mujoco.views.scene import RigView

__all__ = ["FORMATS", "RenderResult", "frame_indices", "render_trajectory"]

#: Output formats by file extension.
FORMATS = (".mp4", ".gif", ".png")
_MACRO_BLOCK = 16  # H.264 wants frame sides that are multiples of 16


@dataclass(frozen=True)
class RenderResult:
    """What :func:`render_trajectory` wrote.

    Attributes
    ----------
    path : Path
    frames : int
    fps : float
        Frames per second [1/s] (of the film; 0 for a still).
    duration_s : float
        Simulated time the frames span [s].
    size : (int, int)
        (width, height) [pixels].
    backend : Backend
    """

    path: Path
    frames: int
    fps: float
    duration_s: float
    size: tuple[int, int]
    backend: Backend


def frame_indices(t_s: np.ndarray, fps: float) -> np.ndarray:
    """The control samples shown by a film at ``fps`` [1/s]: the nearest sample to each ``i/fps``.

    From ``t = 0`` to the last sample, inclusive of both ends when ``fps`` divides the
    control rate.
    """
    fps = float(fps)
    if not (math.isfinite(fps) and fps > 0.0):
        raise ParameterError("fps", f"must be > 0 1/s, got {fps!r}")
    t = np.asarray(t_s, dtype=float)
    if t.size == 0:
        raise ParameterError("trajectory", "has no samples to render")
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    n = math.floor(t[-1] * fps + 1e-9) + 1
    idx = np.round(np.arange(n) / fps / dt).astype(int)
    return np.minimum(idx, t.size - 1)


class _Panel:
    """The side panel: x and xr [mm] above, P [kPa] below, a cursor and a text line per frame."""

    def __init__(self, traj: Trajectory, width: int, height: int, title: str) -> None:
        from pm_mujoco.views.style import LABELS, PALETTE, kpa, mm, new_figure, plot_reference, style

        self._traj = traj
        # the layout is made for a 480 px high panel and scaled as a whole to ``height``
        dpi = 100.0 * height / 480.0
        with style():
            fig, axes = new_figure(width / dpi, height / dpi, 2, 1, title=title)
            fig.set_dpi(dpi)
            ax_x, ax_p = axes[:, 0]
            t = traj.t_s
            ax_x.plot(t, mm(traj.x_m), color=PALETTE[0], label="position $x$")
            plot_reference(ax_x, t, traj.xr_m)
            ax_x.set_ylabel(LABELS["position"])
            ax_x.legend(loc="upper right")
            ax_p.plot(t, kpa(traj.pressure_pa), color=PALETTE[1], label="pressure $P$")
            ax_p.set_ylabel(LABELS["pressure"])
            ax_p.set_xlabel(LABELS["time"])
            ax_p.legend(loc="upper right")
            ax_x.set_xlim(t[0], max(t[-1], t[0] + 1e-3))
            self._cursors = [ax.axvline(t[0], color="0.3", linewidth=1.0, animated=True) for ax in (ax_x, ax_p)]
            self._dot_x = ax_x.plot([], [], "o", color=PALETTE[0], animated=True)[0]
            self._dot_p = ax_p.plot([], [], "o", color=PALETTE[1], animated=True)[0]
            box = {"boxstyle": "round,pad=0.2", "facecolor": "white", "alpha": 0.85, "edgecolor": "0.7"}
            self._text_x = ax_x.text(
                0.02, 0.96, "", transform=ax_x.transAxes, va="top", fontsize=8, bbox=box, animated=True
            )
            self._text_p = ax_p.text(
                0.02, 0.96, "", transform=ax_p.transAxes, va="top", fontsize=8, bbox=box, animated=True
            )
            fig.canvas.draw()
            self._background = fig.canvas.copy_from_bbox(fig.bbox)
        self._fig = fig
        self._axes = (ax_x, ax_p)
        self.size = tuple(int(v) for v in fig.canvas.get_width_height())

    def frame(self, k: int) -> np.ndarray:
        traj, canvas = self._traj, self._fig.canvas
        t, x, xr, p = traj.t_s[k], traj.x_m[k], traj.xr_m[k], traj.pressure_pa[k]
        canvas.restore_region(self._background)
        for cursor in self._cursors:
            cursor.set_xdata([t, t])
        self._dot_x.set_data([t], [x * 1e3])
        self._dot_p.set_data([t], [p * 1e-3])
        self._text_x.set_text(f"t = {t:.2f} s\nx = {x * 1e3:.2f} mm, $x_r$ = {xr * 1e3:.2f} mm")
        self._text_p.set_text(f"P = {p * 1e-3:.1f} kPa")
        ax_x, ax_p = self._axes
        for artist, ax in (
            (self._cursors[0], ax_x),
            (self._dot_x, ax_x),
            (self._text_x, ax_x),
            (self._cursors[1], ax_p),
            (self._dot_p, ax_p),
            (self._text_p, ax_p),
        ):
            ax.draw_artist(artist)
        canvas.blit(self._fig.bbox)
        return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def _writer(path: Path):
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise ValueError(
            f"--out {str(path)!r}: writing images needs imageio (python3 -m pip install 'pm-mujoco[render]')"
        ) from None
    return imageio


def render_trajectory(
    traj: Trajectory,
    config: PlantConfig,
    out: str | Path,
    *,
    fps: float = 25.0,
    view_size: tuple[int, int] = (480, 480),
    panel_width: int = 400,
    panel: bool = True,
    title: str = "",
    backend: Backend | None = None,
) -> RenderResult:
    """Render a run to ``out`` (``.mp4``, ``.gif`` or ``.png``); see the module docstring.

    Parameters
    ----------
    traj : Trajectory
        The run (one plant, one controller).
    config : PlantConfig
        The plant it ran on (the model drawn).
    out : str or Path
        Output file; its extension picks the format.
    fps : float
        Film frame rate [1/s], > 0; best a divisor of the control rate (default 25 at 100 Hz).
    view_size : (int, int)
        (width, height) of the rig view [pixels].
    panel_width : int
        Width of the side panel [pixels] at a view height of 480 px, scaled with the height
        (0 or ``panel=False``: no panel).
    panel : bool
        Draw the side panel.
    title : str
        Panel title.
    backend : Backend, optional
        GL backend (default: :func:`pm_mujoco.views.gl_backend.select_backend`).

    Raises
    ------
    ValueError
        Unknown extension, bad sizes or fps, imageio missing.
    NoBackendError
        No OpenGL backend works here.
    """
    path = Path(out)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise ParameterError("out", f"must end in {', '.join(FORMATS)}, got {str(path)!r}")
    imageio = _writer(path)
    width, height = view_size
    if ext == ".mp4" and (width % _MACRO_BLOCK or height % _MACRO_BLOCK):
        raise ParameterError("view_size", f"must be multiples of {_MACRO_BLOCK} px for .mp4, got {view_size!r}")
    indices = frame_indices(traj.t_s, fps) if ext != ".png" else np.array([traj.t_s.size - 1])
    panel_px = round(panel_width * height / 480.0)
    side = _Panel(traj, panel_px, height, title) if panel and panel_px > 0 else None
    with RigView(build_model(config), width, height, backend=backend) as view:
        used = view.backend

        def frame(k: int) -> np.ndarray:
            image = view.frame(traj.x_m[k], traj.xr_m[k], traj.pressure_pa[k])
            if side is None:
                return image
            strip = side.frame(k)
            if strip.shape[0] != height:  # matplotlib rounds the figure size: fit the strip
                extra = height - strip.shape[0]
                strip = (
                    strip[:height] if extra < 0 else np.pad(strip, ((0, extra), (0, 0), (0, 0)), constant_values=255)
                )
            out_img = np.concatenate([image, strip], axis=1)
            if ext == ".mp4" and out_img.shape[1] % _MACRO_BLOCK:
                pad = _MACRO_BLOCK - out_img.shape[1] % _MACRO_BLOCK
                out_img = np.pad(out_img, ((0, 0), (0, pad), (0, 0)), constant_values=255)
            return out_img

        path.parent.mkdir(parents=True, exist_ok=True)
        if ext == ".png":
            image = frame(int(indices[0]))
            imageio.imwrite(path, image)
            size = (image.shape[1], image.shape[0])
            rate = 0.0
        elif ext == ".gif":
            images = [frame(int(k)) for k in indices]
            imageio.mimwrite(path, images, duration=1000.0 / fps, loop=0)
            size = (images[0].shape[1], images[0].shape[0])
            rate = float(fps)
        else:
            writer = imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=_MACRO_BLOCK)
            try:
                for k in indices:
                    image = frame(int(k))
                    writer.append_data(image)
            finally:
                writer.close()
            size = (image.shape[1], image.shape[0])
            rate = float(fps)
    span = float(traj.t_s[indices[-1]] - traj.t_s[indices[0]])
    return RenderResult(path=path, frames=int(indices.size), fps=rate, duration_s=span, size=size, backend=used)
