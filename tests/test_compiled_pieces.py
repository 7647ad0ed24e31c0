"""What gaitopt compiles, and when (issue 11): one compile per robot *shape*, never per value.

The optimiser compiles the derivatives of one RK4 stage, keyed by the serialised stage function;
the robot's parameters are inputs of it, so the key must be the same for every robot of a
topology and every K, substep count and bound, and differ when the shape (links, fins, motion,
the added-mass switch) differs. Large generated functions are split into chunks compiled
separately; the split code must compute exactly what CasADi's code computes, and a library
that disagrees with its symbolic function must never be used.
"""

from __future__ import annotations

import re
import warnings

import casadi as ca
import numpy as np
import yaml

from gaitopt import codegen
from gaitopt.codegen import build, cache
from gaitopt.optimize.derivatives import stage_requests
from gaitopt.optimize.driver import build_nlp, initial_guess
from gaitopt.optimize.nlp import clear_shared_pieces

from .conftest import PROBLEMS, make_problem


def stage_key(**overrides) -> str:
    nlp, _ = build_nlp(make_problem("max_speed.yaml", **overrides))
    return stage_requests(nlp)[0].key_text


def test_the_stage_key_holds_no_values():
    """Robot values, K, substeps and bounds change the problem, not the compiled code."""
    base = stage_key()
    same = [
        stage_key(robot_overrides={
            "head": {"mass": {"value": 3.1}, "normal_area": {"value": 0.041}},
            "hydrodynamics": {"normal_coefficient": {"value": 1.1}}}),
        stage_key(optimize={"transcription": {"intervals": 20, "substeps": 3}}),
        stage_key(optimize={"variables": {"frequency": {"min": 0.7, "max": 2.0}}}),
        stage_key(optimize={"power_smoothing": 0.05}),
    ]
    assert all(key == base for key in same)


def test_the_stage_key_changes_with_the_shape():
    base = stage_key()
    body = yaml.safe_load((PROBLEMS / "robots" / "ding2011_estimated.yaml").read_text())["body"]
    three = body[:2] + body[-1:]
    others = {
        "3 links": stage_key(robot_overrides={"body": three},
                             cpg={"amplitude_scales": [0.25, 0.3, 0.45, 0.3]},
                             gait={"phase_lags": [1.1, 1.1]}),
        "added mass": stage_key(robot_overrides={"hydrodynamics": {"added_mass": True}}),
        "from rest": stage_key(optimize={"kind": "transient", "horizon": 2.0, "level": False,
                                         "transcription": {"intervals": 16}}),
    }
    assert len({base, *others.values()}) == 1 + len(others), others


def _mid_size_function() -> ca.Function:
    """~6000 operations with many reused intermediate values (CasADi's register allocation
    reuses its variable names across the whole function, which the splitting must respect)."""
    x = ca.SX.sym("x", 12)
    y, acc = x, 0
    for i in range(400):
        y = ca.sin(y * x[i % 12] + 0.01 * i) + y[::-1] * 0.5
        acc = acc + ca.sqrt(y[i % 12] ** 2 + 1e-3)
    return ca.Function("gaitopt_midsize", [x], [y, acc], {"cse": True})


def test_split_compiled_code_equals_casadis(tmp_path, monkeypatch):
    """A function above the splitting threshold compiles to several units and computes what
    CasADi's virtual machine computes, at many points (equal to rounding: same operations in
    the same order)."""
    monkeypatch.setenv("GAITOPT_CACHE", str(tmp_path / "cache"))
    fun = _mid_size_function()
    units = codegen.split_source(codegen.c_source(fun))
    assert len(units) >= 3                                   # main + at least two of chunks
    assert all("gaitopt_chunk" in u for u in units)
    built = codegen.compiled(fun)
    assert built.class_name() == "External"
    points = np.random.default_rng(1).uniform(-2, 2, (12, 50))
    for a, b in zip(built.map(50)(points), fun.map(50)(points)):
        a, b = np.asarray(a), np.asarray(b)
        assert np.max(np.abs(a - b)) <= 1e-13 * max(1.0, np.max(np.abs(b)))


def test_split_chunks_read_earlier_values_in_place():
    """The split layout reads a value an earlier chunk wrote in place (``v[N]`` inside the
    expression) instead of loading every such value at the chunk's top, and stores a value
    a later chunk reads right after its last assignment: short lives for gcc's register
    allocator (the loads at the top kept them all live through the chunk)."""
    units = codegen.split_source(codegen.c_source(_mid_size_function()))
    chunks = "".join(units[1:])
    assert not re.search(r"(?m)^  a\d+=v\[\d+\];$", chunks)      # no loads at the top
    assert re.search(r"(?m)^  a\d+=[^;]*v\[\d+\]", chunks)        # reads in place
    for store in re.finditer(r"(?m)^  v\[(\d+)\]=a(\d+);$", chunks):
        rest = chunks[store.end():chunks.index("\n}", store.end())]     # the chunk's rest
        assert not re.search(rf"(?m)^  a{store.group(2)}=", rest)  # stored after its last write


def _reference_chunk(lines: list[str]) -> list[str]:
    """The chunk rewriting spelled out: each read of a variable not yet written in the
    chunk (a target counts from the line after its own) becomes ``v[N]``."""
    written, out = set(), []
    for line in lines:
        target = re.match(r"  a(\d+)=", line)
        cut = target.end() if target else 0
        out.append(line[:cut] + re.sub(r"a(\d+)", lambda m: m.group(0) if m.group(1) in
                                        written else f"v[{int(m.group(1))}]", line[cut:]))
        if target:
            written.add(target.group(1))
    return out


def test_the_chunk_rewriting_reads_exactly_the_values_not_yet_written():
    """split's one-pass rewriting of a chunk (one re.split of its text) gives the text of
    the plain per-read substitution, on the cases that differ: a target read on its own
    line (the earlier value), read on the next line and by a store line, a variable read
    before and after its first write, a first line that reads its own target."""
    from gaitopt.codegen.split import _chunk
    lines = ["  a3=(a3+a0012);", "  a5=sin(a3);", "  if (res[0]!=0) res[0][1]=a5;",
             "  a0012=(a5*a0012);", "  a7=(a0012-a9);", "  if (res[0]!=0) res[0][0]=a9;",
             "  a9=a7;", "  a5=(a5+a9);"]
    out, exposed, written, last = _chunk(lines)
    assert out == _reference_chunk(lines)
    assert out[0] == "  a3=(v[3]+v[12]);" and out[3] == "  a0012=(a5*v[12]);"
    assert exposed == {"3", "0012", "9"} and written == {"3", "5", "0012", "7", "9"}
    assert last == {"3": 0, "5": 7, "0012": 3, "7": 4, "9": 6}
    source = codegen.c_source(_mid_size_function())       # CasADi's own statements
    body = [line for line in source[source.index("{", source.index("casadi_f0(")) + 1:
                                    source.index("\n}\n", source.index("casadi_f0("))]
            .strip("\n").split("\n") if line.startswith(("  a", "  if"))]
    for first in range(0, len(body), 100):
        assert _chunk(body[first:first + 100])[0] == _reference_chunk(body[first:first + 100])


def test_a_library_that_disagrees_with_its_function_is_never_used(tmp_path, monkeypatch):
    """The guard on code generation: a build whose code computes something else (here one
    operation sabotaged in the split source) is deleted and the uncompiled function used,
    with one warning."""
    monkeypatch.setenv("GAITOPT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(cache, "WARNED", set())
    real = codegen.split_source

    def sabotaged(source: str) -> list[str]:
        units = real(source)
        units[-1] = units[-1].replace("+", "-", 1)
        return units

    monkeypatch.setattr(build, "split_source", sabotaged)
    fun = _mid_size_function()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = codegen.compiled(fun)
    assert got.class_name() == "SXFunction"
    assert [str(w.message) for w in caught if "disagrees" in str(w.message)]
    assert not list((tmp_path / "cache").glob("*.so"))


def test_small_functions_are_not_split():
    x = ca.SX.sym("x", 3)
    source = codegen.c_source(ca.Function("gaitopt_small", [x], [ca.sin(x)]))
    assert codegen.split_source(source) == [source]


def test_the_split_layout_is_part_of_the_key(tmp_path, monkeypatch):
    """Cutting the source differently changes the compiled code, so it changes the key: an
    entry built under one layout is not found under another (and is rebuilt)."""
    monkeypatch.setenv("GAITOPT_CACHE", str(tmp_path / "cache"))
    x = ca.SX.sym("x", 3)
    request = codegen.request_for(ca.Function("gaitopt_layout", [x], [ca.sin(x)]))
    codegen.compiled_all([request])
    assert codegen.missing([request]) == []
    monkeypatch.setattr(build, "LAYOUT", build.LAYOUT + " (another)")
    assert codegen.missing([request]) == [request]


def test_a_compiled_functions_key_is_its_structure():
    """``compiled(fun)`` keys an entry by the function's serialisation: the same operations
    built again from new symbols find the same entry, another operation or input shape
    another one."""
    def build(op, n=3):
        x = ca.SX.sym("x", n)
        return ca.Function("gaitopt_keyed", [x], [op(x) * 2 + x[0]])

    key = codegen.request_for(build(ca.sin)).key_text
    assert codegen.request_for(build(ca.sin)).key_text == key
    assert codegen.request_for(build(ca.cos)).key_text != key
    assert codegen.request_for(build(ca.sin, 4)).key_text != key


def test_nlps_of_one_robot_and_interval_share_their_pieces_and_solve_the_same():
    """A sweep's cases in one process (issue 11, 12: reuse across cases) build their NLPs on
    the same interval functions and assembled stage derivatives when only values the pieces
    do not hold differ (the limits, a bound, K, the gait a warm start sets), and on their
    own when the robot's values or the interval differ. A solve on shared pieces and one on
    pieces built afresh are the same computation: equal to the last bit."""
    small = {"transcription": {"intervals": 10, "substeps": 2},
             "verification": {"settle_cycles": 0, "grid_per_interval": 5}}
    base, _ = build_nlp(make_problem("max_speed.yaml", optimize=small))
    same = [build_nlp(make_problem("max_speed.yaml", optimize={**small, **change},
                                   **other))[0]
            for change, other in (({"limits": {"torque": 0.1}}, {}),
                                  ({"variables": {"frequency": {"max": 0.9}}}, {}),
                                  ({"transcription": {"intervals": 12, "substeps": 2}}, {}),
                                  ({}, {"gait": {"frequency": 0.8, "fin_phase": 0.3}}))]
    base_derivatives = base.interval_derivatives()
    for nlp in same:
        assert nlp.shooting is base.shooting
        assert nlp.interval_derivatives() is base_derivatives
    others = [build_nlp(make_problem("max_speed.yaml", optimize={**small, **change},
                                     **other))[0]
              for change, other in (({"transcription": {"intervals": 10, "substeps": 1}}, {}),
                                    ({}, {"robot_overrides": {"head": {"mass": {"value": 3.1}}}}))]
    assert all(nlp.shooting is not base.shooting for nlp in others)

    def solved(shared: bool):
        if not shared:
            clear_shared_pieces()
        nlp, x_rest = build_nlp(make_problem("max_speed.yaml",
                                             optimize={**small, "limits": {"torque": 0.1}}))
        assert (nlp.shooting is base.shooting) == shared
        return nlp.solve(initial_guess(nlp, x_rest, 5))

    first = solved(shared=True)
    again = solved(shared=False)
    assert first.status == again.status
    assert np.array_equal(first.w, again.w) and first.objective == again.objective
