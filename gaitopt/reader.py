"""Reading input files: the one function every YAML (and JSON) input of gaitopt goes through.

:func:`read_input` reads a problem, robot, sweep or calibration file into plain data (a
mapping of strings to mappings, lists, strings, booleans, None and finite numbers) or raises
:class:`ProblemError` with one line naming the file, the field and the problem. It is safe
on hostile files, within the limits of :mod:`gaitopt.limits`:

- a file larger than ``MAX_FILE_BYTES``, unreadable or not UTF-8 is refused before parsing;
- YAML's safe subset only (no ``!!python/...`` tags), in two passes. First the parser's
  events are scanned (:func:`_scan`, iterative, nothing built from them) for nesting deeper
  than ``MAX_YAML_DEPTH`` (the composer recurses per level: no ``RecursionError``), more than
  ``MAX_YAML_NODES`` values after alias expansion (a "billion laughs" file is refused at its
  sixth level, in milliseconds; an alias inside its own anchor, a recursive structure,
  likewise), a key given twice in one mapping (YAML would keep the last silently, so a run
  would use a value the user did not mean) and integers too long to convert. Only then is
  the document composed and constructed (libyaml's parser when PyYAML has it, else PyYAML's
  own: the same events);
- after construction, every number must be finite and at most ``MAX_MAGNITUDE`` in
  magnitude, every key a string, and every value one of the plain types above (YAML
  timestamps, binary and sets are no gaitopt values).

Messages quote input values through :func:`quote`, truncated to ``QUOTE_CHARS`` characters:
a path that points at an unrelated file must not echo that file's content.
"""

from __future__ import annotations

import datetime
import math
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, ScalarNode
from yaml.resolver import Resolver

from .limits import MAX_FILE_BYTES, MAX_MAGNITUDE, MAX_YAML_DEPTH, MAX_YAML_NODES

QUOTE_CHARS = 40
_MAX_INT_DIGITS = 30          # far above MAX_MAGNITUDE; int() of 5000 digits is a ValueError
_MERGE_TAG = "tag:yaml.org,2002:merge"
_MAGNITUDE = f"1e{round(math.log10(MAX_MAGNITUDE))}"


class ProblemError(ValueError):
    """Bad input: a malformed file, an unknown key, a missing field, a non-physical value."""


def quote(value: Any, limit: int = QUOTE_CHARS) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters with '...' if longer."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def field_name(parts: list[Any] | tuple[Any, ...]) -> str:
    """A dotted field path for messages; odd or long keys quoted, a deep path shortened."""
    shown = []
    for part in parts:
        text = str(part)
        plain = text.isprintable() and len(text) <= QUOTE_CHARS
        shown.append(text if plain and text else quote(part))
    if len(shown) > 8:
        shown = shown[:4] + [f"...({len(shown) - 6} more)..."] + shown[-2:]
    return ".".join(shown) or "(top level)"


class _InputError(yaml.YAMLError):
    """A limit or rule of :func:`read_input` broken at a field."""

    def __init__(self, field: list[Any] | None, message: str, mark: Any = None) -> None:
        line = f" (line {mark.line + 1})" if mark is not None else ""
        where = f"{field_name(field)}: " if field is not None else ""
        super().__init__(f"{where}{message}{line}")


# libyaml's parser and composer (C, about 3x faster) when PyYAML has them
_FastLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_RESOLVER = Resolver()


class _Frame:
    """An open mapping or sequence while scanning the events: what it holds so far."""

    __slots__ = ("field", "anchor", "size", "height", "count", "is_map", "key", "keys")

    def __init__(self, field: list[Any], anchor: str | None, is_map: bool) -> None:
        self.field, self.anchor, self.is_map = field, anchor, is_map
        self.size = 1                        # values, itself included, after expansion
        self.height = 1                      # nesting levels of collections, itself included
        self.count = 0                       # children so far
        self.key: Any = None                 # a mapping's pending key event (None: expecting one)
        self.keys: dict[tuple[Any, ...], int] = {}   # its scalar keys so far -> line


def _scan(text: str) -> None:
    """Check the document's events before anything is composed from them: nesting depth,
    values after alias expansion, aliases inside their own anchor, keys given twice and
    integers too long to convert (module docstring). Raises _InputError or YAMLError."""
    shapes: dict[str, tuple[int, int]] = {}          # anchor -> (size, height) of its node
    # (height: levels of collections; a scalar has 0, and the depth limit counts levels)
    stack: list[_Frame] = []

    def field() -> list[Any]:
        return stack[-1].field if stack else []

    def add(size: int, height: int, event: Any, key_event: Any = None) -> None:
        """A complete child (size, height) of the innermost open node."""
        if not stack:
            return
        top = stack[-1]
        top.size += size
        top.count += 1
        top.height = max(top.height, height + 1)
        if top.size > MAX_YAML_NODES:
            raise _InputError(top.field, f"more than {MAX_YAML_NODES:,} values after YAML "
                              "alias expansion", event.start_mark)
        if len(stack) - 1 + top.height > MAX_YAML_DEPTH:
            raise _InputError(top.field, f"nested deeper than {MAX_YAML_DEPTH} levels "
                              "(through a YAML alias)", event.start_mark)
        if not top.is_map:
            return
        if top.key is None:                          # this child is a key
            top.key = key_event if key_event is not None else event
            if isinstance(key_event, yaml.ScalarEvent) and key_event.value != "<<":
                ident = (key_event.tag, key_event.value, key_event.implicit[0])
                if ident in top.keys:
                    lines = sorted({top.keys[ident], key_event.start_mark.line + 1})
                    raise _InputError(top.field + [key_event.value], f"given twice (line"
                                      f"{'s' if len(lines) > 1 else ''} "
                                      f"{' and '.join(map(str, lines))}; YAML would silently "
                                      "keep the last)")
                top.keys[ident] = key_event.start_mark.line + 1
        else:
            top.key = None

    def child_field() -> list[Any]:
        if not stack:
            return []
        top = stack[-1]
        if not top.is_map:
            return top.field + [top.count]
        if top.key is None:
            return top.field
        key = top.key
        return top.field + [key.value if isinstance(key, yaml.ScalarEvent) else "(key)"]

    for event in yaml.parse(text, Loader=_FastLoader):
        if isinstance(event, yaml.ScalarEvent):
            if (event.implicit[0] and len(event.value) > _MAX_INT_DIGITS
                    and _RESOLVER.resolve(ScalarNode, event.value, (True, False))
                    == "tag:yaml.org,2002:int"):
                raise _InputError(child_field(), f"{quote(event.value)} is too large (a "
                                  f"number of magnitude at most {_MAGNITUDE})",
                                  event.start_mark)
            if event.anchor is not None:
                shapes[event.anchor] = (1, 0)
            add(1, 0, event, event)
        elif isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            if len(stack) >= MAX_YAML_DEPTH:
                raise _InputError(child_field(), f"nested deeper than {MAX_YAML_DEPTH} levels",
                                  event.start_mark)
            stack.append(_Frame(child_field(), event.anchor,
                                isinstance(event, yaml.MappingStartEvent)))
        elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
            done = stack.pop()
            if done.anchor is not None:
                shapes[done.anchor] = (done.size, done.height)
            add(done.size, done.height, event)
        elif isinstance(event, yaml.AliasEvent):
            if event.anchor not in shapes:
                if any(frame.anchor == event.anchor for frame in stack):
                    raise _InputError(child_field(), f"alias *{event.anchor[:QUOTE_CHARS]} "
                                      "inside its own anchor (a recursive structure)",
                                      event.start_mark)
                continue                             # undefined: the composer says so
            size, height = shapes[event.anchor]
            add(size, height, event)


class _Loader(_FastLoader):
    """The safe loader, with one check the events cannot make: keys that are different
    text but the same value (1 and 1.0, yes and true)."""

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        merges = isinstance(node, MappingNode) and any(k.tag == _MERGE_TAG
                                                       for k, _ in node.value)
        written = len(node.value) if isinstance(node, MappingNode) else 0
        mapping = super().construct_mapping(node, deep=deep)
        if not merges and len(mapping) < written:
            raise _InputError(None, "a key given twice (keys that YAML reads as the same "
                              "value, e.g. 1 and 1.0)", node.start_mark)
        return mapping


def _check_values(data: Any, field: list[Any]) -> None:
    """Plain data only: string keys, finite numbers of bounded magnitude (module docstring)."""
    if isinstance(data, dict):
        for key, value in data.items():
            if not isinstance(key, str):
                raise _InputError(field + [key], f"the key {quote(key)} is not text (YAML "
                                  f"reads it as {_kind(key)}: quote it)")
            _check_values(value, field + [key])
    elif isinstance(data, list):
        for i, value in enumerate(data):
            _check_values(value, field + [i])
    elif isinstance(data, bool) or data is None or isinstance(data, str):
        return
    elif isinstance(data, (int, float)):
        if not math.isfinite(data) or abs(data) > MAX_MAGNITUDE:
            raise _InputError(field, f"{quote(data)} is not a number gaitopt accepts (finite, "
                              f"of magnitude at most {_MAGNITUDE})")
    else:
        raise _InputError(field, f"YAML reads this as {_kind(data)}, which is no gaitopt "
                          "value (quote it to make it text)")


def plain_value(value: Any, field: str, where: str) -> Any:
    """A value given through the API (``Problem.replace``, ``Sweep.replace``,
    ``Calibration.replace``) as the reader would have read it from a file: held to the same
    rules (:func:`_check_values`: finite numbers of magnitude at most ``MAX_MAGNITUDE``,
    text keys, plain types), so no path around the file reader accepts a mass of 1e300 kg
    that a file could not give. NumPy scalars and arrays, and tuples, become the plain
    numbers and lists they stand for (``np.int64(2)`` from ``np.arange`` is a number, as
    ``np.float64`` already was by inheritance).

    Raises
    ------
    ProblemError
        ``<where>: <field>: ...``, as for a file.
    """
    value = _plain(value)
    try:
        _check_values(value, field.split("."))
    except _InputError as exc:
        raise ProblemError(f"{where}: {exc}") from None
    return value


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    tolist = getattr(value, "tolist", None)       # NumPy scalars and arrays
    if callable(tolist) and type(value).__module__ == "numpy":
        return _plain(tolist())
    return value


def _kind(value: Any) -> str:
    names = {bool: "a boolean", int: "an integer", float: "a number", type(None): "null",
             bytes: "binary data", datetime.date: "a date", datetime.datetime: "a timestamp",
             set: "a set"}
    return names.get(type(value), f"a {type(value).__name__}")


def plain_copy(data: Any) -> Any:
    """A deep copy of plain data (mappings, lists, scalars: what :func:`read_input` returns),
    about 2.5x faster than ``copy.deepcopy``; other objects are shared, not copied."""
    if isinstance(data, dict):
        return {key: plain_copy(value) for key, value in data.items()}
    if isinstance(data, list):
        return [plain_copy(value) for value in data]
    return data


def read_input(path: str | Path) -> dict[str, Any]:
    """Read one input file (YAML, of which JSON is a subset) into plain, checked data.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict
        The file's top-level mapping.

    Raises
    ------
    ProblemError
        One line: the file is missing, too large, unreadable, not UTF-8, malformed YAML,
        beyond a limit, or holds a value that is no plain, finite, bounded datum.
    """
    path = Path(path)
    try:
        if not path.is_file():
            what = ("file not found" if not path.exists() else "file not found (a folder)"
                    if path.is_dir() else "not a regular file")
            raise ProblemError(f"{path}: {what}")
        with path.open("rb") as fh:
            content = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ProblemError(f"{path}: cannot read: {exc.strerror or type(exc).__name__}") \
            from None
    if len(content) > MAX_FILE_BYTES:
        raise ProblemError(f"{path}: larger than {MAX_FILE_BYTES:,} bytes (a problem or robot "
                           "file is a few kB)")
    try:
        text = content.decode("utf-8")
    except UnicodeDecodeError:
        raise ProblemError(f"{path}: not a UTF-8 text file") from None
    loader = None
    try:
        _scan(text)
        loader = _Loader(text)
        data = loader.get_single_data()
        _check_values(data, [])
    except _InputError as exc:
        raise ProblemError(f"{path}: {exc}") from None
    except yaml.reader.ReaderError as exc:           # a character YAML does not allow
        line = text.count("\n", 0, exc.position) + 1
        code = exc.character if isinstance(exc.character, int) else ord(exc.character)
        raise ProblemError(f"{path}: malformed YAML at line {line}: special characters are "
                           f"not allowed (#x{code:04x})") from None
    except yaml.YAMLError as exc:
        raise ProblemError(f"{path}: malformed YAML{_yaml_problem(exc)}") from None
    finally:
        if loader is not None:
            loader.dispose()
    if not isinstance(data, dict):
        raise ProblemError(f"{path}: expected a mapping at the top level")
    return data


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """' at line N: what' from PyYAML's error, on one line and truncated."""
    mark = getattr(exc, "problem_mark", None)
    line = f" at line {mark.line + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or " ".join(str(exc).split())
    problem = " ".join(problem.split())
    if len(problem) > 100:
        problem = problem[:97] + "..."
    start = getattr(exc, "context_mark", None)
    if (getattr(exc, "context", None) and start is not None and mark is not None
            and start.line != mark.line):
        problem += f" ({' '.join(exc.context.split())[:QUOTE_CHARS]} started at line " \
                   f"{start.line + 1})"
    return f"{line}: {problem}"
