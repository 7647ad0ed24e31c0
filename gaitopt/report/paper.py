"""The reproduction report: ``gaitopt report paper`` regenerates ``results/paper/REPORT.md``.

One run simulates the paper's Fig. 5 (with an animation), runs the Fig. 6, 7 and 8 sweeps
(:mod:`gaitopt.sweep`, in parallel processes) and the calibration (:mod:`gaitopt.calibrate`),
checks every reported statement of the paper against the acceptance criteria of the
reproduction issue, and writes the report with its figures. Every number in the report comes
from that run; the only numbers written here are the paper's (quoted from MODEL.md section 5)
and the acceptance criteria.

The checks are pure functions of the computed numbers (``fig5_checks`` ... ``fig8_checks``),
so their PASS/FAIL logic can be tested on synthetic numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from matplotlib.figure import Figure

from .. import __version__
from ..sweep import dumps

# --------------------------------------------------------------------------- the paper
# MODEL.md section 5, "What the paper reports (the targets to reproduce)", quoted.
PAPER: dict[str, tuple[str, str]] = {
    "fig5": ("dolphin mode, 1.65 Hz, α = 0, from rest",
             "steady oscillation reached quickly; average forward speed **34.7 cm/s**; peak "
             "moment about (X, Z) **≈ 1 N·m**; small initial shock in F_X, F_Z"),
    "fig6": ("pectoral α varied; d_l < d_r",
             "large α: the robot descends; large α: near-circular path in the vertical plane; "
             "d_l ≠ d_r pitches more strongly than α"),
    "fig7": ("speed vs α",
             "vertical speed rises quickly with α, horizontal falls, resultant falls slightly"),
    "fig8": ("speed vs d = d_l = d_r (1..5), fish vs dolphin",
             "frequency and amplitude rise linearly with d; rest for d < 1; dolphin mode "
             "**6 % faster** than fish mode at d = 5; experiment agrees with simulation"),
}

# Acceptance criteria (the reproduction issue)
FIG5_SPEED = 0.347                 # m/s
FIG5_SPEED_TOLERANCE = 0.02        # relative
FIG5_MOMENT_RANGE = (0.8, 1.2)     # N*m
STEADY_BAND = 0.05                 # a cycle is steady within 5 % of the last cycle
STEADY_OSCILLATION_CYCLES = 5      # "a few cycles": the moment's oscillation
STEADY_SPEED_CYCLES = 10           # the cycle-mean speed (quadratic drag: slower)
FIG8_RATIO_RANGE = (1.04, 1.08)
REST_SPEED = 1e-6                  # m/s: "rests"
RESULTANT_SLIGHT = 0.5             # resultant's relative drop < this x the horizontal's
MONOTONE_SLACK = 1e-4              # relative: "non-increasing" allows this much noise
STRAIGHT_PITCH_RATE = 1e-4         # rad/s: below it the path is called straight (no radius)
# The Fig. 8 bound fits are local NLPs: each runs from these starting fin phases [rad], the
# best is kept and the spread of the starts' results is reported.
BOUND_STARTS = (-2.0, 0.0, 2.0)


@dataclass(frozen=True)
class Check:
    """One criterion: what is checked, our number(s), and the verdict (None: information)."""

    figure: str
    criterion: str
    value: str
    passed: bool | None

    def __post_init__(self) -> None:        # numpy booleans are not `True`
        if self.passed is not None:
            object.__setattr__(self, "passed", bool(self.passed))

    @property
    def verdict(self) -> str:
        return "—" if self.passed is None else ("PASS" if self.passed else "FAIL")


def settle_cycle(per_cycle: Sequence[float], band: float = STEADY_BAND) -> int:
    """The first cycle (1-based) from which every cycle's value stays within ``band`` of the
    last cycle's (relative)."""
    values = np.asarray(per_cycle, dtype=float)
    final = values[-1]
    inside = np.abs(values - final) <= band * abs(final)
    first = len(values)
    for i in range(len(values) - 1, -1, -1):
        if not inside[i]:
            break
        first = i
    return first + 1


def _strictly(values: Sequence[float], increasing: bool) -> bool:
    d = np.diff(np.asarray(values, dtype=float))
    return bool(np.all(d > 0) if increasing else np.all(d < 0))


def _nonincreasing(values: Sequence[float], slack: float = MONOTONE_SLACK) -> bool:
    v = np.asarray(values, dtype=float)
    return bool(np.all(np.diff(v) <= slack * np.abs(v[:-1])))


# --------------------------------------------------------------------------- the checks
def fig5_checks(speed: float, peak_moment: float, moment_per_cycle: Sequence[float],
                speed_per_cycle: Sequence[float]) -> list[Check]:
    """Fig. 5: forward speed, peak |M_Theta| over the run, and how fast it becomes steady."""
    rel = speed / FIG5_SPEED - 1
    lo, hi = FIG5_MOMENT_RANGE
    n_osc = settle_cycle(moment_per_cycle)
    n_speed = settle_cycle(speed_per_cycle)
    return [
        Check("Fig. 5", f"average forward speed 34.7 cm/s ± {FIG5_SPEED_TOLERANCE:.0%}",
              f"{speed * 100:.2f} cm/s ({rel:+.2%})", abs(rel) <= FIG5_SPEED_TOLERANCE),
        Check("Fig. 5", f"peak \\|M_Θ\\| in {lo}–{hi} N·m (whole run, start included)",
              f"{peak_moment:.3f} N·m", lo <= peak_moment <= hi),
        Check("Fig. 5", f"steady oscillation within a few cycles: each cycle's peak \\|M_Θ\\| "
                        f"within {STEADY_BAND:.0%} of the last one's from cycle ≤ "
                        f"{STEADY_OSCILLATION_CYCLES}, and the cycle-mean speed from cycle ≤ "
                        f"{STEADY_SPEED_CYCLES}",
              f"moment from cycle {n_osc}, speed from cycle {n_speed}",
              n_osc <= STEADY_OSCILLATION_CYCLES and n_speed <= STEADY_SPEED_CYCLES),
    ]


def fig6_checks(cases: Sequence[dict[str, float]]) -> list[Check]:
    """Fig. 6 from its cases: ``alpha``, ``d_left``, ``d_right``, ``pitch_rate`` [rad/s]
    (mean dTheta/dt at the end), ``speed`` [m/s] (resultant) and ``turned`` [rad] (Theta at
    the end: the angle the robot has turned through, Theta being continuous).

    "Large alpha" is the alpha case that pitches fastest. The paper gives neither its alphas
    nor its drives, so "d_l < d_r pitches more strongly than alpha" compares the strongest case
    of each control, in two readings: the pitch rate (per second) and the path's curvature
    (pitch rate / speed, per metre: how tightly the path bends, which is what Fig. 6 plots;
    the lower drive also swims slower)."""
    sym = sorted((c for c in cases if c["d_left"] == c["d_right"]), key=lambda c: c["alpha"])
    asym = sorted((c for c in cases if c["d_left"] < c["d_right"]),
                  key=lambda c: c["d_left"], reverse=True)
    rates = [abs(c["pitch_rate"]) for c in sym]
    top = int(np.argmax(rates))
    largest = sym[top]
    rising = _strictly(rates[: top + 1], increasing=True)
    bracketed = top < len(sym) - 1
    out = [
        Check("Fig. 6", "the pitch rate grows with α up to the strongest α, which lies inside "
                        "the sampled range (beyond it the fins brake more than they lift)",
              ", ".join(f"α = {c['alpha']:g}: {c['pitch_rate']:+.4f} rad/s" for c in sym)
              + f"; strongest α = {largest['alpha']:g} rad",
              rising and bracketed),
        Check("Fig. 6", "large α: the robot descends — as stated, our Z pointing up",
              f"α = {largest['alpha']:g} turns the nose {'up' if largest['pitch_rate'] > 0 else 'down'}"
              f" (pitch rate {largest['pitch_rate']:+.4f} rad/s): it "
              f"{'climbs' if largest['pitch_rate'] > 0 else 'descends'}",
              largest["pitch_rate"] < 0),
        Check("Fig. 6", "large α: the robot descends — read with the paper's Z pointing down "
                        "(our +Z is its −Z)",
              f"it {'descends' if largest['pitch_rate'] > 0 else 'climbs'} in that reading",
              largest["pitch_rate"] > 0),
        Check("Fig. 6", "large α: near-circular path (neutral buoyancy: steady pitch rate, "
                        "so a circle; closed within the run: turned ≥ 2π)",
              f"α = {largest['alpha']:g}: turned {largest['turned']:.2f} rad "
              f"({largest['turned'] / (2 * math.pi):.2f} turns)",
              abs(largest["turned"]) >= 2 * math.pi),
    ]
    if not asym:
        return out

    def curvature(c: dict[str, float]) -> float:
        return abs(c["pitch_rate"]) / c["speed"] if c["speed"] > 0 else 0.0

    for name, key, unit in (("pitch rate", lambda c: abs(c["pitch_rate"]), "rad/s"),
                            ("path curvature (pitch rate / speed)", curvature, "1/m")):
        best_a = max(sym, key=key)
        best_d = max(asym, key=key)
        out.append(Check(
            "Fig. 6", f"d_l < d_r pitches more strongly than α — by {name}: the strongest "
                      f"unequal drive (d_l = {asym[0]['d_left']:g} … "
                      f"{asym[-1]['d_left']:g}, d_r = {asym[0]['d_right']:g}) against the "
                      "strongest α",
            ", ".join(f"d_l = {c['d_left']:g}: {key(c):.4f}" for c in asym)
            + f" {unit}; strongest α ({best_a['alpha']:g} rad): {key(best_a):.4f} {unit}",
            key(best_d) > key(best_a)))
    return out


def fig7_checks(alpha: Sequence[float], forward: Sequence[float], vertical: Sequence[float],
                resultant: Sequence[float]) -> list[Check]:
    """Fig. 7: speeds [m/s] against alpha [rad] (ascending)."""
    a = np.asarray(alpha, dtype=float)
    order = np.argsort(np.abs(a))
    f, v, r = (np.asarray(x, dtype=float)[order] for x in (forward, vertical, resultant))
    span = f"\\|α\\| {abs(a[order][0]):g} → {abs(a[order][-1]):g} rad"
    drop_f = 1 - f[-1] / f[0]
    drop_r = 1 - r[-1] / r[0]
    return [
        Check("Fig. 7", "vertical speed grows with \\|α\\|",
              f"{span}: \\|vertical\\| {abs(v[0]) * 100:.2f} → {abs(v[-1]) * 100:.2f} cm/s",
              _strictly(np.abs(v), increasing=True)),
        Check("Fig. 7", "horizontal speed falls with \\|α\\|",
              f"{f[0] * 100:.2f} → {f[-1] * 100:.2f} cm/s ({-drop_f:+.1%})",
              _strictly(f, increasing=False)),
        Check("Fig. 7", f"resultant falls slightly: never rises, and drops by less than "
                        f"{RESULTANT_SLIGHT:g} × the horizontal's drop",
              f"{r[0] * 100:.2f} → {r[-1] * 100:.2f} cm/s ({-drop_r:+.1%})",
              _nonincreasing(r) and r[-1] < r[0] and drop_r < RESULTANT_SLIGHT * drop_f),
    ]


def fig8_checks(drive: Sequence[float], dolphin: Sequence[float], fish: Sequence[float],
                frequency: Sequence[float], d_low: float = 1.0) -> list[Check]:
    """Fig. 8: forward speeds [m/s] of both modes and the CPG frequency against the drive
    (the same ascending drives for both modes)."""
    d = np.asarray(drive, dtype=float)
    sd, sf, nu = (np.asarray(x, dtype=float) for x in (dolphin, fish, frequency))
    rest = d < d_low
    moving = ~rest
    i5 = int(np.argmax(d))
    ratio = sd[i5] / sf[i5]
    lo, hi = FIG8_RATIO_RANGE
    dm, num = d[moving], nu[moving]
    linear = np.polyfit(dm, num, 1) if dm.size >= 2 else np.array([0.0, 0.0])
    residual = float(np.max(np.abs(np.polyval(linear, dm) - num))) if dm.size >= 2 else 0.0
    return [
        Check("Fig. 8", f"rests for d < {d_low:g} (both modes: \\|speed\\| < {REST_SPEED:g} m/s)",
              ", ".join(f"d = {x:g}: {a:.1e} / {b:.1e} m/s" for x, a, b in
                        zip(d[rest], sd[rest], sf[rest])) or "no case below d_low",
              bool(rest.any()) and bool(np.all(np.abs(sd[rest]) < REST_SPEED))
              and bool(np.all(np.abs(sf[rest]) < REST_SPEED))),
        Check("Fig. 8", f"speed rises with d over {dm.min():g}..{dm.max():g}, both modes",
              f"dolphin {sd[moving][0] * 100:.1f} → {sd[moving][-1] * 100:.1f} cm/s, fish "
              f"{sf[moving][0] * 100:.1f} → {sf[moving][-1] * 100:.1f} cm/s",
              _strictly(sd[moving], True) and _strictly(sf[moving], True)),
        Check("Fig. 8", "the frequency rises linearly with d",
              f"ν = {linear[0]:.4f} d + {linear[1]:.4f} Hz (largest deviation "
              f"{residual:.1e} Hz)", residual < 1e-9 and linear[0] > 0),
        Check("Fig. 8", f"dolphin / fish speed at d = {d[i5]:g} in {lo}–{hi} (paper: 1.06)",
              f"{ratio:.4f} ({sd[i5] * 100:.2f} / {sf[i5] * 100:.2f} cm/s)", lo <= ratio <= hi),
    ]


# --------------------------------------------------------------------------- running it
@dataclass(frozen=True)
class ReportConfig:
    """What one report runs: the problem files and the animation's size."""

    fig5: Path
    fig6: Path
    fig7: Path
    fig8: Path
    calibration: Path
    calibrated_robot: Path | None = None     # the shipped calibrated robot, checked
    bounds: tuple[Path, ...] = ()            # bound problems for the Fig. 8 ratio
    bound_starts: tuple[float, ...] = BOUND_STARTS
    gif_seconds: float = 6.0
    gif_fps: float = 12.0

    @staticmethod
    def paper(problems: str | Path = "problems") -> "ReportConfig":
        d = Path(problems)
        return ReportConfig(d / "paper_fig5.yaml", d / "paper_fig6_angle_of_attack.yaml",
                            d / "paper_fig7_speed_vs_alpha.yaml",
                            d / "paper_fig8_fish_vs_dolphin.yaml", d / "calibrate_paper.yaml",
                            d / "robots" / "ding2011_calibrated.yaml",
                            (d / "bound_mode_ratio.yaml",
                             d / "bound_mode_ratio_added_mass.yaml"))


@dataclass
class Section:
    """The computed part of one figure's section."""

    name: str
    data: dict[str, Any]
    checks: list[Check]
    files: list[str] = field(default_factory=list)


Stage = Callable[[str], None]


def run_fig5(path: Path, out: Path, gif_seconds: float, gif_fps: float) -> Section:
    """Simulate the Fig. 5 problem; fig5.png, animation.gif, summary.json."""
    from ..problem import load_problem
    from ..simulate import dumps, simulate, summary
    from .animation import animate
    from .figures import fig5_figure

    problem = load_problem(path)
    res = simulate(problem)
    folder = out / "fig5"
    folder.mkdir(parents=True, exist_ok=True)
    data = summary(problem, res)
    (folder / "summary.json").write_text(dumps(data) + "\n")
    _save(fig5_figure(res, f"{problem.name} ({problem.robot.name})",
                      problem.simulation.average_cycles), folder / "fig5.png", dpi=100)
    animate(res, folder / "animation.gif", fps=gif_fps, max_seconds=gif_seconds)
    spc = res.samples_per_cycle
    n = (res.time.size - 1) // spc
    M, X = res["M_Theta"], res["X"]
    peaks = [float(np.max(np.abs(M[i * spc:(i + 1) * spc + 1]))) for i in range(n)]
    speeds = [float((X[(i + 1) * spc] - X[i * spc]) * res.frequency) for i in range(n)]
    fx = res["F_X"]
    info = {
        "problem_file": str(path), "robot": problem.robot.name,
        "forward_speed": data["average_speed"]["forward"],
        "vertical_speed": data["average_speed"]["vertical"],
        "peak_abs_moment": data["peak_abs_moment"],
        "peak_abs_moment_steady": data["peak_abs_moment_steady"],
        "peak_abs_F_X_first_cycle": float(np.max(np.abs(fx[: spc + 1]))),
        "peak_abs_F_X_last_cycle": float(np.max(np.abs(fx[-spc - 1:]))),
        "frequency": res.frequency, "duration": float(res.time[-1]), "cycles": n,
        "average_cycles": problem.simulation.average_cycles,
        "mean_pitch": data["mean_pitch"],
        "peak_servo_torque": max(data["peak_abs_joint_torque"].values()),
        "moment_per_cycle": peaks, "speed_per_cycle": speeds,
        "settle_cycle_moment": settle_cycle(peaks), "settle_cycle_speed": settle_cycle(speeds),
    }
    checks = fig5_checks(info["forward_speed"], info["peak_abs_moment"], peaks, speeds)
    return Section("fig5", info, checks, ["fig5/fig5.png", "fig5/animation.gif"])


def run_paper_sweep(path: Path, out: Path, folder: str, jobs: int):
    """Run a shipped sweep; its table ``sweep.csv`` (and, for a small sweep, the paths of
    its cases, ``trajectories.png``) into ``out/folder``."""
    from ..sweep import load_sweep, run_sweep
    from .sweep_figures import trajectories_figure

    sweep = load_sweep(path)
    result = run_sweep(sweep, jobs=min(jobs, len(sweep.cases)))
    target = out / folder
    target.mkdir(parents=True, exist_ok=True)
    result.save_csv(target / "sweep.csv")
    traj = trajectories_figure(result)
    if traj is not None:
        _save(traj, target / "trajectories.png", dpi=90)
    return result


def _rows(result) -> list[dict[str, Any]]:
    rows = result.rows()
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        raise RuntimeError(f"{result.sweep.path}: {len(failed)} case(s) failed, e.g. "
                           f"{failed[0]['error']}")
    return rows


def fig6_section(result, out: Path) -> Section:
    cases = []
    for case, row in zip(result.sweep.cases, _rows(result)):
        g = case.problem.gait
        cases.append({"alpha": g.angle_of_attack, "d_left": g.drive.left,
                      "d_right": g.drive.right, "pitch_rate": row["pitch_rate"],
                      "turned": row["mean_pitch"], "speed": row["resultant_speed"],
                      "curvature": abs(row["pitch_rate"]) / row["resultant_speed"]
                      if row["resultant_speed"] > 0 else 0.0,
                      "radius": row["resultant_speed"] / abs(row["pitch_rate"])
                      if abs(row["pitch_rate"]) > STRAIGHT_PITCH_RATE else math.inf,
                      "vertical_speed": row["vertical_speed"]})
    duration = result.sweep.cases[0].problem.simulation.duration
    _save(fig6_pitch_figure(cases), out / "fig6" / "pitch.png")
    files = ["fig6/trajectories.png", "fig6/pitch.png", "fig6/sweep.csv"]
    return Section("fig6", {"cases": cases, "duration": duration,
                            "robot": result.sweep.cases[0].problem.robot.name},
                   fig6_checks(cases), files)


def fig7_section(result, out: Path) -> Section:
    rows = _rows(result)
    alpha = [r["gait.angle_of_attack"] for r in rows]
    data = {"alpha": alpha, "forward": [r["forward_speed"] for r in rows],
            "vertical": [r["vertical_speed"] for r in rows],
            "resultant": [r["resultant_speed"] for r in rows],
            "pitch_rate": [r["pitch_rate"] for r in rows],
            "duration": result.sweep.cases[0].problem.simulation.duration,
            "robot": result.sweep.cases[0].problem.robot.name}
    _save(fig7_figure(data), out / "fig7" / "fig7.png")
    return Section("fig7", data, fig7_checks(alpha, data["forward"], data["vertical"],
                                             data["resultant"]),
                   ["fig7/fig7.png", "fig7/sweep.csv"])


def fig8_section(result, out: Path) -> Section:
    rows = _rows(result)
    by_mode: dict[str, dict[float, dict]] = {}
    for r in rows:
        by_mode.setdefault(r["mode"], {})[float(r["gait.drive.both"])] = r
    drives = sorted(by_mode["dolphin"])
    data = {"drive": drives,
            "dolphin": [by_mode["dolphin"][d]["forward_speed"] for d in drives],
            "fish": [by_mode["fish"][d]["forward_speed"] for d in drives],
            "frequency": [by_mode["dolphin"][d]["frequency"] for d in drives],
            "duration": result.sweep.cases[0].problem.simulation.duration,
            "robot": result.sweep.cases[0].problem.robot.name}
    d_low = result.sweep.cases[0].problem.cpg.drive_low
    _save(fig8_figure(data), out / "fig8" / "fig8.png")
    return Section("fig8", data, fig8_checks(drives, data["dolphin"], data["fish"],
                                             data["frequency"], d_low),
                   ["fig8/fig8.png", "fig8/sweep.csv"])


def run_calibration_section(path: Path, out: Path, robot: Path | None) -> Section:
    """Run the calibration; its files into out/calibration; compare with the shipped robot."""
    from ..calibrate import load_calibration, report_markdown, run_calibration
    from ..problem import load_robot
    from ..simulate import dumps
    from .calibration import write_calibration_figure

    cal = load_calibration(path)
    result = run_calibration(cal)
    folder = out / "calibration"
    folder.mkdir(parents=True, exist_ok=True)
    data = result.to_json()
    (folder / "calibration.json").write_text(dumps(data) + "\n")
    (folder / "calibration.md").write_text(report_markdown(result))
    write_calibration_figure(result, folder)
    shipped = None
    if robot is not None and robot.is_file():
        fitted, _ = load_robot(robot)
        shipped = {}
        for p in cal.parameters:
            node: Any = fitted
            for part in p.robot_path.split("."):
                node = node[int(part)] if part.isdigit() else getattr(node, part)
            shipped[p.path] = float(node)
    data["shipped_robot"] = {"path": str(robot) if robot else None, "values": shipped,
                             "matches": None if shipped is None else all(
                                 math.isclose(shipped[k], v, rel_tol=1e-4)
                                 for k, v in result.fit.values.items())}
    checks = [Check("Calibration", f"{t['name']} = {t['target']:g}"
                                   f"{'' if t['unit'] == '1' else ' ' + t['unit']} within "
                                   f"±{t['tolerance']:.1%}",
                    f"{t['achieved_simulation']:.4g} ({t['residual_simulation']:+.2%})",
                    t["met"]) for t in data["targets"]]
    return Section("calibration", data, checks, ["calibration/calibration.png"])


def run_bound(path: Path, fig5: Path, starts: Sequence[float] = BOUND_STARTS) -> dict[str, Any]:
    """How large can the dolphin/fish ratio be made? Run a bound problem (a calibration whose
    only target is an unreachable ratio, see problems/bound_mode_ratio.yaml) from several
    starting fin phases; keep the largest ratio verified by simulation. Also simulate the
    Fig. 5 problem under the bound's model (its robot_overrides), to show what that model does
    to the paper's gait."""
    import copy

    from ..calibrate import calibration_from_dict, run_calibration
    from ..problem import _read_yaml, problem_from_dict
    from ..simulate import simulate

    raw = _read_yaml(path)
    runs = []
    for s in starts:
        variant = copy.deepcopy(raw)
        variant.setdefault("gait", {})["fin_phase"] = float(s)
        cal = calibration_from_dict(variant, f"{path} (start fin_phase {s:g})", path.parent)
        data = run_calibration(cal).to_json()
        ratio = next(t for t in data["targets"] if t["name"] == "speed_ratio_dolphin_fish")
        runs.append({"start_fin_phase": float(s), "ratio_nlp": ratio["achieved_nlp"],
                     "ratio_simulation": ratio["achieved_simulation"],
                     "ratio_at_estimates": ratio["at_estimates_nlp"],
                     "verified": data["verification"]["verified"],
                     "status": data["solver"]["return_status"],
                     "parameters": data["parameters"]})
    ok = [r for r in runs if r["verified"]] or runs
    best = max(ok, key=lambda r: r["ratio_simulation"])
    overrides = raw.get("robot_overrides") or {}
    fig5_raw = _read_yaml(fig5)
    fig5_raw["robot_overrides"] = {**(fig5_raw.get("robot_overrides") or {}),
                                   **copy.deepcopy(overrides)}
    problem = problem_from_dict(fig5_raw, f"{fig5} (the model of {path.name})", fig5.parent)
    fig5_speed = simulate(problem).average_speed(problem.simulation.average_cycles)["forward"]
    return {"problem_file": str(path), "name": raw.get("name", path.stem),
            "robot_overrides": overrides, "runs": runs, "best": best,
            "spread": max(r["ratio_simulation"] for r in ok)
            - min(r["ratio_simulation"] for r in ok),
            "fig5_speed_in_this_model": fig5_speed}


def bound_checks(bounds: Sequence[dict[str, Any]]) -> list[Check]:
    """Information rows (no verdict): the largest ratio each bound problem reaches."""
    out = []
    lo, hi = FIG8_RATIO_RANGE
    for b in bounds:
        best = b["best"]
        at = [f"{p['path'].removeprefix('robot_overrides.')} at {p['at_bound']}"
              for p in best["parameters"] if p["at_bound"]]
        model = ("with added mass" if (b["robot_overrides"].get("hydrodynamics") or {})
                 .get("added_mass") else "the paper's model")
        out.append(Check(
            "Fig. 8", f"the largest dolphin/fish ratio the parameters that tell the modes apart "
                      f"can give, {model} (`{Path(b['problem_file']).name}`)",
            f"{best['ratio_simulation']:.4f} ("
            f"{'reaches' if best['ratio_simulation'] >= lo else 'short of'} {lo:g}–{hi:g}); "
            + (", ".join(at) + " of the wide bounds" if at else "no bound active"),
            None))
    return out


# --------------------------------------------------------------------------- figures
def _save(fig: Figure, path: Path, dpi: int = 110) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig.savefig(path, dpi=dpi)
    finally:
        fig.clear()
    return path


def fig6_pitch_figure(cases: Sequence[dict[str, float]]) -> Figure:
    """Pitch rate and path curvature against each control: alpha (equal drives) and
    d_r - d_l (alpha = 0), on shared y-axes, so the strongest case of each can be compared."""
    fig = Figure(figsize=(9.0, 5.6), layout="constrained")
    axes = fig.subplots(2, 2, sharey="row")
    sym = sorted((c for c in cases if c["d_left"] == c["d_right"]), key=lambda c: c["alpha"])
    asym = sorted((c for c in cases if c["d_left"] != c["d_right"]),
                  key=lambda c: c["d_right"] - c["d_left"])
    zero = [c for c in sym if c["alpha"] == 0][:1]      # the common reference case
    series = ((sym, lambda c: c["alpha"], "angle of attack α [rad] (d_l = d_r)", "C0"),
              (zero + asym, lambda c: c["d_right"] - c["d_left"],
               "drive difference d_r − d_l (α = 0)", "C3"))
    rows = ((lambda c: abs(c["pitch_rate"]), "|pitch rate| [rad/s]"),
            (lambda c: abs(c["pitch_rate"]) / c["speed"] if c["speed"] > 0 else 0.0,
             "path curvature [1/m]"))
    for col, (group, x, xlabel, colour) in enumerate(series):
        for row, (y, ylabel) in enumerate(rows):
            ax = axes[row][col]
            if group:
                ax.plot([x(c) for c in group], [y(c) for c in group], "-o", ms=4,
                        color=colour)
            best = max((y(c) for c in sym), default=0.0)
            ax.axhline(best, color="C0", lw=0.8, ls="--",
                       label="strongest α" if col == 1 else None)
            ax.grid(True, alpha=0.3)
            if row == 1:
                ax.set_xlabel(xlabel)
            if col == 0:
                ax.set_ylabel(ylabel)
    axes[0][1].legend(fontsize="small", loc="lower right")
    axes[0][0].set_title("(a) pitching by the fins' angle of attack", fontsize="medium",
                         loc="left")
    right = f" (d_r = {asym[0]['d_right']:g})" if asym else ""
    axes[0][1].set_title(f"(b) pitching by unequal drives{right}", fontsize="medium",
                         loc="left")
    return fig


def fig7_figure(data: dict[str, Any]) -> Figure:
    """Horizontal, vertical and resultant speed against alpha (like the paper's Fig. 7)."""
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.subplots()
    a = np.asarray(data["alpha"])
    for key, label, style in (("forward", "horizontal (forward)", "-o"),
                              ("vertical", "vertical", "-s"),
                              ("resultant", "resultant", "-^")):
        ax.plot(a, np.asarray(data[key]) * 100, style, ms=4, label=label)
    ax.set_xlabel("angle of attack α [rad]")
    ax.set_ylabel("average speed [cm/s]")
    ax.set_title(f"speed against α (dolphin, d = 5; last 3 cycles before "
                 f"{data['duration']:g} s)", fontsize="medium", loc="left")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return fig


def fig8_figure(data: dict[str, Any]) -> Figure:
    """Forward speed against d for both modes, and their ratio (like the paper's Fig. 8)."""
    fig = Figure(figsize=(9.0, 3.8), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    d = np.asarray(data["drive"])
    ax.plot(d, np.asarray(data["dolphin"]) * 100, "-o", ms=4, label="dolphin mode")
    ax.plot(d, np.asarray(data["fish"]) * 100, "-s", ms=4, label="fish mode")
    ax.set_xlabel("drive d = d_l = d_r")
    ax.set_ylabel("average forward speed [cm/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title("(a) speed against drive", fontsize="medium", loc="left")
    moving = np.asarray(data["fish"]) > 0
    ratio = np.asarray(data["dolphin"])[moving] / np.asarray(data["fish"])[moving]
    bx.plot(d[moving], ratio, "-o", ms=4, label="gaitopt")
    bx.plot([d.max()], [1.06], "r*", ms=12, label="paper, d = 5")
    bx.axhspan(*FIG8_RATIO_RANGE, color="C2", alpha=0.15, label="acceptance")
    bx.axhline(1.0, color="k", lw=0.7)
    bx.set_xlabel("drive d")
    bx.set_ylabel("dolphin / fish speed")
    bx.grid(True, alpha=0.3)
    bx.legend(fontsize="small")
    bx.set_title("(b) dolphin over fish", fontsize="medium", loc="left")
    return fig


# --------------------------------------------------------------------------- the report
def _f(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


def unspecified(config: ReportConfig) -> list[str]:
    """What the paper leaves unspecified and how gaitopt chose: values read from the files."""
    from ..problem import load_problem, load_robot, provenance, _read_yaml

    p5 = load_problem(config.fig5)
    cpg, gait, robot, hyd = p5.cpg, p5.gait, p5.robot, p5.robot.hydrodynamics
    raw_robot = _read_yaml((config.fig5.parent / p5.spec.robot).resolve())
    sources = provenance(raw_robot)
    n_est = sum(s.startswith("estimate") for s in sources.values())
    n_fit = sum(s.startswith("fitted") for s in sources.values())
    n_paper = sum(s.startswith("paper") for s in sources.values())
    cal_raw = _read_yaml(config.calibration)
    est_robot, _ = load_robot((config.calibration.parent / str(cal_raw["robot"])).resolve())
    mass = robot.head.mass + sum(b.mass for b in robot.body) + (
        robot.fins.count * robot.fins.mass if robot.fins else 0)
    length = robot.head.length + sum(b.length for b in robot.body)
    lags = gait.phase_lags
    scales = cpg.amplitude_scales or []
    amp = [2 * s * cpg.amplitude(gait.drive.left) for s in scales]
    return [
        f"**The robot's parameters** (\"collected from the prototype\", not listed): "
        f"`{p5.spec.robot}` holds {len(sources)} values, {n_paper} from the paper, "
        f"{n_est} estimated (a {length:.2f} m, {mass:.2f} kg robot; each with its reasoning) "
        f"and {n_fit} fitted by the calibration (below).",
        f"**The CPG's constants**: Ijspeert et al. (2007)'s body values except the frequency "
        f"gain, chosen so that ν(5) = {cpg.frequency_gain:g}·5 + {cpg.frequency_offset:g} = "
        f"{cpg.frequency(5.0):.2f} Hz (the paper's Fig. 5 frequency at its maximum drive); "
        f"R(d) = {cpg.amplitude_gain:g} d + {cpg.amplitude_offset:g} rad.",
        f"**The joint amplitudes**: per-joint factors {scales} on R(d) (estimates), i.e. "
        f"joint amplitudes 2R_j = {', '.join(f'{a:.2f}' for a in amp)} rad at d = "
        f"{gait.drive.left:g} (J1..J4, fins).",
        f"**The body wave**: phase lags {lags} rad between neighbouring joints (estimated: "
        f"about half a wavelength along the body); the fins' phase ψ_f = {gait.fin_phase:g} "
        f"rad behind J1.",
        "**The CPG network** (the paper defers to Yu et al. 2010): one common frequency, a "
        "chain of L-R oscillator pairs with the lags as phase biases, the fins' pair coupled "
        "to J1's (MODEL.md section 4).",
        f"**The fins' moment in M_Θ**: included (`fin_moment_in_pitch: "
        f"{str(hyd.fin_moment_in_pitch).lower()}`); the paper's eq. (5) sums over the body "
        "links only.",
        f"**|v| in the drag law**: smoothed as sqrt(v² + ε²), ε = {hyd.smoothing_speed:g} m/s; "
        "no added mass (as the paper); still water.",
        f"**Buoyancy**: neutral (ratio {robot.buoyancy.ratio:g}) with the centre of buoyancy "
        f"at the centre of gravity (offset {robot.buoyancy.head_offset:g} m), as the paper "
        "says; nothing then restores pitch, so the mean pitch of a gait is set by its start "
        "(MODEL.md section 7).",
        "**Axes and signs**: X forward, Z up, Θ and α positive nose-up (MODEL.md section 1). "
        "The paper's \"large α descends\" with \"vertical speed rises\" reads as its Z "
        "pointing down: see Fig. 6.",
        "**Fish mode** (\"modelled in like manner\"): the same model in the horizontal plane; "
        "the head presents its lateral area "
        f"({est_robot.head.lateral_area:g} m² against {est_robot.head.normal_area:g} m² "
        "dorsoventral), the posterior links keep theirs (they turn with the plane of "
        "oscillation), the pectoral fins are edge-on and held, g acts out of the plane.",
        f"**Averages**: forward speed = ΔX/Δt over the last {p5.simulation.average_cycles} "
        f"whole cycles of a run from rest ({p5.simulation.duration:g} s for Fig. 5); the "
        "paper does not say how it averages.",
    ]


def _table(rows: list[list[str]], header: list[str]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def bounds_markdown(section: Section) -> list[str]:
    """The section "Can the model give dolphin mode +6 %?" from the bound fits."""
    lo, hi = FIG8_RATIO_RANGE
    bounds = section.data["bounds"]
    rows = []
    for b in bounds:
        best = b["best"]
        added = bool((b["robot_overrides"].get("hydrodynamics") or {}).get("added_mass"))
        values = "; ".join(
            f"`{p['path'].removeprefix('robot_overrides.')}` = {_f(p['fitted'])}"
            + (f" (**{p['at_bound']}**)" if p["at_bound"] else "") for p in best["parameters"])
        rows.append([f"`{Path(b['problem_file']).name}`",
                     "strip-theory added mass" if added else "the paper's (no added mass)",
                     f"{best['ratio_at_estimates']:.4f}", f"**{best['ratio_simulation']:.4f}**",
                     f"{b['spread']:.1e}", values,
                     f"{b['fig5_speed_in_this_model'] * 100:.2f}"])
    L = ["", "## Can the model give dolphin mode +6 %?", "",
         "Under MODEL.md section 5's fish mode the two modes share the posterior body (it "
         "turns with the plane of oscillation, so its links present the same areas) and differ "
         "only in the pectoral fins (flapping in the plane in dolphin mode; edge-on and held in "
         "fish mode) and in the head's area normal to the motion (dorsoventral against "
         "lateral). Each bound problem below is a calibration whose only target is an "
         "unreachable ratio, so the fit *maximises* dolphin/fish at d = 5 over those "
         "parameters within deliberately wide bounds (an NLP through both modes' periodic "
         "orbits, no pull towards the estimates), run from starting fin phases "
         + ", ".join(f"{r['start_fin_phase']:g}" for r in bounds[0]["runs"])
         + " rad; the largest ratio verified by simulation from rest is kept.", ""]
    L += _table(rows, ["problem", "model", "ratio at its start (NLP)", "largest ratio",
                       "spread over starts", "at the maximum (bounds hit in bold)",
                       "Fig. 5 gait in this model [cm/s]"])
    paper = [b for b in bounds if not (b["robot_overrides"].get("hydrodynamics") or {})
             .get("added_mass")]
    added = [b for b in bounds if b not in paper]
    text = []
    for b in paper:
        r = b["best"]["ratio_simulation"]
        text.append(f"In the paper's model the ratio reaches at most {r:.4f}"
                    + (f", short of {lo:g}, even with the differences at the edges of their "
                       "bounds: the paper's +6 % needs something the model does not contain."
                       if r < lo else f", which reaches {lo:g}–{hi:g}."))
    for b in added:
        r = b["best"]["ratio_simulation"]
        v = b["fig5_speed_in_this_model"]
        text.append(f"With strip-theory added mass (MODEL.md section 2, beyond the paper) the "
                    f"flapping fins get a reactive thrust and the ratio reaches {r:.4f}"
                    + (f" ({lo:g}–{hi:g} lies within reach)" if r >= lo else "")
                    + f"; but the same model slows the Fig. 5 gait of the calibrated robot to "
                    f"{v * 100:.2f} cm/s (paper: 34.7). Adopting added mass would mean "
                    "re-estimating and re-calibrating the robot under it: a modelling decision "
                    "for MODEL.md, not taken here.")
    return L + ["", " ".join(text)]


def report_markdown(sections: dict[str, Section], config: ReportConfig,
                    command: str = "gaitopt report paper") -> str:
    s5, s6, s7, s8, sc = (sections[k] for k in ("fig5", "fig6", "fig7", "fig8", "calibration"))
    order = ("fig5", "fig6", "fig7", "fig8", "bounds", "calibration")
    checks = [c for k in order if k in sections for c in sections[k].checks]
    n_pass = sum(c.passed is True for c in checks)
    n_fail = sum(c.passed is False for c in checks)
    cal = sc.data
    L: list[str] = [
        "# Reproduction of Ding et al. (2011), Figs. 5–8", "",
        f"Generated by `{command}` (gaitopt {__version__}); every number below was computed "
        "in that run. The paper's statements are quoted from MODEL.md section 5; the criteria "
        "are the reproduction issue's acceptance criteria.", "",
        f"**{n_pass} PASS, {n_fail} FAIL.**", "",
        "## Summary", ""]
    L += _table([[c.figure, c.criterion, c.value, f"**{c.verdict}**"] for c in checks],
                ["figure", "criterion", "gaitopt", "verdict"])

    # ---- calibration
    par_rows = [[f"`{p['path'].removeprefix('robot_overrides.')}`", p["unit"],
                 _f(p["estimate"]), _f(p["fitted"]),
                 f"{p['fitted_over_estimate']:.3f}" if p["fitted_over_estimate"] else "—",
                 f"[{_f(p['min'])}, {_f(p['max'])}]", p["at_bound"] or "no"]
                for p in cal["parameters"]]
    tgt_rows = [[t["name"], f"{_f(t['target'])}{'' if t['unit'] == '1' else ' ' + t['unit']}",
                 _f(t["at_estimates_nlp"]),
                 _f(t["achieved_nlp"]), _f(t["achieved_simulation"]),
                 f"{t['residual_simulation']:+.2%}", "yes" if t["met"] else "**no**"]
                for t in cal["targets"]]
    names = [p["path"] for p in cal["parameters"]]
    sens_rows = [[q] + [f"{row[n]:+.3f}" for n in names]
                 for q, row in cal["sensitivities"]["normalised"].items()]
    shipped = cal["shipped_robot"]
    L += ["", "## The robot and its calibration", "",
          f"The paper lists none of its robot's parameters. gaitopt estimates them "
          f"(`problems/robots/ding2011_estimated.yaml`) and fits the ones that matter with "
          f"`gaitopt calibrate {config.calibration}`: an NLP solved by IPOPT through the "
          f"dynamics (periodic orbits of dolphin and fish mode by multiple shooting, K = "
          f"{cal['transcription']['intervals']}, the CPG's closed-form limit cycle), least "
          f"squares on the relative residuals; status **{cal['status']}** "
          f"({cal['solver']['iterations']} IPOPT iterations, {cal['solver']['solves']} "
          f"solve(s)). The figures below use the calibrated robot "
          f"`{shipped['path']}`, written by that command"
          + ("" if shipped["matches"] is None else
             (" — its values match this run's fit." if shipped["matches"] else
              " — **its values do NOT match this run's fit: re-run the calibration with "
              "--write-robot**.")), ""]
    L += _table(par_rows, ["parameter", "unit", "estimate", "fitted", "fitted / estimate",
                           "bounds", "at bound"])
    L += [""]
    L += _table(tgt_rows, ["target", "value", "at estimates (NLP)", "fit (NLP)",
                           "fit (simulation from rest)", "residual", "met"])
    L += ["", "Normalised sensitivities (dy/y)/(dθ/θ) at the fit:", ""]
    L += _table(sens_rows, ["quantity"] + [f"`{n.removeprefix('robot_overrides.')}`"
                                           for n in names])
    ratio = next((t for t in cal["targets"] if t["name"] == "speed_ratio_dolphin_fish"), None)
    if ratio is not None and not ratio["met"]:
        s_ratio = cal["sensitivities"]["normalised"]["speed_ratio_dolphin_fish"]
        biggest = max(s_ratio.values(), key=abs)
        est = cal["verification"]["estimates"]
        text = (f"**The dolphin/fish ratio is not met.** The estimated robot gives "
                f"{est['dolphin']['forward_speed'] / est['fish']['forward_speed']:.4f}, the "
                f"fit {ratio['achieved_simulation']:.4f} against the paper's 1.06; the "
                f"ratio's largest normalised sensitivity to the fitted parameters is "
                f"{biggest:+.3f}. No other parameter of the paper's model reaches it either: "
                "see *Can the model give dolphin mode +6 %?* below.")
        if not any(p["path"].endswith("fins.area") for p in cal["parameters"]):
            text += (" The fins' area is therefore not fitted (the only target that would "
                     "set it is this one) and stays the estimate.")
        bound = [p for p in cal["parameters"] if p["at_bound"]]
        if bound:
            text += (" The fit pushed " + ", ".join(
                f"`{p['path'].removeprefix('robot_overrides.')}` to its {p['at_bound']} bound "
                f"({p['fitted_over_estimate']:.2f} × the estimate)" for p in bound)
                + " chasing this target; the calibrated robot carries the fitted values, "
                "marked in their source, into Figs. 5–8.")
        L += ["", text]
    L += ["", "![calibration](calibration/calibration.png)", "",
          "Details: `calibration/calibration.md`, `calibration/calibration.json`."]

    # ---- Fig. 5
    d = s5.data
    L += ["", "## Fig. 5: forward swimming from rest", "",
          f"**Paper** ({PAPER['fig5'][0]}): {PAPER['fig5'][1]}.", "",
          f"**gaitopt** (`{config.fig5}`, robot `{d['robot']}`, {d['duration']:g} s, "
          f"{d['frequency']:.2f} Hz): average forward speed {d['forward_speed'] * 100:.2f} cm/s "
          f"over the last {d['average_cycles']} cycles; peak \\|M_Θ\\| {d['peak_abs_moment']:.3f} "
          f"N·m over the run ({d['peak_abs_moment_steady']:.3f} N·m in the last cycles); peak "
          f"\\|F_X\\| {d['peak_abs_F_X_first_cycle']:.2f} N in the first cycle against "
          f"{d['peak_abs_F_X_last_cycle']:.2f} N in the last (the start-up shock); mean pitch "
          f"{d['mean_pitch']:+.4f} rad; peak servo torque {d['peak_servo_torque']:.2f} N·m. "
          f"Each cycle's peak \\|M_Θ\\| is within {STEADY_BAND:.0%} of its final value from "
          f"cycle {d['settle_cycle_moment']}, the cycle-mean speed from cycle "
          f"{d['settle_cycle_speed']} of {d['cycles']}.", "",
          "![Fig. 5](fig5/fig5.png)", "",
          f"![animation](fig5/animation.gif) (the first {config.gif_seconds:g} s)", ""]
    L += _table([[c.criterion, c.value, f"**{c.verdict}**"] for c in s5.checks],
                ["criterion", "gaitopt", "verdict"])

    # ---- Fig. 6
    d = s6.data
    rows6 = [[f"{c['alpha']:g}", f"{c['d_left']:g}", f"{c['d_right']:g}",
              f"{c['pitch_rate']:+.4f}", f"{c['turned']:.2f}",
              f"{c['speed'] * 100:.1f}", f"{c['curvature']:.3f}",
              "—" if math.isinf(c["radius"]) else f"{c['radius']:.2f}"] for c in d["cases"]]
    L += ["", "## Fig. 6: angle of attack and unequal drives", "",
          f"**Paper** ({PAPER['fig6'][0]}): {PAPER['fig6'][1]}.", "",
          f"**gaitopt** (`{config.fig6}`, robot `{d['robot']}`, {d['duration']:g} s from rest; "
          "pitch rate = mean dΘ/dt over the last 3 cycles; turned = Θ at the end; with "
          "neutral buoyancy the pitch rate is steady and the path a circle of radius "
          "speed / pitch rate, of curvature pitch rate / speed):", ""]
    L += _table(rows6, ["α [rad]", "d_l", "d_r", "pitch rate [rad/s]", "turned [rad]",
                        "speed [cm/s]", "curvature [1/m]", "circle radius [m]"])
    L += ["", "**Sign convention.** In gaitopt X points forward and Z up, and α > 0 lifts the "
          "fins' leading edge: the robot pitches nose-up and climbs. The paper writes that a "
          "large α makes the robot descend while (Fig. 7) the vertical speed rises with α; "
          "both hold together if its Z points down. The table above therefore reports both "
          "readings; the magnitudes do not depend on it.", "",
          "**Which cases.** The paper gives neither its angles of attack nor its unequal "
          "drives. The cases span both controls: α from 0 past the angle that pitches fastest, "
          "d_l from 4 down to the drive's lower saturation with d_r = 5. \"d_l < d_r pitches "
          "more strongly\" is then read for the strongest case of each, by pitch rate and by "
          "the path's curvature (the lower drive also swims slower, so its path bends more "
          "tightly at a lower pitch rate); both readings are reported.", "",
          "![Fig. 6](fig6/trajectories.png)", "",
          "![Fig. 6: pitch rate and curvature against each control](fig6/pitch.png)", ""]
    L += _table([[c.criterion, c.value, f"**{c.verdict}**"] for c in s6.checks],
                ["criterion", "gaitopt", "verdict"])

    # ---- Fig. 7
    d = s7.data
    rows7 = [[f"{a:g}", f"{f * 100:.2f}", f"{v * 100:.2f}", f"{r * 100:.2f}", f"{q:+.4f}"]
             for a, f, v, r, q in zip(d["alpha"], d["forward"], d["vertical"],
                                      d["resultant"], d["pitch_rate"])]
    L += ["", "## Fig. 7: speed against the angle of attack", "",
          f"**Paper** ({PAPER['fig7'][0]}): {PAPER['fig7'][1]}.", "",
          f"**gaitopt** (`{config.fig7}`, robot `{d['robot']}`, d = 5, averages over the last "
          f"3 cycles before {d['duration']:g} s; the robot keeps pitching, so the split into "
          "horizontal and vertical depends on when it is measured — see the problem file):", ""]
    L += _table(rows7, ["α [rad]", "horizontal [cm/s]", "vertical [cm/s]", "resultant [cm/s]",
                        "pitch rate [rad/s]"])
    L += ["", "![Fig. 7](fig7/fig7.png)", ""]
    L += _table([[c.criterion, c.value, f"**{c.verdict}**"] for c in s7.checks],
                ["criterion", "gaitopt", "verdict"])

    # ---- Fig. 8
    d = s8.data
    rows8 = [[f"{x:g}", f"{nu:.3f}", f"{a * 100:.2f}", f"{b * 100:.2f}",
              f"{a / b:.4f}" if b > 0 else "—"]
             for x, nu, a, b in zip(d["drive"], d["frequency"], d["dolphin"], d["fish"])]
    L += ["", "## Fig. 8: fish against dolphin mode", "",
          f"**Paper** ({PAPER['fig8'][0]}): {PAPER['fig8'][1]}.", "",
          f"**gaitopt** (`{config.fig8}`, robot `{d['robot']}`, {d['duration']:g} s from rest, "
          "α = 0; the experiment is not reproduced):", ""]
    L += _table(rows8, ["d", "ν [Hz]", "dolphin [cm/s]", "fish [cm/s]", "dolphin / fish"])
    L += ["", "![Fig. 8](fig8/fig8.png)", ""]
    L += _table([[c.criterion, c.value, f"**{c.verdict}**"] for c in s8.checks],
                ["criterion", "gaitopt", "verdict"])

    # ---- bounds on the ratio
    if "bounds" in sections:
        L += bounds_markdown(sections["bounds"])

    # ---- unspecified
    L += ["", "## What the paper leaves unspecified, and how gaitopt chose", ""]
    L += [f"- {item}" for item in unspecified(config)]
    L += ["", "## Files", "",
          "`fig5/` (summary.json, fig5.png, animation.gif), `fig6/`, `fig7/`, `fig8/` "
          "(sweep.csv and the figures above), `calibration/` "
          "(calibration.json, calibration.md, calibration.png), `report.json` (every number "
          "and verdict of this report, the bound fits' runs included).", ""]
    return "\n".join(L)


def build_report(config: ReportConfig, out: Path, jobs: int = 1,
                 stage: Stage | None = None) -> dict[str, Section]:
    """Run everything into ``out`` (which must exist) and write REPORT.md and report.json."""
    say = stage or (lambda text: None)
    sections: dict[str, Section] = {}
    say("Fig. 5: simulating and animating")
    sections["fig5"] = run_fig5(config.fig5, out, config.gif_seconds, config.gif_fps)
    say("Fig. 6: sweep")
    sections["fig6"] = fig6_section(run_paper_sweep(config.fig6, out, "fig6", jobs), out)
    say("Fig. 7: sweep")
    sections["fig7"] = fig7_section(run_paper_sweep(config.fig7, out, "fig7", jobs), out)
    say("Fig. 8: sweep")
    sections["fig8"] = fig8_section(run_paper_sweep(config.fig8, out, "fig8", jobs), out)
    say("calibration")
    sections["calibration"] = run_calibration_section(config.calibration, out,
                                                      config.calibrated_robot)
    if config.bounds:
        say("Fig. 8: bounds on the dolphin/fish ratio")
        bounds = [run_bound(b, config.fig5, config.bound_starts) for b in config.bounds]
        sections["bounds"] = Section("bounds", {"bounds": bounds}, bound_checks(bounds))
    (out / "REPORT.md").write_text(report_markdown(sections, config))
    summary = {"gaitopt_version": __version__,
               "checks": [{"figure": c.figure, "criterion": c.criterion, "value": c.value,
                           "verdict": c.verdict} for s in sections.values() for c in s.checks],
               "sections": {k: s.data for k, s in sections.items()}}
    (out / "report.json").write_text(dumps(summary) + "\n")
    return sections
