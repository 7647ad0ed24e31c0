"""The input layer's common ground: one frozen base class, SI quantities, field errors.

Every YAML section's schema (:mod:`.robot`, :mod:`.problem`, :mod:`.optimize`,
:mod:`.calibrate`, :mod:`.sweep`) is built on :class:`Frozen`: unknown keys are errors,
values are immutable after validation, NaN and infinity refused. A number of a robot file
may be written plainly (``0.3``) or with its provenance and unit::

    length: {value: 0.30, unit: m, source: "estimate: photo of the prototype in Fig. 1"}

A unit, when given, must be the SI unit gaitopt expects for that field (no conversion is
done: a wrong unit is an input error, not a silent factor of 100).
"""

from __future__ import annotations

import contextlib
import functools
import math
import typing
from dataclasses import dataclass
from typing import Annotated, Any

import annotated_types
from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationInfo, field_validator
from pydantic.fields import FieldInfo

from ..reader import quote


class FieldError(ValueError):
    """A model validator's error about one of the model's fields (appended to the location)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


# --------------------------------------------------------------------------- SI quantities
@dataclass(frozen=True)
class Unit:
    """The SI unit of a float field, kept in its type's metadata (see :func:`unit_of`)."""

    symbol: str


_BOUNDS = {"gt": annotated_types.Gt, "ge": annotated_types.Ge, "lt": annotated_types.Lt,
           "le": annotated_types.Le}


def unit_of(field: FieldInfo) -> str:
    """The SI unit of a field declared with an SI type (also inside ``list[...] | None``);
    '' if it has none."""
    stack: list[Any] = [*field.metadata, field.annotation]
    while stack:
        item = stack.pop()
        if isinstance(item, Unit):
            return item.symbol
        stack.extend(getattr(item, "__metadata__", ()))
        stack.extend(typing.get_args(item))
    return ""


def si(unit: str, **constraints: Any) -> Any:
    """A float field in SI ``unit`` that also accepts ``{value, unit, source, note}``.

    The type carries plain markers only (the unit, annotated-types bounds), no ``Field``:
    pydantic before 2.12 merged a field's ``Field(...)`` into the ``FieldInfo`` of a shared
    ``Annotated`` type in place, so one field's default leaked into every other field of that
    type (a missing ``gait.drive.left`` silently became 5.0).
    """

    def unwrap(raw: Any) -> Any:
        if isinstance(raw, dict):
            unknown = set(raw) - {"value", "unit", "source", "note"}
            if unknown:
                raise ValueError(f"unknown key(s) {quote(sorted(map(str, unknown)))} in a "
                                 "quantity (allowed: value, unit, source, note)")
            if "value" not in raw:
                raise ValueError("a quantity written as a mapping needs 'value'")
            given = raw.get("unit")
            if given is not None and str(given) != unit:
                raise ValueError(f"unit {quote(given)} given, expected '{unit}' (gaitopt takes "
                                 "SI values only and does not convert)")
            raw = raw["value"]
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            hint = ""
            if isinstance(raw, str):
                with contextlib.suppress(ValueError):
                    float(raw)
                    hint = (" (YAML reads this as text: write a decimal point and a signed "
                            "exponent, e.g. 1.0e-3)")
            what = "a number" if unit == "1" else f"a number in {unit}"
            raise ValueError(f"expected {what}, got {quote(raw)}{hint}")
        try:
            value = float(raw)
        except OverflowError:                     # an integer beyond any float
            value = math.inf
        if not math.isfinite(value):
            raise ValueError(f"expected a finite number, got {quote(raw)}")
        return value

    bounds = [_BOUNDS[name](value) for name, value in constraints.items()]
    return Annotated[float, BeforeValidator(unwrap), Unit(unit), *bounds]


Length = si("m", gt=0)
Offset = si("m", ge=0)
Mass = si("kg", gt=0)
Inertia = si("kg*m^2", gt=0)
Area = si("m^2", ge=0)
Angle = si("rad")
Dimensionless = si("1")


def _leaf_types(annotation: Any) -> set[Any]:
    """The types a value of ``annotation`` (or an item of it) may finally be: through
    ``Annotated``, unions, ``list``/``tuple``/``dict`` values; a ``Literal`` counts as one
    leaf, ``"literal"``."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _leaf_types(typing.get_args(annotation)[0])
    if origin is typing.Literal:
        return {"literal"}
    if origin is None:
        return {annotation}
    args = typing.get_args(annotation)
    if origin is dict:
        args = args[1:]
    return set().union(*(_leaf_types(a) for a in args if a is not Ellipsis)) or {origin}


@functools.cache
def _numbers_only(model: type[BaseModel], name: str) -> bool:
    """Whether a field holds numbers (or lists, tuples, mappings of them) and never a bool;
    an SI field (:func:`si`) refuses bools itself, naming its unit."""
    field = model.model_fields[name]
    leaves = _leaf_types(field.annotation)
    return (not unit_of(field) and bool(leaves & {int, float})
            and leaves <= {int, float, type(None), "literal"})


def _contains_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)):
        return any(_contains_bool(v) for v in value)
    if isinstance(value, dict):
        return any(_contains_bool(v) for v in value.values())
    return False


class Frozen(BaseModel):
    """The base of every schema: unknown keys refused, immutable, finite numbers only."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_booleans_as_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        """Refuse ``true``/``false`` where a number is expected: pydantic's lax mode reads
        them as 1 and 0 (``substeps: yes`` was one substep, ``max: true`` a bound of 1)."""
        if _numbers_only(cls, info.field_name) and _contains_bool(value):
            raise ValueError(f"expected a number, got {quote(value)}")
        return value

