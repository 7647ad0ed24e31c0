"""`gaitopt report paper`: the PASS/FAIL logic on synthetic numbers, and the building blocks
on a tiny configuration (short runs, few cases; not the full report)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from gaitopt.cli import main
from gaitopt.report.paper import ReportConfig
from gaitopt.reproduction import build_report
from gaitopt.report.paper_checks import (fig5_checks, fig6_checks, fig7_checks, fig8_checks,
                                         settle_cycle)

from .conftest import PROBLEMS


def verdicts(checks) -> list[bool | None]:
    return [c.passed for c in checks]


# --------------------------------------------------------------------------- the logic
def test_settle_cycle_is_the_first_cycle_that_stays_in_the_band():
    assert settle_cycle([0.0, 0.5, 0.96, 1.0, 1.0]) == 3
    assert settle_cycle([1.0, 0.5, 0.99, 1.0]) == 3          # leaves the band, comes back
    assert settle_cycle([1.0, 1.0]) == 1
    assert settle_cycle([0.2, 0.94, 1.0], band=0.05) == 3


STEADY = [0.9, 1.0, 1.0, 1.0, 1.0, 1.0]


@pytest.mark.parametrize("speed,peak,moment,speeds,expected", [
    (0.347, 1.0, STEADY, STEADY, [True, True, True]),
    (0.3539, 0.81, STEADY, STEADY, [True, True, True]),          # +1.99 %, in the band
    (0.3545, 1.0, STEADY, STEADY, [False, True, True]),          # +2.2 %
    (0.3390, 1.0, STEADY, STEADY, [False, True, True]),          # -2.3 %
    (0.347, 0.79, STEADY, STEADY, [True, False, True]),
    (0.347, 1.21, STEADY, STEADY, [True, False, True]),
    (0.347, 1.0, [0.5] * 6 + [1.0] * 3, STEADY, [True, True, False]),   # moment: cycle 7
    (0.347, 1.0, STEADY, [0.5] * 10 + [1.0] * 3, [True, True, False]),  # speed: cycle 11
], ids=["exact", "edges", "fast", "slow", "low_peak", "high_peak", "slow_moment",
        "slow_speed"])
def test_fig5_verdicts(speed, peak, moment, speeds, expected):
    assert verdicts(fig5_checks(speed, peak, moment, speeds)) == expected


def case6(alpha, d_left, rate, turned, d_right=5.0, speed=0.3):
    return {"alpha": alpha, "d_left": d_left, "d_right": d_right, "pitch_rate": rate,
            "turned": turned, "speed": speed}


def test_fig6_verdicts_with_both_sign_readings():
    # alpha peaks inside the range (0.8), beyond it falls (1.2)
    sym = [case6(0.0, 5, 0.0, 0.0), case6(0.4, 5, 0.05, 3.0), case6(0.8, 5, 0.07, 7.0),
           case6(1.2, 5, 0.06, 6.5)]
    # the unequal drives: slower rate than alpha = 0.8 but, slower swimming, a tighter path
    cases = sym + [case6(0.0, 4, 0.03, 3.0, speed=0.28), case6(0.0, 1, 0.06, 6.0, speed=0.15)]
    checks = fig6_checks(cases)
    # grows up to a bracketed peak; descends as stated (Z up): no; Z-down reading: yes;
    # circles; by rate: no (0.06 < 0.07); by curvature: yes (0.06/0.15 = 0.4 > 0.07/0.3)
    assert verdicts(checks) == [True, False, True, True, False, True]
    assert "strongest α (0.8 rad): 0.0700 rad/s" in checks[4].value
    assert "d_l = 1: 0.4000" in checks[5].value and "0.2333 1/m" in checks[5].value
    nose_down = [case6(0.0, 5, 0.0, 0.0), case6(0.8, 5, -0.2, -7.0), case6(1.2, 5, -0.1, -7),
                 case6(0.0, 4, -0.3, -7)]
    assert verdicts(fig6_checks(nose_down)) == [True, True, False, True, True, True]
    no_loop = [case6(0.0, 5, 0.0, 0.0), case6(0.8, 5, 0.07, 6.0), case6(1.2, 5, 0.05, 5.0)]
    assert verdicts(fig6_checks(no_loop))[3] is False        # 6.0 < 2 pi: not closed
    not_growing = [case6(0.0, 5, 0.0, 0.0), case6(0.4, 5, 0.08, 7), case6(0.8, 5, 0.07, 7),
                   case6(1.2, 5, 0.09, 7)]
    assert verdicts(fig6_checks(not_growing))[0] is False
    # the strongest alpha is the last one sampled: the peak is not bracketed
    unbracketed = [case6(0.0, 5, 0.0, 0.0), case6(0.4, 5, 0.05, 7), case6(0.8, 5, 0.07, 7)]
    checks = fig6_checks(unbracketed)
    assert verdicts(checks)[0] is False and len(checks) == 4   # no unequal drive: no check
    # alpha without effect (every pitch rate the same) or the pitch rate falling from the
    # smallest alpha: the strongest is the first sampled, nothing grows (it read PASS)
    flat = [case6(a, 5, -0.01, 7) for a in (0.0, 0.4, 0.8, 1.2)]
    falling = [case6(0.0, 5, 0.09, 7), case6(0.4, 5, 0.07, 7), case6(0.8, 5, 0.05, 7)]
    assert verdicts(fig6_checks(flat))[0] is False
    assert verdicts(fig6_checks(falling))[0] is False


def test_fig7_verdicts():
    a = [0.0, 0.2, 0.4, 0.6]
    fwd = [0.35, 0.33, 0.30, 0.26]
    vert = [0.0, 0.10, 0.16, 0.19]
    res = [0.35, 0.345, 0.34, 0.325]                             # -7 % against -26 %
    assert verdicts(fig7_checks(a, fwd, vert, res)) == [True, True, True]
    assert verdicts(fig7_checks(a, fwd, [0.0, 0.1, 0.09, 0.2], res))[0] is False
    assert verdicts(fig7_checks(a, [0.35, 0.36, 0.30, 0.26], vert, res))[1] is False
    # one alpha: nothing grows or falls (the checks had no step to fail and read PASS)
    assert verdicts(fig7_checks([0.3], [0.3], [0.1], [0.32]))[:2] == [False, False]
    assert verdicts(fig7_checks(a, fwd, vert, [0.35, 0.36, 0.34, 0.32]))[2] is False  # rises
    assert verdicts(fig7_checks(a, fwd, vert, [0.35, 0.30, 0.25, 0.22]))[2] is False  # steep
    # "never rises" tolerates 1e-4 relative noise
    assert verdicts(fig7_checks(a, fwd, vert, [0.35, 0.350002, 0.34, 0.325]))[2] is True
    # negative alpha: ordered by |alpha|
    assert verdicts(fig7_checks([-x for x in a], fwd, [-v for v in vert], res)) == [True] * 3


def test_fig8_verdicts():
    d = [0.5, 1.0, 3.0, 5.0]
    nu = [0.0, 0.57, 1.11, 1.65]
    fish = [0.0, 0.05, 0.17, 0.35]
    assert verdicts(fig8_checks(d, [0.0, 0.053, 0.18, 0.371], fish, nu)) == [True] * 4
    assert verdicts(fig8_checks(d, [0.0, 0.053, 0.18, 0.35], fish, nu))[3] is False  # 1.00
    assert verdicts(fig8_checks(d, [0.0, 0.053, 0.18, 0.3815], fish, nu))[3] is False  # 1.09
    assert verdicts(fig8_checks(d, [1e-3, 0.053, 0.18, 0.371], fish, nu))[0] is False
    assert verdicts(fig8_checks(d, [0.0, 0.053, 0.05, 0.371], fish, nu))[1] is False
    assert verdicts(fig8_checks(d, [0.0, 0.053, 0.18, 0.371], fish, [0, 0.57, 1.2, 1.65]))[2] \
        is False
    # one moving drive: "rises with d" has no step to check (it read PASS)
    assert verdicts(fig8_checks([0.5, 5.0], [0.0, 0.371], [0.0, 0.35], [0.0, 1.65]))[1] is False


# --------------------------------------------------------------------------- tiny run
def _tiny(tmp_path: Path, name: str, extra: dict, duration: float = 3.0) -> Path:
    raw = yaml.safe_load((PROBLEMS / name).read_text())
    raw["robot"] = str((PROBLEMS / raw["robot"]).resolve())
    raw.setdefault("simulation", {}).update(duration=duration, average_cycles=2)
    raw.update(extra)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def tiny_config(tmp_path: Path) -> ReportConfig:
    fig5 = _tiny(tmp_path, "paper_fig5.yaml", {}, duration=2.0)
    fig6 = _tiny(tmp_path, "paper_fig6_angle_of_attack.yaml", {"sweep": {"case": {
        "gait.angle_of_attack": [0.0, 0.4, 1.2, 0.0], "gait.drive.left": [5, 5, 5, 4]}}})
    fig7 = _tiny(tmp_path, "paper_fig7_speed_vs_alpha.yaml",
                 {"sweep": {"gait.angle_of_attack": [0.0, 0.3, 0.6]}})
    fig8 = _tiny(tmp_path, "paper_fig8_fish_vs_dolphin.yaml",
                 {"sweep": {"gait.drive.both": [0.5, 1.0, 5.0], "mode": ["dolphin", "fish"]}})
    cal = _tiny(tmp_path, "calibrate_paper.yaml", {"calibrate": {
        "parameters": {"robot_overrides.fins.area": {"min": 0.0035, "max": 0.021}},
        "targets": {"speed": {"value": 0.39}, "speed_ratio_dolphin_fish": {"value": 1.06}},
        "transcription": {"intervals": 12, "substeps": 2, "settle_cycles": 6}}}, duration=4.0)
    bound = _tiny(tmp_path, "bound_mode_ratio.yaml", {"calibrate": {
        "parameters": {"robot_overrides.fins.area": {"min": 0.001, "max": 0.028},
                       "gait.fin_phase": {"min": -3.14159, "max": 3.14159}},
        "targets": {"speed_ratio_dolphin_fish": {"value": 2.0}}, "regularization": 0.0,
        "transcription": {"intervals": 12, "substeps": 2, "settle_cycles": 6}}}, duration=4.0)
    return ReportConfig(fig5, fig6, fig7, fig8, cal, None, (bound,), (0.0, 2.0),
                        gif_seconds=0.5, gif_fps=4)


def test_report_building_blocks_run_on_a_tiny_configuration(tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    sections = build_report(tiny_config(tmp_path), out, jobs=1)
    assert set(sections) == {"fig5", "fig6", "fig7", "fig8", "calibration", "bounds"}
    for section in sections.values():
        assert section.checks and all(c.passed in (True, False, None) for c in section.checks)
        for name in section.files:
            assert (out / name).stat().st_size > 0, name
    text = (out / "REPORT.md").read_text()
    n_pass = sum(c.passed is True for s in sections.values() for c in s.checks)
    n_fail = sum(c.passed is False for s in sections.values() for c in s.checks)
    assert f"**{n_pass} PASS, {n_fail} FAIL.**" in text
    for heading in ("## Fig. 5", "## Fig. 6", "## Fig. 7", "## Fig. 8",
                    "## The robot and its calibration", "## What the paper leaves unspecified",
                    "**Sign convention.**", "34.7 cm/s"):
        assert heading in text
    # the numbers come from the run: the Fig. 5 speed of the tiny run is in the report
    speed = sections["fig5"].data["forward_speed"]
    assert f"{speed * 100:.2f} cm/s" in text
    data = json.loads((out / "report.json").read_text())
    assert len(data["checks"]) == sum(len(s.checks) for s in sections.values())
    assert sum(c["verdict"] == "—" for c in data["checks"]) == 1       # the bound's row
    assert math.isclose(data["sections"]["fig5"]["forward_speed"], speed)
    assert sections["fig8"].data["drive"] == [0.5, 1.0, 5.0]
    # the bound: one fit per start, the best kept, verified; an information row
    (bound,) = sections["bounds"].data["bounds"]
    assert [r["start_fin_phase"] for r in bound["runs"]] == [0.0, 2.0]
    assert bound["best"]["ratio_simulation"] == max(r["ratio_simulation"] for r in bound["runs"])
    # maximising the ratio moves it up from where it started (the fit is not a no-op)
    assert bound["best"]["ratio_simulation"] > bound["best"]["ratio_at_estimates"]
    assert [c.passed for c in sections["bounds"].checks] == [None]
    assert "## Can the model give dolphin mode +6 %?" in text
    assert (out / "fig5" / "animation.gif").stat().st_size < 2_000_000


def test_report_bad_input_exits_2(tmp_path, capsys):
    assert main(["report", "thesis", "--out", str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown report 'thesis'" in err[0]
    assert main(["report", "paper", "--problems", str(tmp_path), "--out",
                 str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "file not found" in err[0]
    assert not (tmp_path / "r").exists()


def test_an_optimum_report_names_an_empty_parameter_group():
    """A robot of one body link has no phase lags: its parameter row says so instead of an
    empty cell (seen on a one-link robot's max_speed report)."""
    from gaitopt.report.optimization import report_markdown
    root = Path(__file__).resolve().parents[1]
    summary = json.loads((root / "results" / "max_speed" / "summary.json").read_text())
    summary["parameters"]["phase_lags"] = []
    text = report_markdown(summary, "one_link")
    assert "| phase_lags | none for this robot | rad |" in text


def test_an_optimum_report_names_the_problem_s_gait_not_the_paper_s():
    """The gait an optimum is compared with is the problem's own ``gait:`` (on the problem's
    robot): the report called it "the paper's gait" whatever gait or robot the problem set.
    The label says what it is; summary.json's key (``paper_gait``, read by Result.load) stays."""
    from gaitopt.report.optimization import report_markdown
    root = Path(__file__).resolve().parents[1]
    summary = json.loads((root / "results" / "max_speed" / "summary.json").read_text())
    assert "paper_gait" in summary["comparison"]
    text = report_markdown(summary, "another_robot")
    assert "paper gait" not in text.lower() and "paper's gait" not in text
    assert "| quantity | own gait | optimised | unit |" in text
