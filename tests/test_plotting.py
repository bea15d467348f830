"""Tests of the figures (pm_mujoco.views.style and the per-feature figure modules) on short real runs."""

from __future__ import annotations

import struct

import matplotlib
import matplotlib.image
import pytest
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from controllers.presets import make_controller
from pm_mujoco.core.references import make_reference
from pm_mujoco.sim.rollout import run_closed_loop
from pm_mujoco.views.style import DPI, save_figure
from pm_mujoco.views.trajectories import plot_comparison, plot_trajectory


def _run(kind="ndobc", preset="100hz", reference="sine", duration_s=1.5):
    controller = make_controller(kind, preset=preset)
    return run_closed_loop(controller, make_reference(reference), duration_s=duration_s, on_divergence="return")


@pytest.fixture(scope="module")
def stable():
    traj = _run()
    assert not traj.diverged
    return traj


@pytest.fixture(scope="module")
def diverged():
    traj = _run(preset="paper")
    assert traj.diverged
    return traj


@pytest.fixture(scope="module")
def pid():
    return _run(kind="pid")


def _divergence_lines(ax):
    return [line for line in ax.get_lines() if line.get_gid() == "divergence"]


def _divergence_labels(fig):
    return [t for ax in fig.axes for t in ax.texts if t.get_gid() == "divergence-label"]


def _png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


# -- plot_trajectory -------------------------------------------------------------------------
def test_trajectory_figure_has_three_labelled_axes_with_legends(stable):
    fig = plot_trajectory(stable, title="a run")
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 3
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert "[mm]" in ylabels[0] and "position" in ylabels[0]
    assert "[mm]" in ylabels[1] and "error" in ylabels[1]
    assert "[kPa]" in ylabels[2] and "pressure" in ylabels[2]
    assert "[s]" in fig.axes[-1].get_xlabel()
    for ax in fig.axes:
        assert ax.get_legend() is not None
    legend_texts = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes]
    assert any("reference" in t for t in legend_texts[0])
    assert legend_texts[2] == ["applied", "commanded"]
    assert fig.get_suptitle() == "a run"
    # shared time axis
    assert fig.axes[0].get_shared_x_axes().joined(fig.axes[0], fig.axes[2])
    # position line in mm
    x_line = fig.axes[0].get_lines()[0]
    assert x_line.get_ydata()[-1] == pytest.approx(1e3 * stable.x_m[-1])
    # commanded pressure drawn dashed
    assert fig.axes[2].get_lines()[1].get_linestyle() == "--"
    assert not any(_divergence_lines(ax) for ax in fig.axes)


def test_fonts_are_readable(stable):
    fig = plot_trajectory(stable)
    fig.canvas.draw()  # materialise the ticks
    for ax in fig.axes:
        assert ax.yaxis.label.get_fontsize() >= 9
        for label in ax.get_yticklabels():
            assert label.get_fontsize() >= 9
        for text in ax.get_legend().get_texts():
            assert text.get_fontsize() >= 9
    w, h = fig.get_size_inches()
    assert 5 <= w <= 10 and 4 <= h <= 9


def test_default_title_from_meta(stable):
    fig = plot_trajectory(stable)
    assert stable.meta["controller"] in fig.get_suptitle()


def test_global_rcparams_untouched(stable):
    before = dict(matplotlib.rcParams)
    plot_trajectory(stable)
    assert dict(matplotlib.rcParams) == before


def test_diverged_marker(diverged):
    fig = plot_trajectory(diverged)
    red = to_rgba("red")
    for ax in fig.axes:
        lines = _divergence_lines(ax)
        assert len(lines) == 1
        assert to_rgba(lines[0].get_color()) == red
        assert lines[0].get_xdata()[0] == pytest.approx(diverged.divergence_time_s)
    labels = _divergence_labels(fig)
    assert len(labels) == 1
    assert labels[0].get_text() == f"diverged at t={diverged.divergence_time_s:.3f} s"


def test_png_written_at_150_dpi(stable, tmp_path):
    path = tmp_path / "run.png"
    plot_trajectory(stable, path)
    width, height = _png_size(path)
    assert (width, height) == (round(7.0 * DPI), round(6.0 * DPI))
    image = matplotlib.image.imread(path)
    assert image.shape[:2] == (height, width)


@pytest.mark.parametrize(("suffix", "magic"), [(".svg", b"<?xml"), (".pdf", b"%PDF")])
def test_vector_formats(stable, tmp_path, suffix, magic):
    path = tmp_path / f"run{suffix}"
    plot_trajectory(stable, path)
    assert path.read_bytes().startswith(magic)


def test_bad_inputs(stable, tmp_path):
    with pytest.raises(ValueError, match="path"):
        plot_trajectory(stable, tmp_path / "run.jpeg")
    with pytest.raises(ValueError, match="traj"):
        plot_trajectory({"t_s": []})
    with pytest.raises(ValueError, match="path"):
        save_figure(Figure(), tmp_path / "noext")


# -- plot_comparison ---------------------------------------------------------------------------
def test_comparison_overlays_runs_and_draws_reference_once(stable, pid, tmp_path):
    path = tmp_path / "cmp.png"
    fig = plot_comparison({"NDOBC": stable, "PID": pid}, path, title="comparison")
    assert len(fig.axes) == 3
    assert "[mm]" in fig.axes[0].get_ylabel() and "[mm]" in fig.axes[1].get_ylabel()
    assert "[kPa]" in fig.axes[2].get_ylabel()
    pos = fig.axes[0]
    refs = [line for line in pos.get_lines() if "reference" in str(line.get_label())]
    assert len(refs) == 1
    assert refs[0].get_linestyle() == "--" and to_rgba(refs[0].get_color()) == to_rgba("black")
    for ax in fig.axes:
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "NDOBC" in labels and "PID" in labels
    assert _png_size(path) == (round(7.0 * DPI), round(6.0 * DPI))


def test_comparison_panels_and_divergence(stable, diverged):
    fig = plot_comparison({"100hz": stable, "paper": diverged}, what=("error", "disturbance"))
    assert len(fig.axes) == 2
    assert "error" in fig.axes[0].get_ylabel() and "[N]" in fig.axes[1].get_ylabel()
    for ax in fig.axes:
        assert len(_divergence_lines(ax)) == 1
    labels = _divergence_labels(fig)
    assert len(labels) == 1 and labels[0].get_text().startswith("paper: diverged at t=")
    assert plot_comparison({"one": stable}, what="position").axes[0].get_legend() is not None


def test_comparison_bad_inputs(stable):
    with pytest.raises(ValueError, match="trajectories"):
        plot_comparison({})
    with pytest.raises(ValueError, match="trajectories"):
        plot_comparison({"x": object()})
    with pytest.raises(ValueError, match="what"):
        plot_comparison({"a": stable}, what=("speed",))
    with pytest.raises(ValueError, match="what"):
        plot_comparison({"a": stable}, what=())
    with pytest.raises(ValueError, match="what"):
        plot_comparison({"a": stable}, what=("error", "error"))


def test_error_panel_zooms_to_the_metrics_window(stable):
    """The start transient (15 mm) must not hide the tracking error after t = 1 s."""
    fig = plot_trajectory(stable)
    ax_e = fig.axes[1]
    e_mm = 1e3 * stable.error_m
    window = stable.t_s >= 1.0
    inside = float(abs(e_mm[window]).max())
    assert float(abs(e_mm).max()) > 3 * inside  # the transient is larger: the zoom applies
    low, high = ax_e.get_ylim()
    assert (low, high) == pytest.approx((-1.3 * inside, 1.3 * inside))
    assert any("clipped" in text.get_text() for text in ax_e.get_legend().get_texts())


def test_error_panel_not_zoomed_without_a_large_transient(stable):
    fig = plot_trajectory(stable, t_start_s=0.0)  # the whole run is the window
    low, high = fig.axes[1].get_ylim()
    e_mm = 1e3 * stable.error_m
    assert low <= float(e_mm.min()) and high >= float(e_mm.max())


def _tuning_result(runs):
    from pm_mujoco.design.tuning import TuningResult

    return TuningResult(
        gains={"kp": 1.0},
        cost_mm=0.0,
        worst_radius=0.5,
        radius_limit=0.95,
        evaluations=1,
        rejected=0,
        corner_median_rms_mm=0.0,
        corner_worst_rms_mm=0.0,
        step_corner_median_rms_mm=0.0,
        step_corner_worst_rms_mm=0.0,
        runs=tuple(runs),
    )


def test_tuning_verification_figure_draws_every_corner_its_median_and_the_spread_bound():
    import numpy as np

    from pm_mujoco.views.tuning_figures import VERIFICATION_FLOOR_MM, tuning_verification_figure

    sine = [0.04, 0.05, 0.06, 0.30]
    step = [1e-3, 2e-3, 0.0, float("nan")]  # a run held to rounding, and a safety stop
    runs = [("sine", f"c{i}", False, v) for i, v in enumerate(sine)]
    runs += [("step", f"c{i}", not np.isfinite(v), v) for i, v in enumerate(step)]
    fig = tuning_verification_figure(_tuning_result(runs), title="t", spread_limit=5.0, floor_mm=0.01)
    ax_sine, ax_step = fig.axes
    assert ax_sine.get_yscale() == "log" and "[mm]" in ax_sine.get_ylabel() and ax_step.get_xlabel()
    points, median, bound = ax_sine.get_lines()[:3]
    assert list(points.get_ydata()) == sine
    assert median.get_ydata()[0] == pytest.approx(0.055) and bound.get_ydata()[0] == pytest.approx(5 * 0.055 + 0.01)
    points, median, bound, stop = ax_step.get_lines()
    drawn = points.get_ydata()
    assert list(drawn[:3]) == [1e-3, 2e-3, VERIFICATION_FLOOR_MM] and np.isnan(drawn[3])
    assert median.get_ydata()[0] == pytest.approx(1e-3)  # the median of the three finite runs
    assert list(stop.get_xdata()) == [3] and stop.get_label() == "safety stop"
    labels = [t.get_text() for t in ax_step.get_legend().get_texts()]
    assert any("drawn at 1e-12" in t for t in labels) and any("5 x median + 0.01 mm" in t for t in labels)
