"""`gaitopt simulate` end to end: every shipped problem runs; failures leave nothing behind."""

from __future__ import annotations

import json

import pytest
import yaml

from gaitopt import __version__
from gaitopt.cli import main

from .conftest import PROBLEMS, short_fig5, short_problem

SIMULATION_PROBLEMS = sorted(p for p in PROBLEMS.glob("*.yaml")
                             if not {"sweep", "optimize", "calibrate"} & set(yaml.safe_load(p.read_text())))


@pytest.mark.parametrize("path", SIMULATION_PROBLEMS, ids=lambda p: p.stem)
def test_shipped_problem_simulates(path, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
    for name in ("summary.json", "trajectory.csv", "fig5.png", "joints.png"):
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["average_speed"]) == {"forward", "vertical", "resultant"}
    assert summary["gaitopt_version"] == __version__
    assert summary["problem"] == yaml.safe_load(path.read_text())
    assert summary["peak_abs_moment"] > 0
    assert set(summary["peak_abs_joint_torque"]) == {"J1", "J2", "J3", "J4", "fins"}
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert "t [s]" in header and "M_Theta [N*m]" in header and "tau_J1 [N*m]" in header
    assert "forward speed" in capsys.readouterr().out


def test_failed_integration_exits_1_and_writes_nothing(tmp_path, capsys, monkeypatch):
    from gaitopt import simulate as sim

    def fail(*args, **kwargs):
        raise sim.SimulationError("integration failed after t = 1.000 s: too much work")

    monkeypatch.setattr(sim.Simulator, "run", fail)
    out = tmp_path / "out"
    code = main(["simulate", str(PROBLEMS / "paper_fig5.yaml"), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and "integration failed" in err[0]
    assert not out.exists()
    assert not list(tmp_path.iterdir())


def test_rerun_replaces_the_previous_result(tmp_path):
    """gaitopt's own earlier result is replaced whole (a file of it changed since included);
    a file someone added to it is not gaitopt's to delete (tests/test_output.py). (The Fig. 5
    problem cut to 1 s: what a rerun replaces does not depend on how long it simulated;
    the shipped problem's full run is test_shipped_problem_simulates'.)"""
    out = tmp_path / "out"
    problem = short_problem(tmp_path, "short.yaml")
    assert main(["simulate", str(problem), "--out", str(out), "--quiet"]) == 0
    (out / "summary.json").write_text("{}")
    assert main(["simulate", str(problem), "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "summary.json").read_text())["average_speed"]["forward"] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.yaml"]


@pytest.mark.parametrize("force_terminal", [False, True], ids=["piped", "terminal"])
def test_progress_displays_render_without_error(force_terminal, tmp_path, capsys, monkeypatch):
    """Without --quiet the jobs draw rich progress displays on stderr; they must render from
    their first frame (before any progress is known) to the last, piped or on a terminal."""
    import gaitopt.progress as progress
    from rich.console import Console

    monkeypatch.setattr(progress, "_stderr_console",
                        lambda: Console(stderr=True, force_terminal=force_terminal, width=100))
    raw = short_fig5()
    raw["simulation"]["duration"] = 2.0
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert main(["simulate", str(path), "--out", str(tmp_path / "sim")]) == 0
    raw["sweep"] = {"gait.angle_of_attack": [0.0, 0.1]}
    path.write_text(yaml.safe_dump(raw))
    assert main(["sweep", str(path), "--out", str(tmp_path / "sweep"), "--jobs", "1"]) == 0
    opt = yaml.safe_load((PROBLEMS / "max_speed.yaml").read_text())   # compiled by others
    opt["robot"] = str(PROBLEMS / opt["robot"])
    # K = 20, not 40: the same stages (reference, solve, refinement, start-up, verification)
    # and the same compiled pieces (K is no part of their key), verified all the same, for
    # 5.0-5.2 s of CPU against 7.2-7.4 s (by turns, load 10)
    opt["optimize"]["transcription"]["intervals"] = 20
    path.write_text(yaml.safe_dump(opt))
    # (race.gif, drawn after the display has closed, left out)
    assert main(["optimize", str(path), "--out", str(tmp_path / "opt"), "--no-animation"]) == 0
    assert "Traceback" not in capsys.readouterr().err


# the command line's heavy imports, taken only by the runs that use them: matplotlib (~0.7 s
# of CPU) by a run that draws, rich by a progress display, Dask (~1 s) by a Dask run
DEFERRED = ("matplotlib", "rich", "dask", "distributed")


def test_a_quiet_check_imports_no_plotting_display_or_dask(tmp_path):
    """`gaitopt check` (and every job up to its first figure) starts without the deferred
    packages: a fresh interpreter runs the CLI's ``main`` on a shipped problem and reports
    which of them it imported; drawing a figure then imports matplotlib (the check is not
    blind: the same probe sees it)."""
    import subprocess
    import sys

    probe = ("import sys\nfrom gaitopt.cli import main\n"
             f"code = main(['check', {str(PROBLEMS / 'max_speed.yaml')!r}])\n"
             f"print(code, sorted(m for m in {DEFERRED!r} if m in sys.modules))\n"
             "from gaitopt.report.canvas import new_figure\nnew_figure()\n"
             "print('matplotlib' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         cwd=tmp_path, check=True).stdout.strip().splitlines()
    assert out[-2:] == ["0 []", "True"], out
