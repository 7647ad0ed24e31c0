"""Pydantic's validation errors as gaitopt's one-line messages: file, field, problem, value."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from .. import dotted
from ..reader import field_name, quote
from .base import FieldError
from .optimize import UNION_TAGS


def error_location(err: ValidationError) -> list[Any]:
    """The first error's location, including the field a model validator named."""
    first = err.errors()[0]
    cause = first.get("ctx", {}).get("error")
    extra = dotted.split(cause.field) if isinstance(cause, FieldError) else []
    loc = list(first["loc"])
    # a tagged union's tag (a list or a sample of starts, one objective or a weighted sum)
    # is no field
    loc = [part for i, part in enumerate(loc)
           if not (i and part in UNION_TAGS.get(str(loc[i - 1]), ()))]
    if loc and loc[-1] == "[key]":          # a mapping's key: the key itself names it
        loc.pop()
    return [*loc, *extra]


def format_error(err: ValidationError, where: str, prefix: str = "") -> str:
    """One line for pydantic's first error: the file, the field, the problem, the value
    (quoted, truncated)."""
    first = err.errors()[0]
    loc = prefix + field_name(error_location(err)) if error_location(err) else (
        prefix.rstrip(".") or "(top level)")
    kind = first["type"]
    if kind == "extra_forbidden":
        return f"{where}: {loc}: unknown key"
    if kind == "missing":
        return f"{where}: {loc}: missing required field"
    msg = " ".join(first["msg"].removeprefix("Value error, ").split())
    shown = first.get("input")
    if isinstance(shown, dict) and "value" in shown:  # a {value, unit, source} quantity
        shown = shown["value"]
    # value errors are gaitopt's own messages and already show the input where useful
    hide = kind == "value_error" or isinstance(shown, (dict, list)) or shown is None
    return f"{where}: {loc}: {msg}{'' if hide else f' (got {quote(shown)})'}"
