"""Static figures of one simulation, as PNG files.

Figures are built on :class:`matplotlib.figure.Figure` directly (no pyplot, no global backend
state), so they can be drawn from any thread or process without a display. Axis labels take
their symbols and units from the result's metadata (:attr:`SimulationResult.labels` and
:attr:`SimulationResult.units`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .canvas import new_figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..simulate import SimulationResult

DPI = 120
PRETTY_UNITS = (("*", "\u00b7"), ("^2", "\u00b2"), ("^3", "\u00b3"))


def unit(result: SimulationResult, name: str) -> str:
    """The unit of output ``name`` as it should read on an axis ("N*m" -> "N·m").

    Parameters
    ----------
    result : SimulationResult
    name : str
        An output name, a key of ``result.units``.

    Returns
    -------
    str
    """
    text = result.units[name]
    for plain, pretty in PRETTY_UNITS:
        text = text.replace(plain, pretty)
    return text


def axis_label(result: SimulationResult, name: str, text: str | None = None) -> str:
    """An axis label "<symbol> [<unit>]" for output ``name``.

    Parameters
    ----------
    result : SimulationResult
    name : str
        An output name.
    text : str, optional
        Replaces the output's own label (its symbol) before the unit.

    Returns
    -------
    str
    """
    return f"{result.labels[name] if text is None else text} [{unit(result, name)}]"


def _time_panel(ax: Axes, result: SimulationResult, name: str, letter: str,
                title: str) -> None:
    """A scalar output against time, with a lettered title."""
    ax.plot(result.time, result[name], lw=1.2, color="C0")
    ax.set_ylabel(axis_label(result, name))
    ax.set_title(f"({letter}) {title}", loc="left", fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.set_xlim(result.time[0], result.time[-1])


def _speed_panel(ax: Axes, result: SimulationResult, cycles: int) -> None:
    """Forward speed against time, with its average over the last whole cycles."""
    _time_panel(ax, result, "dX", "e", "forward speed of the hinge J1")
    ax.lines[0].set_label(result.labels["dX"])
    try:
        window = result.window(cycles)
        average = result.average_speed(cycles)["forward"]
    except ValueError:       # shorter than one cycle: nothing to average over
        window = None
    if window is not None:
        t = result.time[window]
        used = round((t[-1] - t[0]) * result.frequency) if result.frequency > 0 else 0
        over = f"last {used} cycle{'s' if used != 1 else ''}" if used else "second half"
        ax.axhline(average, color="C3", ls="--", lw=1.2,
                   label=f"average over the {over}: {average * 100:.2f} cm/s")
        ax.axvspan(t[0], t[-1], color="C3", alpha=0.07, lw=0)
    ax.set_xlabel("$t$ [s]")
    ax.legend(loc="best", fontsize="small")


def fig5_figure(result: SimulationResult, title: str = "", cycles: int = 3) -> Figure:
    """The five panels of Ding et al. (2011), Fig. 5, for one simulation.

    (a) trajectory Z against X of the hinge J1; (b) F_X, (c) F_Z, (d) M_Theta and (e) the
    forward speed dX against time, the last with its average over the last whole cycles.

    Parameters
    ----------
    result : SimulationResult
    title : str, optional
        Figure title (e.g. the problem name).
    cycles : int, optional
        Number of whole cycles at the end of the run to average the forward speed over.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure(figsize=(7.5, 12.0), layout="constrained")
    axes = fig.subplots(5, 1)
    traj = axes[0]
    traj.plot(result["X"], result["Z"], lw=1.2, color="C0")
    traj.set_xlabel(axis_label(result, "X"))
    traj.set_ylabel(axis_label(result, "Z"))
    traj.set_title("(a) trajectory of the hinge J1, (X, Z)", loc="left", fontsize="medium")
    traj.grid(True, alpha=0.3)
    _time_panel(axes[1], result, "F_X", "b", "hydrodynamic force, X")
    _time_panel(axes[2], result, "F_Z", "c", "hydrodynamic force, Z")
    _time_panel(axes[3], result, "M_Theta", "d", "hydrodynamic moment about (X, Z)")
    _speed_panel(axes[4], result, cycles)
    for ax in axes[2:4]:
        ax.sharex(axes[1])
    axes[4].sharex(axes[1])
    for ax in axes[1:4]:
        ax.tick_params(labelbottom=False)
    if title:
        fig.suptitle(title)
    return fig


def joints_figure(result: SimulationResult, title: str = "") -> Figure:
    """Joint angles, servo torques and joint speeds against time, one line per joint.

    Parameters
    ----------
    result : SimulationResult
    title : str, optional
        Figure title (e.g. the problem name).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure(figsize=(7.5, 8.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    panels = (("phi", "joint angles"), ("tau", "servo torques"), ("dphi", "joint speeds"))
    for ax, (name, what), letter in zip(axes, panels, "abc"):
        series = np.atleast_2d(result.outputs[name])
        for row, joint in zip(series, result.joint_names):
            ax.plot(result.time, row, lw=1.1, label=joint)
        ax.set_ylabel(axis_label(result, name))
        ax.set_title(f"({letter}) {what}", loc="left", fontsize="medium")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("$t$ [s]")
    axes[-1].set_xlim(result.time[0], result.time[-1])
    axes[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), frameon=False,
                   ncol=max(1, len(result.joint_names)), fontsize="small",
                   borderaxespad=0.1, handlelength=1.5, columnspacing=1.0)
    if title:
        fig.suptitle(title)
    return fig


def save_figure(fig: Figure, path: Path, dpi: int = DPI) -> Path:
    """Write a figure as PNG (creating its folder).

    Drawn once: the figure is rendered on an Agg canvas at ``dpi`` (its layout engine, if
    any, runs in that draw) and the canvas's pixels written with
    :func:`matplotlib.image.imsave`, as ``savefig`` writes them. ``savefig`` of a figure with
    a layout engine (``layout="constrained"``, most figures here; the calibration's and the
    Pareto front's call ``tight_layout`` once, as they are built) draws it twice, once
    without rendering to run the layout and once to render: 0.08 s of CPU a figure of
    about 0.5 (docs/measurements.md, "A small job's own cost"); the file is byte-identical.
    The frame is the figure's own: a matplotlibrc's ``savefig.*`` settings (a tight
    bounding box, another face colour) do not apply, as in the animations' frames.

    The figure is not cleared after: its artists refer to each other, so the garbage
    collector frees them whether or not it is, and ``Figure.clear`` sets every axes up
    anew (0.03 s a figure; 25 Fig. 5 figures in one process peaked at 146 MB of memory
    cleared, 147 MB not).

    Raises
    ------
    ValueError
        ``path`` does not end in ``.png``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.image import imsave

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"{path}: save_figure writes PNG files only (.png)")
    path.parent.mkdir(parents=True, exist_ok=True)
    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(dpi)
    canvas.draw()
    imsave(path, canvas.buffer_rgba(), format="png", dpi=dpi)
    return path


def simulation_figures(result: SimulationResult, out_dir: str | Path, title: str = "",
                       cycles: int = 3) -> list[Path]:
    """Write the figures of one simulation as PNG files into ``out_dir``.

    Parameters
    ----------
    result : SimulationResult
    out_dir : str or Path
        Folder to write into (created if missing).
    title : str, optional
        Title on every figure (e.g. the problem name).
    cycles : int, optional
        Number of whole cycles at the end of the run to average the forward speed over.

    Returns
    -------
    list of Path
        ``fig5.png`` (Ding et al. 2011, Fig. 5 layout) and ``joints.png``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [save_figure(fig5_figure(result, title, cycles), out / "fig5.png"),
            save_figure(joints_figure(result, title), out / "joints.png")]
