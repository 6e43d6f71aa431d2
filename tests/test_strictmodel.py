"""strictmodel: every parameter model's number fields take numbers, not strings or booleans
(pydantic's lax mode converts both), the world file's specs and the controllers' Params."""

from __future__ import annotations

from typing import Annotated

import pydantic
import pytest
from pydantic import Field

from nomad_pymunk.control import bug2, potential_field, vfh
from nomad_pymunk.strictmodel import number_kinds


def test_number_kinds_by_hand() -> None:
    assert number_kinds(float) == (float,)
    assert number_kinds(int) == (int,)
    assert number_kinds(float | None) == (float,)
    assert number_kinds(Annotated[float, Field(gt=0)] | None) == (float,)
    assert number_kinds(str) == ()
    assert number_kinds(tuple[float, float]) == ()  # a point: its own shape check
    assert number_kinds(bool) == ()


def _first_number(params: type[pydantic.BaseModel]) -> str:
    return next(k for k, f in params.model_fields.items() if number_kinds(f.annotation))


@pytest.mark.parametrize("params, key, number", [
    (vfh.Params, "cell_size", 0.2), (vfh.Params, "c_max", 10),
    (potential_field.Params, _first_number(potential_field.Params), None),
    (bug2.Params, _first_number(bug2.Params), None),
])
def test_the_controllers_params_refuse_quoted_numbers_and_booleans(params, key, number):
    """`[controller.params] cell_size = "0.1"` ran VFH+ with 0.1 m cells; now `run` refuses
    it (exit 2: 'controller.params.cell_size: a number is needed (without quotes)')."""
    field = params.model_fields[key]
    assert number_kinds(field.annotation), key  # a number field
    for bad in ("0.1", True):
        with pytest.raises(pydantic.ValidationError, match="is needed \\(without quotes\\)"):
            params(**{key: bad})
    if number is not None:
        assert getattr(params(**{key: number}), key) == number
