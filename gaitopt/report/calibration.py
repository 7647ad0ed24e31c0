"""Figure of a calibration: the fitted orbits' M_Theta against the simulation, and residuals."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .canvas import new_figure
from .figures import save_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..calibrate import CalibrationResult

DPI = 110


def calibration_figure(result: "CalibrationResult") -> Figure:
    """(a) M_Theta over one cycle of each fitted orbit (the NLP's RK4 samples); (b) relative
    residual of every target at the estimates and at the fit (NLP and simulation), with the
    tolerance band."""
    cal, fit = result.calibration, result.fit
    fig = new_figure(figsize=(10, 3.8))
    ax, bx = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.2, 1]})
    for mode, M in fit.moments.items():
        phase = np.arange(M.size) / M.size
        ax.plot(phase, M, "-", lw=1.5, label=f"{mode} (fitted orbit)")
        k = fit.peak_index.get(mode)
        if k is not None:
            ax.plot(phase[k], M[k], "o", color="k", ms=4)
    ax.set_xlabel("phase of the cycle, t ν")
    ax.set_ylabel("$M_\\Theta$ [N·m]")
    ax.set_title("(a) moment about (X, Z) on the fitted orbits", fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    names = list(cal.spec.targets)
    x = np.arange(len(names))
    before = [(fit.initial_quantities[n] - cal.spec.targets[n].value) / cal.spec.targets[n].value
              for n in names]
    bx.bar(x - 0.27, np.array(before) * 100, 0.27, label="estimates (NLP)", color="0.7")
    bx.bar(x, np.array([result.residuals[n] for n in names]) * 100, 0.27, label="fit (NLP)")
    bx.bar(x + 0.27, np.array([result.residuals_simulated[n] for n in names]) * 100, 0.27,
           label="fit (simulation from rest)")
    for i, n in enumerate(names):
        tol = cal.spec.targets[n].tolerance * 100
        bx.fill_between([i - 0.45, i + 0.45], -tol, tol, color="C2", alpha=0.12, lw=0)
    bx.axhline(0, color="k", lw=0.8)
    bx.set_xticks(x, [n.replace("_", " ") for n in names], fontsize="small")
    bx.set_ylabel("relative residual [%]")
    bx.set_title("(b) residuals (green: tolerance)", fontsize="medium")
    bx.legend(fontsize="x-small")
    bx.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def write_calibration_figure(result: "CalibrationResult", out_dir: str | Path) -> Path:
    return save_figure(calibration_figure(result), Path(out_dir) / "calibration.png", DPI)
