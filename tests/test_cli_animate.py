"""`gaitopt animate RESULT_DIR`: animates what `gaitopt simulate` saved, never re-simulating."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from gaitopt.cli import main
from gaitopt.output import MANIFEST, read_manifest
from gaitopt.report.animation import MOTION_FILE, load_motion

from .conftest import ROOT, error_line

@pytest.fixture(scope="module")
def result_dir(short_simulation):
    """A result folder of a short `gaitopt simulate` run of the shipped Fig. 5 problem
    (tests/conftest.py)."""
    return short_simulation


def test_simulate_saves_the_drawing_data(result_dir):
    motion = load_motion(result_dir / MOTION_FILE)
    csv = np.loadtxt(result_dir / "trajectory.csv", delimiter=",", skiprows=1)
    header = (result_dir / "trajectory.csv").read_text().splitlines()[0].split(",")
    np.testing.assert_allclose(motion.time, csv[:, 0], rtol=1e-8)    # CSV has 9 digits
    assert motion.joint_names == ("J1", "J2", "J3", "J4", "fins")
    assert motion.mode == "dolphin"
    # head tip, J1, J2..J4 and the tail tip, fin root and tip
    assert motion.points.shape == (2, 8, motion.time.size)
    # point 1 is the hinge J1 = (X, Z) of the trajectory
    np.testing.assert_allclose(motion.points[0, 1], csv[:, header.index("X [m]")], atol=1e-8)
    np.testing.assert_allclose(motion.points[1, 1], csv[:, header.index("Z [m]")], atol=1e-8)


def test_animate_writes_a_gif_into_the_result_folder(result_dir, capsys, monkeypatch):
    from gaitopt import simulate as sim

    def no_simulation(*args, **kwargs):
        raise AssertionError("animate must not re-run the simulation")

    monkeypatch.setattr(sim.Simulator, "run", no_simulation)
    end = load_motion(result_dir / MOTION_FILE).time[-1]     # a whole number of samples
    gif = result_dir / "animation.gif"
    assert main(["animate", str(result_dir), "--fps", "10"]) == 0
    with Image.open(gif) as im:
        assert im.format == "GIF"
        assert im.n_frames == int(end * 10 + 1e-9) + 1
        assert im.info["duration"] == 100               # ms per frame at 10 fps
        first = np.asarray(im.convert("RGB"))
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    assert np.mean(np.any(first != last, axis=-1)) > 0.001   # the robot moved
    assert str(gif) in capsys.readouterr().out
    # nothing but the GIF was added (no scratch file left behind), and the result folder's
    # manifest lists it as gaitopt's (a later run may replace the folder)
    assert [p.name for p in result_dir.iterdir() if p.name.startswith(".")] == [MANIFEST]
    assert "animation.gif" in read_manifest(result_dir)["entries"]


def test_animate_out_speedup_and_max_seconds(result_dir, tmp_path):
    (result_dir / "animation.gif").unlink(missing_ok=True)
    out = tmp_path / "sub" / "swim.gif"
    assert main(["animate", str(result_dir), "--out", str(out), "--fps", "5",
                 "--speedup", "2", "--max-seconds", "0.8"]) == 0
    with Image.open(out) as im:
        assert im.n_frames == 3                         # t = 0, 0.4, 0.8 s
    assert sorted(p.name for p in out.parent.iterdir()) == ["swim.gif"]
    assert not (result_dir / "animation.gif").exists()


@pytest.mark.parametrize("setup, expect", [
    ("missing", "no such folder"),
    ("empty", "neither summary.json nor animation.npz"),
    ("summary_only", "has no animation.npz"),
    ("not_npz", "not a readable .npz"),
    ("bad_shape", "points: shape"),
], ids=lambda value: value if isinstance(value, str) and " " not in value else None)
def test_not_a_result_folder_is_one_line_exit_2(setup, expect, result_dir, tmp_path, capsys):
    folder = tmp_path / "folder"
    if setup != "missing":
        folder.mkdir()
    if setup in ("summary_only", "not_npz", "bad_shape"):
        (folder / "summary.json").write_text(json.dumps({"problem": {}}))
    if setup == "not_npz":
        (folder / MOTION_FILE).write_text("not a zip file")
    if setup == "bad_shape":
        with np.load(result_dir / MOTION_FILE) as data:
            arrays = dict(data)
        arrays["points"] = arrays["points"][:, :, :-1]
        np.savez(folder / MOTION_FILE, **arrays)
    before = sorted(tmp_path.rglob("*"))
    assert main(["animate", str(folder)]) == 2
    line = error_line(capsys)
    assert str(folder) in line and expect in line
    assert sorted(tmp_path.rglob("*")) == before          # nothing written


def test_the_manifest_records_the_size_of_each_animation_written_into_the_folder(
        result_dir, tmp_path):
    """animate's GIF is listed in the folder's manifest with its size, also when a second
    animate replaces it with one of another length (the size was recorded only the first
    time: a check of the folder's sizes would then call gaitopt's own file edited)."""
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(result_dir, folder)
    for seconds in ("0.2", "0.4"):
        assert main(["animate", str(folder), "--max-seconds", seconds]) == 0
        manifest = read_manifest(folder)
        assert "animation.gif" in manifest["entries"]
        assert manifest["sizes"]["animation.gif"] == (folder / "animation.gif").stat().st_size


def test_a_drawing_file_cut_short_is_one_line_from_the_program(result_dir, tmp_path):
    """As the program (whose warnings filter shows ResourceWarning), a cut-short
    animation.npz is one line: before, np.load left the file it had opened open when the
    zip failed, and two more lines ("ResourceWarning: unclosed file ...") followed it."""
    folder = tmp_path / "cut"
    folder.mkdir()
    (folder / "summary.json").write_text(json.dumps({"problem": {}}))
    data = (result_dir / MOTION_FILE).read_bytes()
    (folder / MOTION_FILE).write_bytes(data[: len(data) // 2])
    done = subprocess.run([sys.executable, "-m", "gaitopt.cli", "animate", str(folder)],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 2
    assert done.stderr.splitlines() == [f"gaitopt: error: {folder / MOTION_FILE}: not a "
                                        "readable .npz file (BadZipFile)"]


@pytest.mark.parametrize("name, expect", [("swim.avi", "unsupported animation format"),
                                          ("swim.mp4", "needs ffmpeg")])
def test_unwritable_formats_are_one_line_exit_2(name, expect, result_dir, tmp_path, capsys,
                                                monkeypatch):
    monkeypatch.setattr("shutil.which", lambda program: None)     # no ffmpeg
    out = tmp_path / name
    assert main(["animate", str(result_dir), "--out", str(out)]) == 2
    line = error_line(capsys)
    assert expect in line and str(out) in line
    assert list(tmp_path.iterdir()) == []


def test_race_draws_every_entry_in_its_lane_from_the_same_start(result_dir, tmp_path):
    """Two copies of one motion, the second shifted 1 m and 2 s (a different start):
    the race draws both relative to their own start, so their lanes are the same picture
    one lane apart; frames run to the shorter entry; different robots are refused."""
    from gaitopt.report.animation import Motion, animate_race

    motion = load_motion(result_dir / MOTION_FILE)
    shifted = Motion(motion.time + 2.0, motion.points + np.array([1.0, 0.0])[:, None, None],
                     motion.joint_names)
    half = motion.time.size // 2
    short = Motion(motion.time[:half], motion.points[:, :, :half], motion.joint_names)
    gif = animate_race([("a", motion), ("b", shifted), ("c", short)], tmp_path / "race.gif",
                       fps=10)
    with Image.open(gif) as im:
        assert im.n_frames == int(short.time[-1] * 10 + 1e-9) + 1
        frame = np.asarray(im.convert("RGB")).astype(int)
    # C0 (blue) and C2 (green) bodies both drawn: lanes of entries a and b
    blue = np.all(np.abs(frame - [31, 119, 180]) < 30, axis=-1)
    green = np.all(np.abs(frame - [44, 160, 44]) < 30, axis=-1)
    assert blue.sum() > 50 and green.sum() > 50
    # the same picture one lane lower: their columns coincide (same start, same motion)
    cols_b = np.flatnonzero(blue.any(axis=0))
    cols_g = np.flatnonzero(green.any(axis=0))
    assert abs(np.median(cols_b) - np.median(cols_g)) <= 2
    assert np.median(np.flatnonzero(green.any(axis=1))) > np.median(np.flatnonzero(
        blue.any(axis=1)))                              # b's lane below a's
    no_fins = Motion(motion.time, motion.points[:, :-2], motion.joint_names[:-1])
    with pytest.raises(ValueError, match="different robots"):
        animate_race([("a", motion), ("d", no_fins)], tmp_path / "x.gif")
    with pytest.raises(ValueError, match="no entries"):
        animate_race([], tmp_path / "y.gif")


def test_blitted_race_frames_are_the_full_redraw_pixel_for_pixel(result_dir):
    """race.gif's frames are blitted (the still view drawn once, the robots, spines, clock
    and legend drawn on it per frame, in a full redraw's order). Each one must equal what
    savefig's full redraw of the same figure gives at that moment (what PillowWriter grabbed
    before), in every pixel: both are the same Agg drawing calls onto the same background,
    so no antialiasing tolerance is needed. And the robots move: each lane's colour covers
    other pixels from one frame to the next (the clock alone, or robots left at their first
    pose, would not)."""
    import io

    import matplotlib as mpl

    from gaitopt.report.animation import DPI, Motion, _Blitter, _race

    motion = load_motion(result_dir / MOTION_FILE)
    faster = Motion(motion.time, motion.points * np.array([1.5, 1.0])[:, None, None],
                    motion.joint_names)
    race = _race([("a", motion), ("b", faster)], fps=10, speedup=1.0, max_seconds=None,
                 mode="dolphin")
    blitter = _Blitter(race.fig, race.moving)
    lanes = []
    with mpl.rc_context({"savefig.bbox": None}):           # as the movie writers save
        for k in range(race.n_frames):
            race.frame(k)
            blitted = blitter.frame().copy()
            buffer = io.BytesIO()
            race.fig.savefig(buffer, format="rgba", dpi=DPI)
            full = np.frombuffer(buffer.getvalue(), np.uint8).reshape(blitted.shape)
            assert np.array_equal(blitted, full), f"frame {k}: " \
                f"{np.any(blitted != full, axis=-1).sum()} pixels differ"
            rgb = blitted[..., :3].astype(int)
            lanes.append([np.all(np.abs(rgb - colour) < 30, axis=-1)
                          for colour in ([31, 119, 180], [44, 160, 44])])   # C0, C2
    race.fig.clear()
    assert race.n_frames == int(motion.time[-1] * 10 + 1e-9) + 1 > 5
    for k in range(1, race.n_frames):
        for before, now in zip(lanes[k - 1], lanes[k]):
            assert now.sum() > 50 and np.sum(before != now) > 20, k


@pytest.mark.parametrize("rc", [{}, {"legend.shadow": True}, {"patch.linewidth": 4.0}],
                         ids=["defaults", "legend shadow", "wide edges"])
def test_blitted_frames_through_the_legend_are_the_full_redraw(rc):
    """A line that sweeps across the axes passes under the legend in some frames and clear of
    it in others: the blitter pastes its kept legend pixels in the second kind only (the
    region check), draws the legend again in the first, and every frame equals savefig's
    full redraw in every pixel (the same Agg calls onto the same background), also under a
    user's matplotlibrc that draws beyond the legend's extent (its shadow, an edge wider than
    the box's 2 px margin: 211 and 88 pixels differed when the box was the extent alone)."""
    import io

    import matplotlib as mpl

    from gaitopt.report.animation import DPI, _Blitter, _figure

    with mpl.rc_context(rc):
        fig = _figure(4.0, 2.0)
        ax = fig.axes[0]
        ax.set_xlim(0.0, 4.0)
        ax.set_ylim(0.0, 2.0)
        ax.plot([0.0, 4.0], [1.0, 1.0], color="0.5", label="still")
        line, = ax.plot([], [], "-o", lw=3.0, color="C0", label="moving")
        clock = ax.text(0.01, 0.97, "", transform=ax.transAxes, va="top")   # as a race's
        # clear of the spines (a foreground artist: a box over one is never the background)
        ax.legend(loc="upper right", bbox_to_anchor=(0.9, 0.95), fontsize="small")
        blitter = _Blitter(fig, [line, clock])
        assert blitter.tail and blitter.tail[-1] is ax.get_legend()
        rows, cols = blitter.box                  # the legend's box only, not the axes' titles
        assert rows.stop - rows.start < 80 and cols.stop - cols.start < 150
        legend = ax.get_legend()
        draws, redrawn = [], 0                    # the legend's draws; frames that drew it
        legend.draw = lambda renderer, draw=legend.draw: (draws.append(1), draw(renderer))[1]
        with mpl.rc_context({"savefig.bbox": None}):
            for x in np.linspace(0.2, 3.8, 9):                # left to right, under the legend
                line.set_data([x - 0.2, x + 0.2], [1.85, 1.85])
                clock.set_text(f"x = {x:.2f}")
                before = len(draws)
                blitted = blitter.frame().copy()
                redrawn += len(draws) > before    # (savefig's full redraw below draws it too)
                buffer = io.BytesIO()
                fig.savefig(buffer, format="rgba", dpi=DPI)
                full = np.frombuffer(buffer.getvalue(), np.uint8).reshape(blitted.shape)
                assert np.array_equal(blitted, full), f"x = {x}: " \
                    f"{np.any(blitted != full, axis=-1).sum()} pixels differ"
        fig.clear()
        assert 0 < redrawn < 9        # both kinds of frame: the legend pasted, and drawn again
