"""JSON text out: each scalar is written exactly as ``json.dumps`` writes it."""

from __future__ import annotations

import enum
import json
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dtapp.formats.jsontext import _scalar

SCALARS = st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text()


class Level(enum.IntEnum):
    LOW = 1


@given(SCALARS.filter(lambda v: v not in (float("inf"), float("-inf"))))
def test_scalars_are_written_as_json_dumps_writes_them(value: Any) -> None:
    assert _scalar(value) == json.dumps(value)


@pytest.mark.parametrize("value", [Level.LOW, np.float64(0.1), "caf\u00e9 \U0001f681\n\"'"])
def test_subclasses_are_written_as_json_dumps_writes_them(value: Any) -> None:
    assert _scalar(value) == json.dumps(value)


@pytest.mark.parametrize("value", [float("inf"), float("nan"), np.float64("-inf")])
def test_non_finite_numbers_are_refused(value: float) -> None:
    with pytest.raises(ValueError, match="non-finite"):
        _scalar(value)


def test_other_values_fail_as_in_json_dumps() -> None:
    with pytest.raises(TypeError):
        _scalar(np.int64(3))
