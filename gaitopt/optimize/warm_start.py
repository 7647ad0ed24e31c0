"""Warm start from an earlier result: ``optimize.initial_guess: <result folder>``.

The folder must be a complete result of ``gaitopt optimize`` (its manifest says so) for a
robot of the same shape (the same joints) and the same transcription (kind and number of
shooting intervals K): its ``summary.json`` gives the optimum's CPG parameters theta by name,
its ``trajectory.csv`` the verified orbit, a simulation of the optimum sampled ``g`` times
per interval (``g = (rows - 1) / K``), whose rows ``0, g, 2g, ...`` are the K + 1 node
states of the body (X, Z, Theta and their rates). The NLP starts from that theta and those
node states; a transcription that carries the CPG's states too (``cpg: integrated``) takes
them from the usual guess, a simulation of the earlier optimum's gait from rest.

Only the start changes: the problem's own gait stays the baseline of the comparison, and a
weighted objective keeps its normalisation at the problem's own gait (so the optimum sought
is the same with or without a warm start).

Multipliers. A result folder also holds ``solution.npz`` (:data:`SOLUTION_FILE`, written by
:func:`save_solution`): the NLP's solution w and IPOPT's multipliers at it (lam_g of the
constraints, lam_x of the bounds), with the NLP's shape (:func:`nlp_shape`: its kind, its
objective, the decision vector's named blocks and the constraints' named rows). When this
problem's NLP has the same shape, the first solve starts from that w and those multipliers
(IPOPT's warm start, :meth:`GaitNLP.solve`); when it does not (another objective, another
constraint set, e.g. a ``min_speed`` added), or the folder has no such file (written before
gaitopt saved one) or an unreadable one, it starts from the primal guess above alone and
says why (:attr:`WarmGuess.note`, in the summary's first start). Multipliers are only a
start: the optimum sought is the same either way.
"""

from __future__ import annotations

import csv
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import interrupt
from ..output import changed_since_written, read_manifest
from ..spec import Problem
from ..reader import ProblemError, quote
from ..shooting import N_BODY_STATES
from .nlp import GaitNLP, Multipliers, NLPSolution
from ..spec.optimize import OptimizeSpec, Weighted
from .transcription import model_parameters

FIELD = "optimize.initial_guess"
BODY_COLUMNS = ("X [m]", "Z [m]", "Theta [rad]", "dX [m/s]", "dZ [m/s]", "dTheta [rad/s]")
SOLUTION_FILE = "solution.npz"
SOLUTION_FORMAT = 1           # the layout of SOLUTION_FILE (module docstring)


def nlp_shape(nlp: GaitNLP) -> dict[str, Any]:
    """What makes multipliers of one NLP a start for another: the same kind, objective, named
    blocks of the decision vector w and named rows of the constraints g, in order (the rows
    as runs of one name: ``[name, count]``), and so the same n_w and n_g.

    The objective is part of it: the multipliers are those of its Lagrangian (another
    objective's, even of one size, would start IPOPT's barrier far from its central path).
    """
    runs: list[list] = []
    for name in nlp.g_names:
        if runs and runs[-1][0] == name:
            runs[-1][1] += 1
        else:
            runs.append([name, 1])
    objective = nlp.spec.objective
    return {"kind": nlp.spec.kind,
            "objective": ({"weighted": dict(objective.terms)}
                          if isinstance(objective, Weighted) else objective),
            "w": [[name, n] for name, n in nlp.wl.entries], "g": runs,
            "n_w": int(nlp.w.numel()), "n_g": int(nlp.g.numel())}


@dataclass(frozen=True)
class SavedSolution:
    """An NLP's solution and IPOPT's multipliers, as a result folder keeps them.

    Attributes
    ----------
    w : ndarray, shape (n_w,)
        The decision vector at the solution.
    multipliers : Multipliers
        lam_g, shape (n_g,); lam_x, shape (n_w,).
    shape : dict
        The NLP's shape (:func:`nlp_shape`).
    """

    w: np.ndarray
    multipliers: Multipliers
    shape: dict[str, Any]


def save_solution(path: Path, solution: NLPSolution, shape: dict[str, Any]) -> None:
    """Write a solution's w and multipliers with the NLP's shape as ``.npz`` (plain arrays, no
    pickled objects; the shape as a JSON string). Nothing is written for a solution without
    multipliers."""
    if solution.w is None or solution.multipliers is None:
        return
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    # (a few milliseconds that a signal must not cut between opening the file and closing
    # it: the interrupt is raised once it is closed, and the scratch folder then discarded)
    with interrupt.deferred(), tmp.open("wb") as fh:   # a file object: numpy would append
        np.savez(fh, format=np.array(SOLUTION_FORMAT),  # .npz to a name
                 w=np.asarray(solution.w, dtype=float),
                 lam_g=np.asarray(solution.multipliers.lam_g, dtype=float),
                 lam_x=np.asarray(solution.multipliers.lam_x, dtype=float),
                 shape=np.array(json.dumps(shape, sort_keys=True)))
    os.replace(tmp, path)


def load_solution(path: Path) -> SavedSolution:
    """Read what :func:`save_solution` wrote.

    Raises
    ------
    ValueError
        Not such a file: unreadable, another format, or arrays whose sizes disagree with
        the shape it records.
    """
    try:
        # our own handle: np.load leaves the file it opened open when the zip is bad
        with Path(path).open("rb") as fh, np.load(fh, allow_pickle=False) as data:
            if int(data["format"]) != SOLUTION_FORMAT:
                raise ValueError(f"format {int(data['format'])}, not {SOLUTION_FORMAT}")
            w, lam_g, lam_x = (np.asarray(data[k], dtype=float) for k in ("w", "lam_g", "lam_x"))
            shape = json.loads(str(data["shape"]))
    except (OSError, EOFError, zipfile.BadZipFile, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable solution file ({type(exc).__name__}: "
                         f"{exc})") from None
    if not isinstance(shape, dict) or (w.shape, lam_x.shape, lam_g.shape) != (
            (shape.get("n_w"),), (shape.get("n_w"),), (shape.get("n_g"),)):
        raise ValueError(f"{path}: its arrays do not have the sizes its NLP shape records")
    return SavedSolution(w, Multipliers(lam_g, lam_x), shape)


def shape_difference(saved: dict[str, Any], this: dict[str, Any]) -> str | None:
    """How an earlier NLP's shape differs from this one's, in words (None: the same)."""
    this = json.loads(json.dumps(this, sort_keys=True))     # as saved: lists, string keys
    if saved == this:
        return None
    for key, what in (("kind", "kind"), ("objective", "objective")):
        if saved.get(key) != this.get(key):
            return f"its NLP's {what} is {saved.get(key)}, this one's {this.get(key)}"
    if saved.get("w") != this.get("w"):
        return (f"its decision vector has {saved.get('n_w')} entries in other blocks "
                f"(this one {this.get('n_w')})")
    names = [r[0] for r in saved.get("g", [])], [r[0] for r in this.get("g", [])]
    extra = sorted(set(names[1]) - set(names[0])) or sorted(set(names[0]) - set(names[1]))
    return (f"its NLP has {saved.get('n_g')} constraints, this one {this.get('n_g')}"
            + (f" (differing in {', '.join(extra)})" if extra else ""))


@dataclass(frozen=True)
class WarmStart:
    """An earlier optimum read from its result folder.

    Attributes
    ----------
    folder : Path
    theta : dict of ndarray
        The CPG parameters by name (``frequency``, ``amplitudes``, ...), SI.
    body_nodes : ndarray, shape (6, K + 1)
        The body's node states (X, Z, Theta, dX, dZ, dTheta).
    source : str
        For an optimum held in memory (a study's record: :func:`gaitopt.cases.warm_start_of`),
        what it is; empty for one read from ``optimize.initial_guess``.
    solution : SavedSolution or None
        The earlier NLP's solution and multipliers (None: none saved).
    missing : str
        Why ``solution`` is None, for the summary ('' when it is not).
    """

    folder: Path
    theta: dict[str, np.ndarray]
    body_nodes: np.ndarray
    source: str = ""             # what it is, for the starts' records ('': the folder named)
    solution: SavedSolution | None = None
    missing: str = ""


@dataclass(frozen=True)
class WarmGuess:
    """The NLP's start from an earlier optimum (:func:`warm_guess`).

    Attributes
    ----------
    w : ndarray, shape (n_w,)
    multipliers : Multipliers or None
        IPOPT's start for the multipliers; None: the primal point alone.
    note : str
        What the start is made of, and why without multipliers (for the summary).
    """

    w: np.ndarray
    multipliers: Multipliers | None
    note: str


def folder_of(problem: Problem) -> Path | None:
    """The result folder ``optimize.initial_guess`` names (relative to the problem file),
    or None."""
    spec = problem.spec.optimize
    if spec is None or spec.initial_guess is None:
        return None
    return Path(problem.base_dir) / spec.initial_guess


def read_warm_start(problem: Problem) -> WarmStart | None:
    """Read and check the problem's ``optimize.initial_guess`` (None if it has none).

    Raises
    ------
    ProblemError
        ``<file>: optimize.initial_guess: ...``: the folder is missing, not a complete
        result of ``gaitopt optimize``, unreadable, or of another robot shape or
        transcription.
    """
    folder = folder_of(problem)
    if folder is None:
        return None
    shown = quote(problem.spec.optimize.initial_guess)

    def refuse(why: str) -> ProblemError:
        return ProblemError(f"{problem.path}: {FIELD}: {shown} {why}")

    if not folder.is_dir():
        raise refuse("is not a folder (a result folder of `gaitopt optimize`, relative to "
                     "the problem file)")
    manifest = read_manifest(folder)
    if manifest is None or manifest.get("job") != "optimize":
        what = "not a gaitopt result folder" if manifest is None else \
            f"a result of `gaitopt {manifest.get('job')}`"
        raise refuse(f"is {what}, not one of `gaitopt optimize`")
    if "summary.json" not in manifest["entries"] and "pareto.json" in manifest["entries"]:
        raise refuse("is a Pareto front (many optima): name the folder of one optimisation")
    changed = changed_since_written(folder, manifest, ("summary.json", "trajectory.csv"))
    if changed:
        raise refuse(f"is not as gaitopt wrote it: {changed}")
    try:
        summary = json.loads((folder / "summary.json").read_text())
        with (folder / "trajectory.csv").open(newline="") as fh:
            rows = list(csv.reader(fh))
        earlier = OptimizeSpec.model_validate(summary["problem"]["optimize"])
        parameters = summary["parameters"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise refuse(f"cannot be read as an optimize result ({type(exc).__name__}: "
                     f"{quote(str(exc))})") from None
    spec = problem.spec.optimize
    if earlier.kind != spec.kind:
        raise refuse(f"is a {earlier.kind} optimum; this problem is {spec.kind}")
    K = spec.transcription.intervals
    if earlier.transcription.intervals != K:
        raise refuse(f"has {earlier.transcription.intervals} shooting intervals; this problem "
                     f"has {K} (optimize.transcription.intervals)")
    header = rows[0] if rows else []
    joints = [h[len("phi_"):].split(" [")[0] for h in header if h.startswith("phi_")]
    if joints != problem.robot.joint_names():
        raise refuse(f"is of a robot with joints {', '.join(joints) or 'none'}; this robot's "
                     f"are {', '.join(problem.robot.joint_names())}")
    missing = [c for c in BODY_COLUMNS if c not in header]
    n = len(rows) - 2                          # samples after the first
    if missing or n < K or n % K:
        raise refuse("has no orbit on the nodes of its transcription in trajectory.csv")
    try:
        table = np.array(rows[1:], dtype=float)
    except ValueError:
        raise refuse("has a trajectory.csv that is not numeric") from None
    g = n // K
    body = table[::g, [header.index(c) for c in BODY_COLUMNS]].T
    if not np.all(np.isfinite(body)):
        raise refuse("has a trajectory.csv whose orbit is not finite numbers (nan, inf)")
    try:                                   # numbers only: an edited summary held text
        theta = {name: np.atleast_1d(np.asarray(value, dtype=float))
                 for name, value in parameters.items()}
    except (TypeError, ValueError, AttributeError) as exc:
        raise refuse(f"holds parameters that are not numbers ({quote(str(exc))})") from None
    bad = next((name for name, value in theta.items() if not np.all(np.isfinite(value))), None)
    if bad is not None:                    # null (NaN) or inf: no start to begin from
        raise refuse(f"holds a parameter that is not a finite number ({bad})")
    solution, missing = None, ""
    if not (folder / SOLUTION_FILE).is_file():
        missing = f"the folder has no {SOLUTION_FILE}: written before gaitopt saved one"
    else:
        try:
            solution = load_solution(folder / SOLUTION_FILE)
        except ValueError as exc:           # only a start: the primal one still serves
            missing = f"{SOLUTION_FILE} unreadable ({exc})"
    return WarmStart(folder, theta, body, solution=solution, missing=missing)


def warm_guess(nlp: GaitNLP, warm: WarmStart, where: str,
               states_of: Callable[[np.ndarray], np.ndarray]) -> WarmGuess:
    """The NLP's start from an earlier optimum: its solution w (clipped into this problem's
    bounds) and multipliers when the earlier NLP has this one's shape (:func:`nlp_shape`);
    else its theta (clipped) and its body's node states, without multipliers.

    Parameters
    ----------
    nlp : GaitNLP
    warm : WarmStart
    where : str
        The problem file, for messages.
    states_of : callable
        ``states_of(p)``: the usual guess's node states (n_x, K + 1) for model parameters p;
        called only if the NLP carries states beyond the body's (the CPG's).

    Raises
    ------
    ProblemError
        The earlier parameters do not fit this NLP's (another robot shape).
    """
    try:
        theta = nlp.tl.pack(warm.theta)
    except (KeyError, ValueError) as exc:
        raise ProblemError(f"{where}: {FIELD}: {quote(str(warm.folder))} holds parameters of "
                           f"another problem shape ({exc})") from None
    lo, hi = nlp.bounds()
    if warm.solution is not None:
        why = shape_difference(warm.solution.shape, nlp_shape(nlp))
        if why is None:
            return WarmGuess(np.clip(warm.solution.w, lo, hi), warm.solution.multipliers,
                             "the earlier solution and its multipliers")
        missing = f"its multipliers not used: {why}"
    else:
        missing = warm.missing or "no multipliers saved"
    block = nlp.wl.slice("theta")
    theta = np.clip(theta, lo[block], hi[block])
    states = warm.body_nodes
    if nlp.n_x > N_BODY_STATES:
        p = np.asarray(model_parameters(nlp.model, theta, nlp.p_ref)).ravel()
        states = np.vstack([states, states_of(p)[N_BODY_STATES:nlp.n_x]])
    return WarmGuess(nlp.pack(theta, states), None,
                     f"the earlier optimum's parameters and node states alone; {missing}")
