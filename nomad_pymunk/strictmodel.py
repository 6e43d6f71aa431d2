"""The pydantic base of every parameter model: a number-valued field takes a number.

Pydantic's lax mode converts ``"0.3"`` and ``true`` to 0.3 and 1.0, so a quoted value or a
boolean in a world file ran as a number nobody wrote. :class:`StrictNumbers` refuses both
for every field whose type is float or int (also inside ``float | None`` and ``Annotated``);
an int is still a float (``v0 = 1``). The world file's specs (``worldfile.schema``) and the
controllers' own ``Params`` (vfh+, potential-field, bug2) derive from it.
"""

from __future__ import annotations

import types
import typing
from typing import Annotated, Any

from pydantic import BaseModel, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError


def number_kinds(annotation: Any) -> tuple[type, ...]:
    """The number types (float, int) a field's annotation admits, directly or in a union
    (``float | None``); () for any other field."""
    args = typing.get_args(annotation) if typing.get_origin(annotation) in (
        typing.Union, types.UnionType) else (annotation,)
    args = tuple(typing.get_args(a)[0] if typing.get_origin(a) is Annotated else a
                 for a in args)
    return tuple(a for a in args if a in (float, int))


class StrictNumbers(BaseModel):
    """A model whose number-valued fields refuse strings and booleans (error type
    ``number``: "a number is needed (without quotes)", "an integer ..." for int fields)."""

    @field_validator("*", mode="before")
    @classmethod
    def _numbers_are_numbers(cls, v: Any, info: ValidationInfo) -> Any:
        if not isinstance(v, bool | str):
            return v
        field = cls.model_fields.get(info.field_name or "")
        kinds = number_kinds(field.annotation) if field is not None else ()
        if kinds:
            what = "an integer" if kinds == (int,) else "a number"
            raise PydanticCustomError("number", f"{what} is needed (without quotes)")
        return v
