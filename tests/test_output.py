"""Output targets: gaitopt replaces only what it wrote, refuses anything else before any work,
and replaces its own results atomically (gaitopt/output.py; issue 8, sections 1 and 3).

Every refusal must be one ``gaitopt: error:`` line, exit 2, with nothing at the target or
beside it changed, and no work done: the job's computation is replaced by a function that
fails the test if called, so "refused before any work" is checked, not assumed.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from gaitopt.calibrate import written_by_calibrate
from gaitopt.cli import main
from gaitopt.output import MANIFEST, read_manifest
from gaitopt.problem import NAME_MAX_LENGTH, plain_name

from .conftest import PROBLEMS, error_line, short_problem

# Each job with the library call that does its work (patched to fail if reached) and a
# shipped problem of its kind.
JOBS = {
    "simulate": ("gaitopt.simulate.simulate", "paper_fig5.yaml"),
    "sweep": ("gaitopt.sweep.run_sweep", "paper_fig7_speed_vs_alpha.yaml"),
    "optimize": ("gaitopt.optimize.driver.run", "max_speed.yaml"),
    "calibrate": ("gaitopt.calibrate.run_calibration", "calibrate_paper.yaml"),
}


class Worked(Exception):
    """The job got past its output checks and started its work."""


@pytest.fixture
def no_work(monkeypatch):
    """Make every job's computation raise :class:`Worked`."""
    def worked(*args, **kwargs):
        raise Worked

    for target, _ in JOBS.values():
        monkeypatch.setattr(target, worked)
    monkeypatch.setattr("gaitopt.reproduction.build_report", worked)


def snapshot(folder: Path) -> dict[str, str]:
    """Every entry below ``folder`` (hidden ones included) with its content's hash."""
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest()
                                         if p.is_file() and not p.is_symlink() else "dir")
            for p in sorted(folder.rglob("*"))}


def refused(argv: list[str], capsys, *expect: str) -> str:
    """Run the CLI, expecting a refusal: exit 2 and one error line containing ``expect``."""
    assert main(argv) == 2
    line = error_line(capsys)
    for text in expect:
        assert text in line, line
    return line


# --------------------------------------------------------------------------- section 1
def test_out_dot_is_refused_and_the_working_folder_kept(tmp_path, monkeypatch, capsys,
                                                        no_work):
    """`simulate p.yaml --out .` deleted every entry of the working folder on main."""
    work = tmp_path / "work"
    problem = short_problem(work)
    (work / "notes.txt").write_text("mine")
    monkeypatch.chdir(work)
    before = snapshot(tmp_path)
    for out in (".", "", str(work), "../work"):
        refused(["simulate", "p.yaml", "--out", out, "--quiet"], capsys, "working folder")
    refused(["simulate", str(problem), "--out", "..", "--quiet"], capsys,
            "contains the working folder")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("name, problem", [
    ("..", "a leading dot"), (".", "a leading dot"), (".hidden", "a leading dot"),
    ("/abs/victim", "a path separator"), ("a/b", "a path separator"),
    ("a\\b", "a path separator"), ("x" * 300, "300 characters"),
    ("a\x00b", "a control character"), ("tab\tname", "a control character"),
    (" padded ", "spaces"), ("", "0 characters")])
@pytest.mark.parametrize("job", ["simulate", "sweep"])
def test_name_must_be_a_plain_name(job, name, problem, tmp_path, monkeypatch, capsys, no_work):
    """`name: '..'` without --out wiped the working folder on main (simulate and sweep); an
    absolute name replaced that folder; 300 characters or a NUL gave tracebacks."""
    if name == "/abs/victim":
        victim = tmp_path / "victim"
        victim.mkdir()
        (victim / "keep.txt").write_text("mine")
        name = str(victim)
    extra = {"sweep": {"gait.angle_of_attack": [0.0, 0.1]}} if job == "sweep" else {}
    path = short_problem(tmp_path / "work", name=name, **extra)
    monkeypatch.chdir(tmp_path / "work")
    before = snapshot(tmp_path)
    line = refused([job, "p.yaml", "--quiet"], capsys, "name: expected a plain name", problem)
    assert len(line) < 300                                 # the value is quoted cut short
    assert snapshot(tmp_path) == before
    assert path.exists()


def test_plain_names():
    for good in ("paper_fig5", "x" * NAME_MAX_LENGTH, "gait α 2", "a.b-c_d"):
        assert plain_name(good) == good
    for bad in ("x" * (NAME_MAX_LENGTH + 1), "a/b", "..", "\x7f", "end "):
        with pytest.raises(ValueError, match="plain name"):
            plain_name(bad)


@pytest.mark.parametrize("job", ["simulate", "sweep", "optimize", "calibrate", "report"])
def test_a_folder_gaitopt_did_not_write_is_refused_before_any_work(job, tmp_path, capsys,
                                                                   no_work):
    """An existing, non-empty --out folder lost files gaitopt never wrote, on main."""
    out = tmp_path / "mine"
    (out / "sub").mkdir(parents=True)
    (out / "data.csv").write_text("1,2,3\n")
    (out / "sub" / "more.txt").write_text("more")
    before = snapshot(tmp_path)
    argv = (["report", "paper", "--problems", str(PROBLEMS)] if job == "report"
            else [job, str(PROBLEMS / JOBS[job][1])])
    refused(argv + ["--out", str(out), "--quiet"], capsys, f"{out}: --out",
            "not a gaitopt result folder")
    assert snapshot(tmp_path) == before


def test_a_file_at_out_is_refused(tmp_path, capsys, no_work):
    """--out naming an existing file turned it into a folder on main (kept as .out.old)."""
    out = tmp_path / "out"
    out.write_text("a file of mine")
    before = snapshot(tmp_path)
    refused(["simulate", str(PROBLEMS / "paper_fig5.yaml"), "--out", str(out), "--quiet"],
            capsys, "not a folder")
    assert snapshot(tmp_path) == before


def test_a_symbolic_link_at_out_is_refused(tmp_path, capsys, no_work):
    """main resolved the link and replaced the folder it points to."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("mine")
    (tmp_path / "out").symlink_to(elsewhere)
    before = snapshot(tmp_path)
    refused(["simulate", str(PROBLEMS / "paper_fig5.yaml"), "--out", str(tmp_path / "out"),
             "--quiet"], capsys, "symbolic link")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("job", ["simulate", "sweep"])
def test_out_under_a_file_is_refused_before_any_work(job, tmp_path, capsys, no_work):
    """`--out f/out` under a file: a traceback on main (for a sweep, after all cases ran)."""
    (tmp_path / "f").write_text("a file")
    before = snapshot(tmp_path)
    refused([job, str(PROBLEMS / JOBS[job][1]), "--out", str(tmp_path / "f" / "out"),
             "--quiet"], capsys, "is not a folder")
    assert snapshot(tmp_path) == before


@contextlib.contextmanager
def read_only(folder: Path):
    """Make ``folder`` unwritable for this process: mode 0555, or for root (who may write
    anywhere) the immutable attribute (``chattr +i``; skipped where that is not allowed)."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        try:
            yield
        finally:
            folder.chmod(0o755)
        return
    if shutil.which("chattr") is None or subprocess.run(
            ["chattr", "+i", str(folder)], capture_output=True).returncode != 0:
        pytest.skip("running as root and cannot make a folder immutable (chattr +i)")
    try:
        yield
    finally:
        subprocess.run(["chattr", "-i", str(folder)], check=True)


@pytest.mark.parametrize("job", ["simulate", "sweep"])
def test_a_read_only_parent_is_refused_before_any_work(job, tmp_path, capsys, no_work):
    """A read-only parent folder: a traceback on main, after the work (for a sweep, after
    all its cases ran)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    with read_only(ro):
        line = refused([job, str(PROBLEMS / JOBS[job][1]), "--out", str(ro / "out"),
                        "--quiet"], capsys, f"{ro / 'out'}: --out")
        assert "cannot write in" in line or "cannot create the lock file" in line, line
        assert list(ro.iterdir()) == []


def test_a_folder_containing_an_input_file_is_refused(tmp_path, capsys, no_work):
    """A result folder must not swallow the problem it is computed from."""
    work = tmp_path / "work"
    problem = short_problem(work)
    (work / MANIFEST).write_text(json.dumps({"tool": "gaitopt", "state": "complete",
                                             "entries": ["p.yaml"]}))
    before = snapshot(tmp_path)
    refused(["simulate", str(problem), "--out", str(work), "--quiet"], capsys,
            "contains the input file p.yaml")
    assert snapshot(tmp_path) == before


def test_a_folder_inside_a_gaitopt_result_is_refused(tmp_path, capsys, no_work):
    """A result written inside another (``--out earlier/sub``, or deeper) is refused before
    any work: before, it was written, the earlier result then held entries its manifest
    does not list, and a rerun into it was refused until they were moved."""
    earlier = tmp_path / "earlier"
    earlier.mkdir()
    (earlier / MANIFEST).write_text(json.dumps({"tool": "gaitopt", "state": "complete",
                                                "entries": []}))
    problem = short_problem(tmp_path / "work")
    before = snapshot(tmp_path)
    for out in (earlier / "sub", earlier / "a" / "b"):
        refused(["simulate", str(problem), "--out", str(out), "--quiet"], capsys,
                f"is inside the gaitopt result folder {earlier}")
    assert snapshot(tmp_path) == before


def test_entries_added_to_a_gaitopt_result_are_not_deleted(tmp_path, capsys):
    out = tmp_path / "out"
    problem = short_problem(tmp_path / "work")
    assert main(["simulate", str(problem), "--out", str(out), "--quiet"]) == 0
    (out / "notes.txt").write_text("my notes on this run")
    before = snapshot(tmp_path)
    refused(["simulate", str(problem), "--out", str(out), "--quiet"], capsys,
            "entries gaitopt did not write (notes.txt)")
    assert snapshot(tmp_path) == before


def test_the_earlier_result_survives_a_failed_run(tmp_path, monkeypatch, capsys):
    """Replacing is atomic: a run that fails while writing leaves the earlier result as it
    was and nothing beside it; a run that completes replaces it whole."""
    out = tmp_path / "out"
    problem = short_problem(tmp_path / "work")
    assert main(["simulate", str(problem), "--out", str(out), "--quiet"]) == 0
    manifest = read_manifest(out)
    assert manifest["job"] == "simulate" and manifest["problem"] == str(problem)
    assert set(manifest["entries"]) == {"summary.json", "trajectory.csv", "fig5.png",
                                        "joints.png", "animation.npz"}
    before = snapshot(tmp_path)

    def broken_figures(*args, **kwargs):
        raise OSError(28, "No space left on device", "fig5.png")

    monkeypatch.setattr("gaitopt.report.figures.simulation_figures", broken_figures)
    assert main(["simulate", str(problem), "--out", str(out), "--quiet"]) == 1
    assert "No space left on device" in error_line(capsys)
    assert snapshot(tmp_path) == before
    monkeypatch.undo()
    (out / "summary.json").write_text("{}")                # gaitopt's file, edited
    assert main(["simulate", str(problem), "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "summary.json").read_text())["frequency"] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "work"]


@pytest.mark.parametrize("umask", [0o022, 0o002])
def test_result_folders_get_the_users_umask(umask, tmp_path):
    """mkdtemp made them 0700 on main."""
    old = os.umask(umask)
    try:
        out = tmp_path / "new" / "out"
        assert main(["simulate", str(short_problem(tmp_path / "work")), "--out", str(out),
                     "--quiet"]) == 0
    finally:
        os.umask(old)
    for folder in (out, out.parent):
        assert folder.stat().st_mode & 0o777 == 0o777 & ~umask
    assert (out / "summary.json").stat().st_mode & 0o777 == 0o666 & ~umask


def test_a_target_another_run_is_writing_is_refused(tmp_path, capsys, no_work):
    """One run per target (a lock beside it): the second is told so before any work, and
    the first run's lock is left to it."""
    lock = tmp_path / ".out.gaitopt-lock"
    with lock.open("w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        held.write("4242\n")
        held.flush()
        refused(["simulate", str(PROBLEMS / "paper_fig5.yaml"), "--out",
                 str(tmp_path / "out"), "--quiet"], capsys,
                "another gaitopt run (pid 4242) is writing it")
        assert sorted(p.name for p in tmp_path.iterdir()) == [lock.name]
        assert lock.read_text() == "4242\n"


def test_leftovers_of_a_killed_run_are_tidied(tmp_path, monkeypatch):
    """`kill -9` between the two renames of a replacement leaves the earlier result under a
    hidden name, and a killed run its scratch folder: the next run into the same target
    (holding its lock) renames the first back and removes the second, and nothing else."""
    out = tmp_path / "out"
    problem = short_problem(tmp_path / "work")
    assert main(["simulate", str(problem), "--out", str(out), "--quiet"]) == 0
    earlier = snapshot(out)
    old = tmp_path / ".out.gaitopt-old-123-0123abcd"
    out.rename(old)
    partial = tmp_path / ".out.gaitopt-partial-456-89abcdef"
    partial.mkdir()
    (partial / MANIFEST).write_text(json.dumps({"tool": "gaitopt", "state": "partial"}))
    (partial / "summary.json").write_text("{")
    mine = tmp_path / ".out.gaitopt-partial-notes"          # not gaitopt's pattern: kept
    mine.mkdir()

    def worked(*args, **kwargs):
        raise Worked

    monkeypatch.setattr("gaitopt.simulate.simulate", worked)

    with pytest.raises(Worked):        # (the run stops once its outputs are prepared)
        main(["simulate", str(problem), "--out", str(out), "--quiet"])
    assert snapshot(out) == earlier
    assert sorted(p.name for p in tmp_path.iterdir()) == [mine.name, "out", "work"]


# --------------------------------------------------------------------------- other outputs
def test_write_robot_replaces_only_a_file_calibrate_wrote(tmp_path, capsys, no_work):
    """--write-robot onto a hand-written robot file is refused before the fit; onto one that
    gaitopt calibrate wrote (its header) the job goes ahead."""
    problem = PROBLEMS / "calibrate_paper.yaml"
    mine = tmp_path / "mine.yaml"
    shutil.copy(PROBLEMS / "robots" / "ding2011_estimated.yaml", mine)
    generated = tmp_path / "generated.yaml"
    shutil.copy(PROBLEMS / "robots" / "ding2011_calibrated.yaml", generated)
    assert written_by_calibrate(generated) and not written_by_calibrate(mine)
    before = snapshot(tmp_path)
    refused(["calibrate", str(problem), "--out", str(tmp_path / "out"), "--quiet",
             "--write-robot", str(mine)], capsys, "not written by gaitopt calibrate")
    assert snapshot(tmp_path) == before
    with pytest.raises(Worked):
        main(["calibrate", str(problem), "--out", str(tmp_path / "out"), "--quiet",
              "--write-robot", str(generated)])
    assert snapshot(tmp_path) == before                    # failed: nothing written


@pytest.fixture(scope="module")
def result_dir(short_simulation):
    """A gaitopt simulate result of the short problem, for animate (tests/conftest.py)."""
    return short_simulation


@pytest.mark.parametrize("argv, expect", [
    (["--fps", "1e12"], "--fps: fps 1e+12 is above 100"),
    (["--speedup", "1e-12"], "e+13 frames, at most 1000"),
    (["--fps", "100", "--speedup", "0.05"], "e+03 frames, at most 1000"),
])
def test_animate_bounds_are_one_line_exit_2(argv, expect, result_dir, tmp_path, capsys):
    """--fps 1e9 or --speedup 1e-6: memory-error tracebacks on main."""
    before = snapshot(result_dir)
    refused(["animate", str(result_dir), "--out", str(tmp_path / "a.gif"), *argv], capsys,
            str(result_dir), expect)
    assert snapshot(result_dir) == before and list(tmp_path.iterdir()) == []


def test_animate_refuses_a_folder_or_a_file_that_is_no_animation(result_dir, tmp_path,
                                                                 capsys):
    """`animate --out DIR`: "unsupported animation format '.partial'" on main. A folder is
    refused (name a file); an existing file is replaced only if it is a GIF or MP4."""
    folder = tmp_path / "anims"
    folder.mkdir()
    notes = tmp_path / "notes.gif"
    notes.write_text("not a GIF")
    before = snapshot(tmp_path)
    refused(["animate", str(result_dir), "--out", str(folder)], capsys, "is a folder")
    refused(["animate", str(result_dir), "--out", str(notes)], capsys, "not an animation")
    assert snapshot(tmp_path) == before
    gif = tmp_path / "swim.gif"
    for _ in range(2):                                     # written, then replaced
        assert main(["animate", str(result_dir), "--out", str(gif), "--max-seconds",
                     "0.2", "--fps", "10"]) == 0
    assert gif.read_bytes()[:6] == b"GIF89a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anims", "notes.gif", "swim.gif"]
