"""Dotted paths into a problem mapping (``gait.drive.left``, ``cpg.amplitude_scales.2``).

The one place that walks them, for sweeps (each case's values, derived values),
:meth:`gaitopt.spec.Problem.replace`, calibrations (a parameter's value, the calibrated
robot file), ``robot_overrides`` (:func:`deep_merge`) and the reports: a part names a
mapping's key, a list item by its index, or a validated model's field. Setting creates
mappings where missing; a path running through a plain value is an input error naming it.
"""

from __future__ import annotations

import copy
from typing import Any

from .reader import ProblemError, plain_value, quote


def split(path: str) -> list[str]:
    """The parts of a dotted path (``"body.3.mass"`` -> ``["body", "3", "mass"]``)."""
    return path.split(".")


def is_path(text: Any) -> bool:
    """Whether ``text`` is a dotted path: text of non-empty parts."""
    return isinstance(text, str) and bool(text) and all(split(text))


def root(path: str) -> str:
    """The first part of a dotted path (the section it points into)."""
    return split(path)[0]


def child(node: Any, part: str | int, default: Any = None) -> Any:
    """One step: a mapping's key, a list item by its index, else an object's attribute
    (a validated model's field); ``default`` when there is none."""
    if isinstance(node, dict):
        return node.get(part, default)
    if isinstance(node, (list, tuple)):
        index = part if isinstance(part, int) else int(part) if str(part).isdigit() else -1
        return node[index] if 0 <= index < len(node) else default
    if node is None or isinstance(node, (str, int, float, bool)):
        return default
    return getattr(node, str(part), default)


def get(node: Any, path: str, default: Any = None) -> Any:
    """The value at ``path`` (mappings, lists, models); ``default`` if the path is missing."""
    missing = object()
    for part in split(path):
        node = child(node, part, missing)
        if node is missing:
            return default
    return node


def parent_of(node: Any, path: str) -> tuple[Any, str | int]:
    """The container at ``path`` minus its last part, and that part (an index for a list):
    ``container[key]`` is the value at ``path``. LookupError if the container is missing."""
    *parents, last = split(path)
    container = get(node, ".".join(parents)) if parents else node
    if container is None:
        raise LookupError(f"{path}: no mapping or list at {'.'.join(parents)}")
    return container, int(last) if isinstance(container, list) else last


def no_item(here: str, index: str | int, size: int) -> str:
    """The message for a list item that does not exist (``set_path``, ``deep_merge``)."""
    return f"{here}: no item {index} in a list of {size} values"


def set_path(raw: dict[str, Any], path: str, value: Any, where: str,
             keep_quantity: bool = False) -> None:
    """Set ``value`` at the dotted ``path`` of a problem mapping, creating missing mappings.

    ``keep_quantity``: where the path ends at a quantity written ``{value, unit, source}``,
    set its value and keep the rest (a robot file's provenance).

    Raises
    ------
    ProblemError
        When the path runs through a value that is neither a mapping nor a list, or names a
        list item that does not exist.
    """
    node: Any = raw
    parts = split(path)
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        here = ".".join(parts[: depth + 1])
        if isinstance(node, dict):
            key: Any = part
        elif isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ProblemError(f"{where}: {no_item(here, part, len(node))}")
            key = int(part)
        else:
            parent = ".".join(parts[:depth])
            raise ProblemError(f"{where}: {here}: {parent} is {quote(node)}, not a mapping")
        if not last:
            if isinstance(node, dict) and node.get(key) is None:
                node[key] = {}
            node = node[key]
        elif keep_quantity and isinstance(child(node, key), dict) and "value" in node[key]:
            node[key]["value"] = copy.deepcopy(value)
        else:
            node[key] = copy.deepcopy(value)


def set_paths(raw: dict[str, Any], changes: dict[str, Any], where: str) -> None:
    """Set each of ``changes`` (dotted path -> value given through the API) in ``raw``,
    each value held to a file's rules first (:func:`gaitopt.reader.plain_value`): the
    ``replace`` of a problem, a sweep and a calibration.

    Raises
    ------
    ProblemError
        A value a file could not give, or a path :func:`set_path` refuses.
    """
    for path, value in changes.items():
        set_path(raw, path, plain_value(value, path, where), where)


def deep_merge(base: dict[str, Any], extra: dict[str, Any], _at: str = "") -> dict[str, Any]:
    """``base`` with ``extra`` merged in: mappings key by key, anything else (a list, a
    value) replaced. Both are copied (no aliasing).

    A mapping of item indices (``{"3": {"normal_area": 0.02}}``) over a list merges into
    those items: what a dotted path into a list (``robot_overrides.body.3.normal_area``, a
    sweep axis or ``replace``) makes where the overrides hold no copy of the list, since
    :func:`set_path` creates mappings. Without this the path a calibration fits could not be
    swept: the mapping replaced the robot's list of links ("Input should be a valid list").

    A mapping with other keys still replaces the list (and fails validation as one).

    Raises
    ------
    LookupError
        ``<path>: no item N in a list of M values``: an index the list does not have.
    """
    out = copy.deepcopy(base)
    for key, value in extra.items():
        here = f"{_at}.{key}" if _at else str(key)
        current = out.get(key)
        if isinstance(value, dict) and isinstance(current, dict):
            out[key] = deep_merge(current, value, here)
        elif (isinstance(value, dict) and isinstance(current, list) and value
              and all(isinstance(index, str) and index.isdigit() for index in value)):
            for index, item in value.items():
                i = int(index)
                if i >= len(current):
                    raise LookupError(no_item(f"{here}.{index}", index, len(current)))
                current[i] = (deep_merge(current[i], item, f"{here}.{index}")
                              if isinstance(item, dict) and isinstance(current[i], dict)
                              else copy.deepcopy(item))
        else:
            out[key] = copy.deepcopy(value)
    return out


def merged_from(extra: Any, loc: list[Any]) -> bool:
    """Whether :func:`deep_merge` took the value at location ``loc`` (parts, list indices as
    integers), or a parent of it, from ``extra``."""
    node, merged = extra, True      # mappings are merged into the base's, lists replace
    for part in loc:
        if isinstance(node, dict) and (part in node or str(part) in node):
            node = node[part if part in node else str(part)]    # an item merged by index
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node, merged = node[part], False
        else:
            return not (merged and isinstance(node, dict))
    return True
