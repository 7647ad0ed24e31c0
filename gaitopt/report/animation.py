"""Animation of the robot swimming, as GIF (Pillow) or MP4 (ffmpeg).

The view has equal aspect (the body is not distorted) and a fixed width of about two and a
half body lengths. When the whole motion fits in it the view stays put; otherwise the camera
follows the hinge J1, keeping the head in the right part of the frame, and stops at the ends
of the path. The path traced by J1 is drawn dashed behind the robot.

What an animation needs is small (sample times, the drawing points, the joint names), so
``gaitopt simulate`` stores it in its result folder as ``animation.npz`` (:func:`save_motion`)
and ``gaitopt animate`` reads it back (:func:`load_motion`) instead of re-running the
simulation. Any other producer of trajectories (e.g. an optimiser) can write the same file.

The ``animation.npz`` format (NumPy ``.npz``, no pickled objects):

- ``time``: float, shape (n_samples,), increasing sample times [s];
- ``points``: float, shape (2, n_points, n_samples), the drawing points in the plane of
  motion [m] (head tip, J1, the joints to the tail tip, then fin root and fin tip if any);
- ``joint_names``: str, shape (n_joints,), e.g. J1..J4, fins;
- ``mode``: str, scalar: ``dolphin`` (the vertical plane X-Z) or ``fish`` (the horizontal
  plane X-Y);
- ``format``: int, scalar, the file format's version (1).
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from .canvas import new_figure

MOTION_FORMAT = 1
MOTION_FILE = "animation.npz"

# matplotlib is imported where a frame is drawn or written (gaitopt.report.canvas says why):
# reading, checking and counting a motion's frames need none of it
if TYPE_CHECKING:
    from matplotlib.animation import AbstractMovieWriter
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.text import Text

    from PIL import Image

    from ..simulate import SimulationResult

DPI = 100
MAX_FPS = 100            # a GIF's frame delay is in hundredths of a second
# The GIF writer keeps every frame in memory until it writes the file, about 1.2 MB per frame
# at this size (501 frames, 20 s at 25 fps, peaked at 660 MB measured): 1000 frames stay
# near 1.3 GB and take minutes to encode. Longer animations: raise the speed-up.
MAX_FRAMES = 1000
FIG_WIDTH = 8.0          # inches
VIEW_LENGTHS = 2.5       # width of the view, in body lengths
MARGINS = (0.75, 0.15, 0.5, 0.1)   # left, right, bottom, top [in]
HEAD_AT = 0.7            # where the followed hinge sits across the view, 0 = left, 1 = right


@dataclass(frozen=True)
class Motion:
    """The drawing data of one trajectory: all that :func:`animate` reads of a result.

    Attributes
    ----------
    time : ndarray, shape (n_samples,)
        Increasing sample times [s].
    points : ndarray, shape (2, n_points, n_samples)
        Drawing points [m], as :attr:`gaitopt.simulate.SimulationResult.points`.
    joint_names : tuple of str
    mode : str
        ``dolphin`` (vertical plane) or ``fish`` (horizontal plane).
    """

    time: np.ndarray
    points: np.ndarray = field(repr=False)
    joint_names: tuple[str, ...]
    mode: str = "dolphin"


def save_motion(result: SimulationResult | Motion, path: str | Path,
                mode: str | None = None) -> Path:
    """Write the drawing data of a result as ``.npz`` (the format in the module docstring).

    Parameters
    ----------
    result : SimulationResult or Motion
        Anything with ``time``, ``points`` and ``joint_names``.
    path : str or Path
        The file to write (``animation.npz`` in a result folder).
    mode : str, optional
        ``dolphin`` or ``fish``: the plane the motion is in; by default the result's own
        ``mode`` if it has one, else dolphin.

    Returns
    -------
    Path
    """
    path = Path(path)
    mode = mode or getattr(result, "mode", "dolphin")
    with path.open("wb") as fh:      # a file object: numpy would append .npz to a name
        np.savez_compressed(fh, format=np.int64(MOTION_FORMAT),
                            time=np.asarray(result.time, dtype=float),
                            points=np.asarray(result.points, dtype=float),
                            joint_names=np.asarray(list(result.joint_names), dtype=str),
                            mode=np.asarray(mode, dtype=str))
    return path


def load_motion(path: str | Path) -> Motion:
    """Read a file written by :func:`save_motion`, checking its contents.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Motion

    Raises
    ------
    ValueError
        A one-line message naming the file and what is wrong with it.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: file not found")
    try:
        # our own handle: np.load leaves the file it opened open when the zip is bad
        with path.open("rb") as fh, np.load(fh, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception as exc:           # zip, pickle or header errors: not our file
        raise ValueError(f"{path}: not a readable .npz file ({type(exc).__name__})") from None
    missing = sorted({"format", "time", "points", "joint_names", "mode"} - set(arrays))
    if missing:
        raise ValueError(f"{path}: missing array(s) {missing}")
    if int(arrays["format"]) != MOTION_FORMAT:
        raise ValueError(f"{path}: format {int(arrays['format'])}, expected {MOTION_FORMAT}")
    time, points = arrays["time"], arrays["points"]
    names = tuple(str(name) for name in np.atleast_1d(arrays["joint_names"]))
    mode = str(arrays["mode"])
    if time.ndim != 1 or time.size < 1 or not np.all(np.diff(time) > 0):
        raise ValueError(f"{path}: time: expected increasing sample times of shape "
                         f"(n_samples,), got shape {time.shape}")
    if points.ndim != 3 or points.shape[0] != 2 or points.shape[2] != time.size:
        raise ValueError(f"{path}: points: shape {points.shape}, expected "
                         f"(2, n_points, {time.size})")
    if not (np.all(np.isfinite(time)) and np.all(np.isfinite(points))):
        raise ValueError(f"{path}: non-finite time or points")
    if mode not in ("dolphin", "fish"):
        raise ValueError(f"{path}: mode: '{mode}' (valid: dolphin, fish)")
    motion = Motion(time=time, points=points, joint_names=names, mode=mode)
    try:
        _Layout.of(motion)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    return motion


@dataclass(frozen=True)
class _Layout:
    """Which drawing points (second axis of ``result.points``) make up which part."""

    n_body: int
    has_fins: bool

    @classmethod
    def of(cls, result: SimulationResult | Motion) -> "_Layout":
        has_fins = "fins" in result.joint_names
        layout = cls(len(result.joint_names) - (1 if has_fins else 0), has_fins)
        expected = 2 + layout.n_body + (2 if has_fins else 0)
        if result.points.shape[:2] != (2, expected):
            raise ValueError(f"result.points has shape {result.points.shape}; expected "
                             f"(2, {expected}, n_samples) for joints {result.joint_names}")
        return layout

    @property
    def body(self) -> slice:
        """J1 hinge, then the successive joints to the tail tip."""
        return slice(1, 2 + self.n_body)


@dataclass
class _Artists:
    head: Line2D
    body: Line2D
    fins: Line2D | None
    path: Line2D
    clock: Text

    def moving(self) -> list[Artist]:
        """The artists :func:`_update` changes."""
        return [a for a in (self.path, self.body, self.head, self.fins, self.clock)
                if a is not None]


def frame_count(span: float, fps: float, speedup: float = 1.0,
                max_seconds: float | None = None) -> float:
    """How many frames an animation of ``span`` seconds of motion has: a whole number up to
    :data:`MAX_FRAMES`, an estimate above (a float: ``inf`` for an absurd speed-up).

    Raises
    ------
    ValueError
        fps, speedup or max_seconds not positive and finite, or fps above :data:`MAX_FPS`.
    """
    for name, value in (("fps", fps), ("speedup", speedup), ("max_seconds", max_seconds)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be positive and finite (got {value})")
    if fps > MAX_FPS:
        raise ValueError(f"fps {fps:g} is above {MAX_FPS} (a GIF's frame delay is in whole "
                         "hundredths of a second)")
    end = span if max_seconds is None else min(span, max_seconds)
    ratio = end * fps / speedup               # may be inf for an absurd speed-up
    return float(math.floor(ratio + 1e-9) + 1) if ratio + 1 <= MAX_FRAMES else ratio + 1


def frame_indices(time: np.ndarray, fps: float, speedup: float = 1.0,
                  max_seconds: float | None = None) -> np.ndarray:
    """Sample indices, one per frame, nearest to the frame times.

    Frame k shows simulated time ``time[0] + k * speedup / fps``, so the animation plays
    ``speedup`` times faster than real time.

    Parameters
    ----------
    time : ndarray, shape (n_samples,)
        Increasing sample times [s].
    fps : float
        Frames per second of the animation.
    speedup : float, optional
        Simulated seconds per second of animation.
    max_seconds : float, optional
        Animate at most this much simulated time from the start [s]; all of it if None.

    Returns
    -------
    ndarray of int, shape (n_frames,)
        May repeat an index when the samples are sparser than the frames.

    Raises
    ------
    ValueError
        As :func:`frame_count`, or more than :data:`MAX_FRAMES` frames.
    """
    n_frames = frame_count(float(time[-1] - time[0]), fps, speedup, max_seconds)
    if n_frames > MAX_FRAMES:
        raise ValueError(f"{n_frames:.3g} frames asked for, at most {MAX_FRAMES} (raise the "
                         "speed-up, or lower fps or max_seconds)")
    frame_times = time[0] + np.arange(int(n_frames)) * speedup / fps
    index = np.interp(frame_times, time, np.arange(time.size))
    return np.rint(index).astype(int)


def _writer(path: Path, fps: float) -> AbstractMovieWriter:
    """The movie writer for the file's suffix."""
    from matplotlib.animation import FFMpegWriter, PillowWriter

    suffix = path.suffix.lower()
    if suffix == ".gif":
        return PillowWriter(fps=fps)
    if suffix == ".mp4":
        if shutil.which("ffmpeg") is None:
            raise ValueError(f"{path}: writing MP4 needs ffmpeg, which is not on PATH; "
                             "install it or write a .gif instead")
        return FFMpegWriter(fps=fps, codec="h264", extra_args=["-pix_fmt", "yuv420p"])
    raise ValueError(f"{path}: unsupported animation format '{path.suffix}' "
                     "(valid: .gif, .mp4 with ffmpeg)")


def _body_length(points: np.ndarray, layout: _Layout) -> float:
    """Head tip to tail tip along the chain in the first frame [m]."""
    chain = points[:, : 2 + layout.n_body, 0]
    return float(np.sum(np.hypot(*np.diff(chain, axis=1))))


def _view(points: np.ndarray, layout: _Layout) -> tuple[np.ndarray, float, tuple]:
    """Left x-limit per frame, the view width and the fixed z-limits.

    Parameters
    ----------
    points : ndarray, shape (2, n_points, n_frames)
    layout : _Layout
    """
    x, z = points
    width = VIEW_LENGTHS * _body_length(points, layout)
    margin = 0.1 * width
    lo, hi = x.min() - margin, x.max() + margin
    if hi - lo <= width:                       # everything fits: a still view
        left = np.full(x.shape[1], 0.5 * (lo + hi - width))
    else:                                      # follow J1, stopping at the ends of the path
        left = np.clip(x[1] - HEAD_AT * width, lo, hi - width)
    z_mid = 0.5 * (z.min() + z.max())
    half = max(0.5 * np.ptp(z) + margin, 0.15 * width)
    return left, width, (z_mid - half, z_mid + half)


def _figure(width: float, height: float) -> Figure:
    """A figure whose single axes has the view's aspect, in whole even pixels (for MP4)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    left, right, bottom, top = MARGINS
    ax_width = FIG_WIDTH - left - right
    fig_height = ax_width * height / width + bottom + top
    fig_height = 2 * round(fig_height * DPI / 2) / DPI
    fig = new_figure(figsize=(FIG_WIDTH, fig_height), dpi=DPI)   # the canvas is the frame
    FigureCanvasAgg(fig)
    fig.add_axes((left / FIG_WIDTH, bottom / fig_height, ax_width / FIG_WIDTH,
                  1 - (bottom + top) / fig_height))
    return fig


def _robot(ax: Axes, layout: _Layout, color: str = "C0", fin_color: str = "C1",
           path_color: str = "0.5", label: str | None = None,
           path_label: str | None = "path of J1", fin_label: str | None = "fins") -> _Artists:
    """One robot's artists (empty until updated) in the axes."""
    path, = ax.plot([], [], ls="--", lw=1.0, color=path_color, alpha=0.7, label=path_label)
    body, = ax.plot([], [], "-o", lw=3.0, ms=3.5, color=color, solid_capstyle="round",
                    label=label)
    head, = ax.plot([], [], "-", lw=7.0, color=color, solid_capstyle="round")
    fins = None
    if layout.has_fins:
        fins, = ax.plot([], [], "-", lw=2.5, color=fin_color, solid_capstyle="round",
                        label=fin_label)
    clock = ax.text(0.01, 0.97, "", transform=ax.transAxes, ha="left", va="top",
                    family="monospace")
    return _Artists(head, body, fins, path, clock)


def _axes_labels(ax: Axes, mode: str) -> None:
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("$x$ [m]")
    ax.set_ylabel("$y$ [m] (horizontal plane)" if mode == "fish" else "$z$ [m]")
    ax.grid(True, alpha=0.3)


def _draw(ax: Axes, layout: _Layout, mode: str = "dolphin") -> _Artists:
    """The robot's artists, empty until updated."""
    _axes_labels(ax, mode)
    art = _robot(ax, layout)
    ax.legend(loc="upper right", fontsize="small")
    return art


def _update(art: _Artists, layout: _Layout, points: np.ndarray, hinge: np.ndarray,
            k: int, t: float) -> None:
    """Move the artists to frame k (time t)."""
    x, z = points[0, :, k], points[1, :, k]
    art.head.set_data(x[:2], z[:2])
    art.body.set_data(x[layout.body], z[layout.body])
    if art.fins is not None:
        art.fins.set_data(x[-2:], z[-2:])
    art.path.set_data(hinge[0, : k + 1], hinge[1, : k + 1])
    art.clock.set_text(f"t = {t:.2f} s")


def animate(result: SimulationResult | Motion, path: str | Path, fps: float = 25,
            speedup: float = 1.0, max_seconds: float | None = None,
            mode: str | None = None) -> Path:
    """Write an animation of the robot swimming.

    Parameters
    ----------
    result : SimulationResult or Motion
        A simulation with drawing points (``result.points``), or its saved drawing data.
    path : str or Path
        Output file: ``.gif`` (Pillow, always available) or ``.mp4`` (needs ffmpeg).
    fps : float, optional
        Frames per second of the animation.
    speedup : float, optional
        Simulated seconds per second of animation (2 plays twice as fast as real time).
    max_seconds : float, optional
        Animate at most this much simulated time from the start [s]; all of it if None.
    mode : str, optional
        ``dolphin`` (vertical plane, axes x-z) or ``fish`` (horizontal plane, x-y); by default
        the result's own ``mode`` if it has one, else dolphin.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValueError
        An unsupported suffix, MP4 without ffmpeg, or what :func:`frame_indices` refuses
        (fps, speedup or max_seconds not positive, fps above MAX_FPS, too many frames).
    """
    path = Path(path)
    writer = _writer(path, fps)
    index = frame_indices(result.time, fps, speedup, max_seconds)
    layout = _Layout.of(result)
    points = result.points[:, :, index]
    hinge = points[:, 1, :]
    left, width, zlim = _view(points, layout)

    fig = _figure(width, zlim[1] - zlim[0])
    ax = fig.axes[0]
    art = _draw(ax, layout, mode or getattr(result, "mode", "dolphin"))
    ax.set_ylim(*zlim)

    def frame(k: int) -> None:
        ax.set_xlim(left[k], left[k] + width)
        _update(art, layout, points, hinge, k, float(result.time[index[k]]))

    _save(writer, fig, path, frame, index.size)
    return path


def animate_race(entries: Sequence[tuple[str, SimulationResult | Motion]], path: str | Path,
                 fps: float = 12, speedup: float = 1.0, max_seconds: float | None = None,
                 mode: str = "dolphin") -> Path:
    """Animate several robots swimming side by side from the same start, in one still view.

    Each entry is drawn in its own lane: its motion relative to its own start, shifted
    across the direction of travel by one lane per entry (a drawing offset only), so that
    the gaits race on the same x-axis. Frame k shows every entry at the same time
    ``k * speedup / fps``; the animation ends with the shortest entry, or at ``max_seconds``.

    Parameters
    ----------
    entries : sequence of (label, SimulationResult or Motion)
        The gaits to compare, with the same drawing layout (robot topology).
    path : str or Path
        ``.gif`` or ``.mp4`` (ffmpeg).
    fps, speedup, max_seconds : as :func:`animate`.
    mode : str
        The plane of motion, for the axis labels.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        No entries, entries of different layouts, or what :func:`animate` raises.
    """
    path = Path(path)
    writer = _writer(path, fps)               # refuses a bad suffix before any drawing
    race = _race(entries, fps, speedup, max_seconds, mode)
    if path.suffix.lower() == ".gif":
        _save_blitted_gif(race, path, fps)
    else:           # MP4: frames go through FFMpegWriter's pipe, not a public attribute
        _save(writer, race.fig, path, race.frame, race.n_frames)
    return path


@dataclass(frozen=True)
class _Race:
    """A race's figure in its still view, and how to move its robots to frame k."""

    fig: Figure
    frame: Callable[[int], None]
    n_frames: int
    moving: list[Artist]          # the artists ``frame`` changes


def _race(entries: Sequence[tuple[str, SimulationResult | Motion]], fps: float,
          speedup: float, max_seconds: float | None, mode: str) -> _Race:
    """The figure and frames of :func:`animate_race` (its arguments but the path)."""
    if not entries:
        raise ValueError("animate_race: no entries")
    layouts = {_Layout.of(result) for _, result in entries}
    if len(layouts) != 1:
        raise ValueError("animate_race: the entries draw different robots")
    layout = layouts.pop()
    end = min(float(r.time[-1] - r.time[0]) for _, r in entries)
    if max_seconds is not None:
        end = min(end, max_seconds)            # frame_indices refuses a non-positive one
    indices = [frame_indices(r.time, fps, speedup, end) for _, r in entries]
    n_frames = min(i.size for i in indices)    # equal, but for rounding at the very end
    frames = np.arange(n_frames) * speedup / fps
    # each lane relative to its own J1 at the start
    lanes = [r.points[:, :, i[:n_frames]] - r.points[:, 1:2, :1]
             for (_, r), i in zip(entries, indices)]
    length = _body_length(lanes[0], layout)
    spread = max(float(np.ptp(p[1])) for p in lanes)
    gap = max(0.6 * length, spread + 0.3 * length)
    for i, pts in enumerate(lanes):
        pts[1] -= i * gap
    xs = np.concatenate([p[0].ravel() for p in lanes])
    zs = np.concatenate([p[1].ravel() for p in lanes])
    margin = 0.15 * length
    xlim = (float(xs.min()) - margin, float(xs.max()) + margin)
    zlim = (float(zs.min()) - margin, float(zs.max()) + 2.5 * margin)
    fig = _figure(xlim[1] - xlim[0], zlim[1] - zlim[0])
    ax = fig.axes[0]
    _axes_labels(ax, mode)
    ax.set_xlim(*xlim)
    ax.set_ylim(*zlim)
    arts = [_robot(ax, layout, color=f"C{2 * i}", fin_color=f"C{2 * i + 1}",
                   path_color=f"C{2 * i}", label=label, path_label=None, fin_label=None)
            for i, (label, _) in enumerate(entries)]
    for art in arts[1:]:
        art.clock.set_visible(False)
    ax.legend(loc="upper right", fontsize="small")

    def frame(k: int) -> None:
        for art, pts in zip(arts, lanes):
            _update(art, layout, pts, pts[:, 1, :], k, float(frames[k]))

    return _Race(fig, frame, n_frames, [a for art in arts for a in art.moving()])


def _save(writer: AbstractMovieWriter, fig: Figure, path: Path,
          frame: Callable[[int], None], n_frames: int) -> None:
    """Draw frames 0..n_frames-1 with ``frame(k)`` and write them to ``path``.

    Not ``writer.saving()``: on an error or an interrupt its ``finish()`` would still encode
    every frame grabbed so far (seconds to minutes for a long GIF). Here the GIF's frames
    are dropped and ffmpeg is only closed; the caller removes the partial file."""
    import matplotlib as mpl
    from matplotlib.animation import PillowWriter

    path.parent.mkdir(parents=True, exist_ok=True)
    writer.setup(fig, str(path), dpi=DPI)
    with mpl.rc_context({"savefig.bbox": None}):     # as saving(): a fixed frame size
        try:
            for k in range(n_frames):
                frame(k)
                writer.grab_frame()
        except BaseException:
            if not isinstance(writer, PillowWriter):
                writer.finish()
            fig.clear()
            raise
        writer.finish()
    fig.clear()


class _Blitter:
    """Frames of a still view drawn by blitting: what stays put is drawn once.

    A full redraw (``savefig``, which :class:`matplotlib.animation.PillowWriter` does per
    frame) draws the figure's patch, then the axes' children sorted by zorder (stable, in the
    order they were added): the axis (grid, ticks, labels), the lines, the spines, the texts,
    the legend. Here everything from the first moving artist of that order onward (the
    *foreground*: the robots, but also the spines and the clock between them, and the *tail*
    below) is set animated, so that ``canvas.draw()`` renders the rest once as the
    background. A frame restores the background and draws the foreground on it, in the same
    order, then reads the canvas: the pixels a full redraw gives (``tests/test_cli_animate.py``
    checks it) at the cost of a few lines instead of the whole figure with its tick labels
    and text layout.

    The static artists drawn after the last moving one (the *tail*: the legend) are drawn
    once, onto a copy of the background, and their box of pixels kept. A frame whose robots,
    spines and clock left that box as it was in the background gets the kept box pasted in,
    which is what drawing the tail there again would give; only a frame that drew into the
    box draws the tail. Drawing the legend was about two thirds of a blitted frame's CPU (its
    text and boxes laid out again each time).

    Valid only while the axes' limits and the figure stay put (:func:`animate_race`).
    """

    def __init__(self, fig: Figure, moving: Sequence[Artist]):
        from operator import attrgetter

        (ax,) = fig.axes
        order = sorted((a for a in ax.get_children() if a is not ax.patch),
                       key=attrgetter("zorder"))        # Axes.draw's order (sort is stable)
        moving_ids = {id(a) for a in moving}
        if not moving_ids or not moving_ids <= {id(a) for a in order}:
            raise ValueError("_Blitter: the moving artists must be children of the axes")
        moving_at = [i for i, a in enumerate(order) if id(a) in moving_ids]
        self.foreground = order[moving_at[0]: moving_at[-1] + 1]
        self.tail = order[moving_at[-1] + 1:]
        for artist in self.foreground + self.tail:
            artist.set_animated(True)
        self.canvas = fig.canvas
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(fig.bbox)
        if self.tail:
            background = np.asarray(self.canvas.buffer_rgba()).copy()
            renderer = self.canvas.get_renderer()
            for artist in self.tail:
                artist.draw(renderer)
            drawn = np.asarray(self.canvas.buffer_rgba())
            self.box = self._pixel_box(self.tail, renderer, np.any(drawn != background, axis=-1))
            self.under_tail = background[self.box]
            self.tail_drawn = drawn[self.box].copy()
            self.canvas.restore_region(self.background)

    @staticmethod
    def _pixel_box(artists: Sequence[Artist], renderer,
                   changed: np.ndarray) -> tuple[slice, slice]:
        """The rows and columns of the canvas's buffer (top row first) that hold the artists'
        pixels: the box around both their window extents and the pixels their drawing changed
        on the background, grown by 2 px for antialiasing and the rounding. The extents alone
        miss what a user's matplotlibrc draws beyond them (a legend's shadow, an edge wider
        than 2 px); the changed pixels alone miss what was drawn in the background's own
        colour (a white legend box on white). An artist that draws nothing (hidden, or the
        axes' empty titles: an extent of no area at the top of the axes) adds nothing."""
        height, width = changed.shape
        boxes = []                               # (x0, x1, y0, y1), y up from the bottom
        for e in (a.get_window_extent(renderer) for a in artists if a.get_visible()):
            if e.width > 0 and e.height > 0:
                boxes.append((math.floor(e.x0), math.ceil(e.x1),
                              math.floor(e.y0), math.ceil(e.y1)))
        rows, cols = np.nonzero(changed)
        if rows.size:
            boxes.append((int(cols.min()), int(cols.max()) + 1,
                          height - int(rows.max()) - 1, height - int(rows.min())))
        if not boxes:
            return slice(0, 0), slice(0, 0)
        x0 = max(0, min(b[0] for b in boxes) - 2)
        x1 = min(width, max(b[1] for b in boxes) + 2)
        y0 = max(0, min(b[2] for b in boxes) - 2)
        y1 = min(height, max(b[3] for b in boxes) + 2)
        return slice(height - y1, height - y0), slice(x0, x1)

    def frame(self) -> np.ndarray:
        """The current frame: uint8, shape (height, width, 4), RGBA, a view of the canvas
        (overwritten by the next frame)."""
        self.canvas.restore_region(self.background)
        renderer = self.canvas.get_renderer()
        for artist in self.foreground:
            artist.draw(renderer)
        pixels = np.asarray(self.canvas.buffer_rgba())
        if self.tail:
            if np.array_equal(pixels[self.box], self.under_tail):
                pixels[self.box] = self.tail_drawn      # what drawing the tail gives there
            else:
                for artist in self.tail:
                    artist.draw(renderer)
        return pixels


def _gif_frame(rgba: np.ndarray) -> Image.Image:
    """A frame as :class:`matplotlib.animation.PillowWriter` keeps it: RGB when opaque (which
    Pillow turns into a GIF palette better), else RGBA; a copy of ``rgba``."""
    from PIL import Image

    image = Image.fromarray(rgba)                # shape (h, w, 4) uint8: RGBA
    return image.convert("RGB") if rgba[..., 3].min() == 255 else image.copy()


def _save_blitted_gif(race: _Race, path: Path, fps: float) -> None:
    """Write a race's frames, blitted (:class:`_Blitter`), as a GIF the way
    :class:`matplotlib.animation.PillowWriter` does (same frames, frame duration, loop).

    As :func:`_save`: on an error or an interrupt the frames drawn so far are dropped
    unencoded, nothing is written, and the caller removes a partial file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        blitter = _Blitter(race.fig, race.moving)
        frames = []
        for k in range(race.n_frames):
            race.frame(k)
            frames.append(_gif_frame(blitter.frame()))
        frames[0].save(path, save_all=True, append_images=frames[1:],
                       duration=int(1000 / fps), loop=0)
    finally:
        race.fig.clear()
