"""Splitting CasADi's generated C into functions that gcc optimises in linear time.

gcc's optimising passes (register allocation above all: 80 % of -O1 time on a 66k-operation
stage Hessian) grow faster than linearly with the size of one function, and CasADi writes a
function as one straight-line C function. :func:`split_source` cuts it into chunk functions
spread over several files, which the builder compiles in parallel.
"""

from __future__ import annotations

import re

# Measured on a stage Hessian of 66k operations (4 links, machine load 4-6): gcc -O1 took
# 108 s on the whole function, 12 s of CPU in chunks of 250 statements, whose code ran as fast
# (44.5 against 45 us an evaluation); chunks of 1000 took 17 s. On the 8-link stage Hessian
# (102k operations, -Og, benchmarks/bench_coldstart.py's robot; two files of 12000 statements,
# the least CPU time of 2-3 interleaved runs at load 7-9) chunks of 100 statements took 1.85-1.92
# s of gcc against 2.34-2.45 s for 250, and their code ran as fast or faster (110-126 against
# 120-136 us an evaluation); 50 and 75 were no better than 100. Files of about UNIT statements
# let two gcc processes share the work; functions below SPLIT_ABOVE statements stay whole.
CHUNK, UNIT, SPLIT_ABOVE = 100, 12000, 4000

# what the splitting does to the code: part of every cache entry's key (the code changes with it)
LAYOUT = f"split: chunk {CHUNK}, unit {UNIT}, above {SPLIT_ABOVE}, values read in place"

# CasADi's local variables a0, a0001, ... (no other name in a function body has an 'a'
# followed by a digit), captured so that re.split keeps them; the statements of a
# straight-line function body
_NAMED = re.compile(r"(a\d+)")
_STATEMENTS = re.compile(r"(?:  (?:a\d+=|if \(res\[\d+\]!=0\) )[^\n]*;\n)*")


def _chunk(lines: list[str]) -> tuple[list[str], set[str], set[str], dict[str, int]]:
    """One chunk's statements with every read of a variable not yet written in the chunk
    made a read of its slot ``v[N]`` in place; the variables so read (upward-exposed), those
    written, and the index of each one's last write.

    The lines are :data:`_STATEMENTS`' (checked by the caller), so a variable is an
    assignment's target exactly when it starts its line; a target counts as written from
    the line after its own (``a5=(a5+a3);`` reads the earlier a5). The chunk's text is cut
    at its variables by one ``re.split`` and walked once: the same text as a substitution
    calling a Python function per variable read (tests/test_compiled_pieces.py), with
    fewer Python calls. The split runs in the parent before gcc can start on a function;
    the 16-link stage Hessian's (211k statements) took 1.7-1.9 s of CPU with the
    substitution and the liveness's sets copied per chunk, 1.1-1.3 s now (best of 2, load
    8-10; the stage Jacobian's 0.47 s about the same)."""
    pieces = _NAMED.split("\n".join(lines))     # text, variable, text, ..., text
    written: set[str] = set()
    exposed: set[str] = set()
    last: dict[str, int] = {}
    line, target, target_line = 0, None, 0
    for i in range(1, len(pieces), 2):
        before = pieces[i - 1]
        if "\n" in before:                    # a new line: the last target is written
            line += before.count("\n")
            if target is not None:
                written.add(target)
                last[target] = target_line
                target = None
            if before.endswith("\n  "):
                target, target_line = pieces[i], line
                continue
        elif i == 1 and before == "  ":      # the first line's target
            target, target_line = pieces[i], 0
            continue
        name = pieces[i]
        if name not in written:
            exposed.add(name)
            pieces[i] = f"v[{int(name[1:])}]"
    if target is not None:
        written.add(target)
        last[target] = target_line
    return ("".join(pieces).split("\n"), {v[1:] for v in exposed}, {v[1:] for v in written},
            {v[1:]: k for v, k in last.items()})


def split_source(source: str) -> list[str]:
    """CasADi's C for one function as translation units: [main] when small; else a main file
    whose ``casadi_f0`` calls chunk functions in the other files, each chunk a function of
    its own with local variables, the values live across chunks passed in an array v.

    A chunk reads a value an earlier chunk wrote from its slot, in place (``v[N]`` in the
    expression), and writes a value a later chunk reads (it is live at the chunk's end:
    backward liveness over the chunks) to its slot right after its last assignment in the
    chunk: so a chunk that reads a variable before assigning it finds its latest value (the
    chunk that last assigned it stored it, and no chunk in between touched it). Why in
    place: the layout before loaded every such value into a local at the chunk's top and
    stored at its end, which kept them all live through the whole chunk; gcc's register
    allocation (IRA and LRA, about 40 % of cc1's instructions on these sources) grows with
    those overlapping lives. Measured on the 8-link stage Jacobian's last unit (cachegrind,
    instructions of cc1 -Og, load-independent): 2.43e9 before, 1.84e9 in place; the
    compiled code computes the same numbers to the bit. Anything not of the expected form
    (several functions, no ``casadi_f0``, anything but assignments) is returned whole:
    splitting is an optimisation of compile time, never required.
    """
    start = source.find("static int casadi_f0(")
    if start < 0 or "casadi_f1(" in source:
        return [source]
    brace = source.index("{", start)
    end = source.find("\n}\n", brace)
    helpers_end = source.find("/* Configuration this file was compiled with */")
    lines = source[brace + 1:end].strip("\n").split("\n")
    body = [line for line in lines if not line.startswith("  casadi_real a")]
    if len(body) < SPLIT_ABOVE or body[-1] != "  return 0;" or helpers_end < 0:
        return [source]
    body = body[:-1]
    if not _STATEMENTS.fullmatch("\n".join(body) + "\n"):
        return [source]                   # not straight-line arithmetic: keep it whole
    parts = [_chunk(body[first:first + CHUNK]) for first in range(0, len(body), CHUNK)]
    stores, live = [set()] * len(parts), set()
    for c in reversed(range(len(parts))):   # in place: live holds up to tens of thousands
        _, exposed, written, _ = parts[c]    # of names, a chunk's sets a hundred or two
        stores[c] = written & live
        live -= written
        live |= exposed
    width = max(max(map(int, exposed | written), default=-1)
                for _, exposed, written, _ in parts) + 1
    signature = "(const casadi_real** arg, casadi_real** res, casadi_real* v)"
    functions = []
    for c, (lines, _, written, last) in enumerate(parts):
        names = sorted(written)
        out = [f"void gaitopt_chunk{c}{signature} {{"]
        for row in range(0, len(names), 12):
            out.append("  casadi_real " + ", ".join(f"a{v}" for v in names[row:row + 12]) + ";")
        after: dict[int, list[str]] = {}
        for v in sorted(stores[c]):
            after.setdefault(last[v], []).append(f"  v[{int(v)}]=a{v};")
        done = 0                             # the lines up to each store, then the store
        for k in sorted(after):
            out += lines[done:k + 1]
            out += after[k]
            done = k + 1
        out += lines[done:]
        functions.append("\n".join(out) + "\n}\n")
    # each unit needs the macros and the helper functions (made file-local)
    helpers = re.sub(r"(?m)^(casadi_real|casadi_int|void|int) (casadi_\w+\()", r"static \1 \2",
                     source[:helpers_end])
    declarations = "".join(f"void gaitopt_chunk{c}{signature};\n" for c in range(len(parts)))
    main_body = (source[start:brace] + "{\n" + f"  casadi_real v[{width}];\n"
                 + "".join(f"  gaitopt_chunk{c}(arg, res, v);\n" for c in range(len(parts)))
                 + "  return 0;\n}\n")
    units = [source[:start] + declarations + main_body + source[end + 3:]]
    per_unit = max(1, UNIT // CHUNK)
    for first in range(0, len(parts), per_unit):
        units.append(helpers + "".join(functions[first:first + per_unit]))
    return units
