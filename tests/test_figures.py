"""Figures and animation of a (short) real simulation of the shipped Fig. 5 problem."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from gaitopt.problem import problem_from_dict
from gaitopt.report.animation import animate, frame_indices
from gaitopt.report.figures import (fig5_figure, joints_figure, save_figure, simulation_figures,
                                    unit)
from gaitopt.simulate import simulate

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@pytest.fixture(scope="module")
def result():
    raw = yaml.safe_load((PROBLEMS / "paper_fig5.yaml").read_text())
    raw["simulation"]["duration"] = 2.0          # > 3 cycles at 1.65 Hz
    return simulate(problem_from_dict(raw, "paper_fig5.yaml (2 s)", PROBLEMS))


def test_simulation_figures_writes_two_pngs(result, tmp_path):
    out = tmp_path / "figs"                      # created by the call
    paths = simulation_figures(result, out, title="paper_fig5")
    assert paths == [out / "fig5.png", out / "joints.png"]
    for path in paths:
        assert path.stat().st_size > 10_000
        with Image.open(path) as im:
            assert im.format == "PNG"
            assert im.width > 500 and im.height > 500
            # not a blank canvas: plenty of non-white pixels
            assert np.mean(np.asarray(im.convert("L")) < 200) > 0.01


@pytest.mark.parametrize("dpi", [90, 120])
def test_save_figure_writes_what_savefig_writes(result, tmp_path, dpi):
    """save_figure draws a constrained-layout figure once on its own Agg canvas instead of
    calling savefig (which draws it twice): the file must stay the one savefig writes, byte
    for byte, at the default and another resolution (a changed matplotlib that lays out or
    encodes differently in the two paths fails here, not silently in a report)."""
    ours = save_figure(fig5_figure(result, "paper_fig5"), tmp_path / "ours.png", dpi=dpi)
    theirs = tmp_path / "theirs.png"
    fig5_figure(result, "paper_fig5").savefig(theirs, dpi=dpi)
    assert ours.read_bytes() == theirs.read_bytes()
    with pytest.raises(ValueError, match=r"\.png"):
        save_figure(fig5_figure(result), tmp_path / "fig.svg")


def test_fig5_panels_units_and_average_speed(result):
    fig = fig5_figure(result, cycles=3)
    axes = fig.axes
    assert len(axes) == 5
    assert axes[0].get_xlabel().endswith(f"[{result.units['X']}]")
    assert axes[0].get_ylabel().endswith(f"[{result.units['Z']}]")
    for ax, name in zip(axes[1:], ("F_X", "F_Z", "M_Theta", "dX")):
        assert ax.get_ylabel().endswith(f"[{unit(result, name)}]")
        np.testing.assert_array_equal(ax.lines[0].get_ydata(), result[name])
    assert unit(result, "M_Theta") == "N\u00b7m"           # "N*m" shown as N·m

    average = result.average_speed(3)["forward"]
    dashed = [line for line in axes[4].lines if line.get_linestyle() == "--"]
    assert len(dashed) == 1
    np.testing.assert_allclose(dashed[0].get_ydata(), average)
    legend = [t.get_text() for t in axes[4].get_legend().get_texts()]
    assert any(f"{average * 100:.2f} cm/s" in text and "3 cycles" in text for text in legend)


def test_joints_figure_one_line_per_joint(result):
    fig = joints_figure(result)
    n = len(result.joint_names)
    assert len(fig.axes) == 3
    for ax, name in zip(fig.axes, ("phi", "tau", "dphi")):
        assert len(ax.lines) == n
        assert ax.get_ylabel().endswith(f"[{unit(result, name)}]")
        np.testing.assert_array_equal(ax.lines[-1].get_ydata(), result.outputs[name][-1])
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == list(result.joint_names)


def test_frame_indices_follow_fps_and_speedup(result):
    dt = result.time[1] - result.time[0]
    index = frame_indices(result.time, fps=10, speedup=2.0, max_seconds=1.0)
    assert index.size == 6                                  # t = 0, 0.2, ..., 1.0
    np.testing.assert_allclose(result.time[index], np.arange(6) * 0.2, atol=dt / 2)
    assert frame_indices(result.time, fps=25).size == int(result.time[-1] * 25 + 1e-9) + 1
    with pytest.raises(ValueError):
        frame_indices(result.time, fps=0)


def test_animate_writes_a_gif_of_the_robot_moving(result, tmp_path):
    path = animate(result, tmp_path / "swim.gif", fps=10, max_seconds=1.0)
    assert path == tmp_path / "swim.gif"
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == 11                            # 0 .. 1 s at 10 fps
        assert im.info["duration"] == 100                   # ms per frame
        first = np.asarray(im.convert("RGB"))
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    assert first.shape == last.shape
    assert np.mean(np.any(first != last, axis=-1)) > 0.001  # the body moved, the clock ran


def test_animate_rejects_unknown_formats_and_mp4_without_ffmpeg(result, tmp_path,
                                                               monkeypatch):
    with pytest.raises(ValueError, match="unsupported"):
        animate(result, tmp_path / "swim.avi", max_seconds=0.5)
    monkeypatch.setattr("shutil.which", lambda name: None)
    with pytest.raises(ValueError, match="ffmpeg"):
        animate(result, tmp_path / "swim.mp4", max_seconds=0.5)
    assert list(tmp_path.iterdir()) == []
