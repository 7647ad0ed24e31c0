"""Figures and the comparison report of an optimised gait against the problem's own gait."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .canvas import new_figure
from .figures import axis_label, save_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_OPT, _BASE = "tab:red", "tab:blue"
# The gait an optimum is compared with is the problem's own ``gait:``, on the problem's robot:
# the paper's Fig. 5 gait only where a problem sets it (summary.json keeps the key
# ``paper_gait`` for it, which Result.load reads; the labels say what it is).
OWN_GAIT_LABEL = "own gait"


def failure_text(failures: list[str], hint: str = "") -> str:
    """An optimum's failed checks as one line (the CLI's error line and report.md's
    verification say the same), with
    the verification's hint (``gaitopt.optimize.verify.grid_hint``) after them if any."""
    return "; ".join(failures) + (f" ({hint})" if hint else "")


def _last_cycle(res, cycles_back: int = 1):
    n = res.time.size - 1
    k = res.samples_per_cycle
    sl = slice(n - k, n + 1) if k else slice(0, n + 1)
    t = res.time[sl]
    return sl, (t - t[0]) / (t[-1] - t[0])


def overlay_figure(result) -> Figure:
    """One cycle of the optimum against one steady cycle of the problem's gait."""
    base, orbit = result.baseline, result.verification.orbit
    if result.problem.spec.optimize.kind == "transient":
        return _transient_overlay(result)
    fig = new_figure(figsize=(9, 10), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    sb, pb = _last_cycle(base)
    so, po = slice(None), (orbit.time - orbit.time[0]) / (orbit.time[-1] - orbit.time[0])
    rows = [("dX", "forward speed"), ("M_Theta", "moment about (X, Z)")]
    for ax, (name, title) in zip(axes[:2], rows):
        ax.plot(pb, base[name][sb], color=_BASE,
                label=f"{OWN_GAIT_LABEL} ({base.frequency:.2f} Hz)")
        ax.plot(po, orbit[name][so], color=_OPT, label=f"optimised ({orbit.frequency:.2f} Hz)")
        ax.set_ylabel(axis_label(orbit, name))
        ax.set_title(title, loc="left", fontsize=10)
    ax = axes[2]
    j = int(np.argmax(np.max(np.abs(orbit.outputs["tau"]), axis=1)))
    name = orbit.joint_names[j] if orbit.joint_names else f"joint {j + 1}"
    ax.plot(pb, base.outputs["tau"][j, sb], color=_BASE)
    ax.plot(po, orbit.outputs["tau"][j, so], color=_OPT)
    for lim in (-result.limits.torque, result.limits.torque):
        ax.axhline(lim, color="k", ls=":", lw=1)
    ax.set_ylabel(f"$\\tau$ {name} [N·m]")
    ax.set_title(f"servo torque of the most loaded joint ({name}); dotted: limit", loc="left",
                 fontsize=10)
    ax = axes[3]
    ax.plot(pb, np.sum(base.outputs["joint_power"][:, sb], axis=0), color=_BASE)
    ax.plot(po, np.sum(orbit.outputs["joint_power"][:, so], axis=0), color=_OPT)
    ax.set_ylabel("total joint power [W]")
    ax.set_xlabel("phase of the cycle, t / T")
    axes[0].legend(loc="best", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig


def _transient_overlay(result) -> Figure:
    base, orbit = result.baseline, result.verification.orbit
    horizon = orbit.time[-1]
    fig = new_figure(figsize=(9, 7), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    keep = base.time <= horizon + 1e-12
    for ax, name in zip(axes, ("X", "dX", "M_Theta")):
        ax.plot(base.time[keep], base[name][keep], color=_BASE, label=OWN_GAIT_LABEL)
        ax.plot(orbit.time, orbit[name], color=_OPT, label="optimised")
        ax.set_ylabel(axis_label(orbit, name))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=9)
    axes[-1].set_xlabel(axis_label(orbit, "t") if "t" in orbit.units else "t [s]")
    return fig


def body_wave_figure(result, phases: int = 8) -> Figure:
    """Body midline at evenly spaced phases of a cycle, relative to the centre of mass and
    rotated by the mean pitch (the frame in which the travelling wave is seen)."""
    base, orbit = result.baseline, result.verification.orbit
    fig = new_figure(figsize=(10, 4.2), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    sb, _ = _last_cycle(base)
    for ax, res, sl, title, color in ((axes[0], base, sb, OWN_GAIT_LABEL, _BASE),
                                      (axes[1], orbit, slice(None), "optimised", _OPT)):
        pts = res.points[:, :, sl]
        idx = np.linspace(0, pts.shape[2] - 1, phases, endpoint=False).astype(int)
        pitch = float(np.mean(res["Theta"][sl]))
        c, s = math.cos(-pitch), math.sin(-pitch)
        n_body = len(res.joint_names) - (1 if "fins" in res.joint_names else 0)
        chain = slice(0, 2 + n_body)
        com = res.outputs["com"][:, sl]
        for k, i in enumerate(idx):
            x = pts[0, chain, i] - com[0, i]
            z = pts[1, chain, i] - com[1, i]
            xr, zr = c * x - s * z, s * x + c * z
            ax.plot(xr, zr, "-o", ms=2.5, color=color, alpha=0.25 + 0.75 * k / phases, lw=1.2)
        ax.set_aspect("equal")
        ax.set_title(f"{title}: {phases} phases of a cycle ({res.frequency:.2f} Hz)",
                     fontsize=10)
        ax.set_xlabel("along the body, from the centre of mass [m]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("across [m]")
    return fig


def write_figures(result, out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    paths = []
    for name, make in (("overlay.png", overlay_figure), ("body_wave.png", body_wave_figure)):
        paths.append(save_figure(make(result), out_dir / name))
    return paths


RACE_FILE = "race.gif"
RACE_SECONDS = 6.0       # of simulated time, from rest
RACE_FPS = 12.0


def write_race(result, out_dir: Path) -> Path | None:
    """``race.gif``: the problem's own gait and the optimum swimming side by side from rest (the
    first RACE_SECONDS s). None when the optimum has no run from rest (a periodic problem
    with ``verification.settle_cycles: 0``)."""
    from .animation import animate_race

    periodic = result.problem.spec.optimize.kind == "periodic"
    optimum = result.verification.settled if periodic else result.verification.orbit
    if optimum is None:
        return None
    return animate_race([(OWN_GAIT_LABEL, result.baseline), ("optimised", optimum)],
                        Path(out_dir) / RACE_FILE, fps=RACE_FPS, max_seconds=RACE_SECONDS,
                        mode=result.problem.spec.mode)


def parameter_values(values) -> str:
    """A CPG parameter group's values as a report shows them; an empty group (a one-link
    robot's phase lags) says so rather than leaving an empty cell."""
    return ", ".join(f"{v:.4g}" for v in values) or "none for this robot"


def _fmt(v: float | None, digits: int = 4) -> str:
    """A figure for the report; "—" for none (summary.json writes a NaN, e.g. the Strouhal
    number of a gait that does not move, as null)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.{digits}g}"


def report_markdown(summary: dict, problem_name: str, race: bool = False) -> str:
    """The comparison report, built from summary.json's content only (and, with ``race``,
    embedding race.gif)."""
    comp = summary["comparison"]
    base, opt = comp["paper_gait"], comp["optimised"]
    rows = [("forward speed", "forward_speed", "m/s"), ("vertical speed", "vertical_speed", "m/s"),
            ("frequency", "frequency", "Hz"), ("peak \\|M_Θ\\|", "peak_abs_moment", "N·m"),
            ("RMS M_Θ", "rms_moment", "N·m"), ("peak servo torque", "peak_servo_torque", "N·m"),
            ("peak joint speed", "peak_joint_speed", "rad/s"),
            ("energy per cycle (∫Σ\\|τφ̇\\|)", "energy_per_cycle", "J"),
            ("cost of transport E/(m g d)", "cost_of_transport", "—")]
    ver = summary["verification"]
    lines = [f"# {problem_name}: optimised gait vs the problem's own gait", "",
             f"Generated by `gaitopt optimize {summary['problem_file']}` (gaitopt "
             f"{summary['gaitopt_version']}). Status: **{summary['status']}** "
             f"(IPOPT: {summary['solver']['return_status']}, "
             f"{summary['solver']['iterations']} iterations"
             + (f" + {summary['solver']['refine_iterations']} refining the limits"
                if summary['solver'].get('refine_iterations') else "") + ", "
             f"{summary['solver']['solve_time_s']:.2f} s solve, "
             f"{summary['solver']['build_time_s']:.2f} s build).", "",
             f"Objective: `{summary['objective']['name']}`. " + (
                 "The own gait is the problem's `gait:` (the paper's only where the problem "
                 "sets the paper's values), simulated from rest until steady (last 3 "
                 "cycles); the optimum is its periodic orbit simulated by CVODES (the "
                 "verification run)." if summary["problem"]["optimize"].get("kind", "periodic")
                 == "periodic" else
                 "Both gaits start from rest; their figures are over the objective's final "
                 "window, the optimum's from its CVODES re-simulation."), "",
             f"| quantity | {OWN_GAIT_LABEL} | optimised | unit |", "|---|---|---|---|"]
    lines += [f"| {label} | {_fmt(base[key])} | {_fmt(opt[key])} | {unit} |"
              for label, key, unit in rows]
    lines += ["", "## Optimal CPG parameters", "", "| parameter | value | unit |", "|---|---|---|"]
    units = summary["parameter_units"]
    for name, values in summary["parameters"].items():
        lines.append(f"| {name} | {parameter_values(values)} | {units.get(name, '')} |")
    lines += ["", f"Active constraints: {', '.join(summary['active_constraints']) or 'none'}."]
    starts = summary.get("starts") or []
    if len(starts) > 1:
        lines += ["", "## Starts", "",
                  "The NLP was solved from the problem's gait and from each start of "
                  "`optimize.starts` (merged into the gait); the best successful solution is "
                  "the one verified and reported above.", "",
                  "| start | IPOPT | iterations | solve [s] | objective | speed [m/s] | |",
                  "|---|---|---|---|---|---|---|"]
        for s in starts:
            label = ", ".join(f"{k} = {v}" for k, v in s["start"].items()) or "the gait"
            lines.append(f"| {label} | {s['return_status']} | {s['iterations']} | "
                         f"{s['solve_time_s']:.2f} | {_fmt(s['objective'])} | "
                         f"{_fmt(s['speed'])} | {'**chosen**' if s.get('chosen') else ''} |")
    lines += ["", "## Verification", "",
              "The optimum re-simulated with CVODES (full CPG ODE, not the NLP's RK4) on a grid "
              f"finer than the shooting grid. Verified: **{ver['verified']}**.", "",
              "| check | value | tolerance |", "|---|---|---|"]
    for key, value in ver["figures"].items():
        tol = ver["tolerances"].get(key)
        lines.append(f"| {key} | {_fmt(value)} | {_fmt(tol) if tol is not None else ''} |")
    if ver["failures"]:
        lines += ["", "Failed: " + failure_text(ver["failures"], ver.get("hint", ""))]
    if ver.get("skipped"):
        lines += ["", "**Not checked:** " + "; ".join(ver["skipped"]) + "."]
    pl = summary.get("plausibility")
    if pl:
        lines += ["", "Plausibility (a flag, not a check): "
                  f"{_fmt(pl['body_lengths_per_cycle'], 3)} body lengths per cycle "
                  f"(L = {_fmt(pl['body_length'], 3)} m), Strouhal number "
                  f"{_fmt(pl['strouhal'], 3)}, cost of transport "
                  f"{_fmt(pl['cost_of_transport'], 3)}."
                  + ("" if not pl["warnings"] else
                     " **Warning:** " + "; ".join(pl["warnings"]) + ".")]
    lines += _limit_models_table(summary.get("limit_models") or [])
    lines += ["", "## Figures", "", "![overlay](overlay.png)", "", "![body wave](body_wave.png)",
              ""]
    if race:
        lines += [f"Both gaits from rest, the first {RACE_SECONDS:g} s of simulated time "
                  "(lanes offset for display):", "", f"![race]({RACE_FILE})", ""]
    return "\n".join(lines)


def _limit_models_table(rows: list[dict]) -> list[str]:
    """The optimum under each limit setting (``optimize.compare_limits``), as a table."""
    if not rows:
        return []

    def use(row, where):
        box, env = row[f"{where}_use_box"], row[f"{where}_use_envelope"]
        return "—" if box is None else f"{box:.4f} / {env:.4f}"

    lines = ["", "## Limit settings", "",
             "The same problem solved under box limits (|τ| ≤ τ_s and |φ̇| ≤ ω_0 apart), under "
             "the servo envelope (MODEL.md section 6) with a free start, and under the envelope "
             "with a start within limits. Servo use is the largest ratio to the limit on the "
             "verification's fine grid (box: max(|τ|/τ_s, |φ̇|/ω_0); envelope: the polygon), "
             "on the orbit and on the start from rest until steady.", "",
             "| limits | speed [m/s] | frequency [Hz] | binds | servo use on the orbit: box / "
             "envelope | from rest: box / envelope | CPG rise a [1/s] | BL/cycle | verified |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        verdict = "yes" if r["verified"] else "no: " + "; ".join(r["failures"])
        lines.append(f"| {r['setting']} | {r['speed_m_s']:.4f} | {r['frequency_Hz']:.3f} | "
                     f"{', '.join(r['binds']) or 'none'} | {use(r, 'orbit')} | "
                     f"{use(r, 'start')} | {r['convergence_rate_1_s']:.3g} | "
                     f"{r['body_lengths_per_cycle']:.3f} | {verdict} |")
    return lines
