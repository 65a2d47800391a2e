"""The HTTP bodies of ``dtapp serve`` as pydantic models (the OpenAPI schema at
``/openapi.json``). They check shapes and JSON types; the formats' own rules (ranges, cells
inside the grid and outside obstacles, ``t_init >= t``) are checked by the same parsers as
a scenario's, and their messages name the JSON path (``uav.speed: must be > 0, got -1``).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

State = Literal["accepted", "rejected", "contingent", "cancelled"]


class _Body(BaseModel):
    # Extension keys ("x-...") pass through to the formats' parser, which refuses others.
    model_config = ConfigDict(extra="allow", strict=True)


class Uav(_Body):
    """A UAV object of ``dtapp-scenario/1``; ``id``, if given, equals the URL's."""

    id: str | None = None
    hub: list[int] = Field(min_length=3, max_length=3)
    delivery: list[int] = Field(min_length=3, max_length=3)
    t_init: float
    speed: float
    radius: float
    wait: float | None = None
    mission: Literal["roundtrip", "outbound"] | None = None
    deadline: float | None = None
    endurance: float | None = None


class OperationRequest(_Body):
    model_config = ConfigDict(extra="forbid", strict=True)

    request_id: str = Field(min_length=1, max_length=200)
    uav: Uav


class Operation(BaseModel):
    id: str
    operator: str
    state: State
    version: int
    ovn: str
    path: list[list[float]] | None
    reason: str | None


class Constraint(_Body):
    """A no-fly-zone object of ``dtapp-scenario/1`` without its ``id`` (the URL's)."""

    t_start: float
    t_end: float
    voxels: list[list[int]] | None = None
    boxes: list[list[int]] | None = None


class ConstraintAnswer(BaseModel):
    id: str
    replanned: list[str]
    contingent: list[str]


class Clock(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    t: float


class Airspace(BaseModel):
    scenario: dict[str, Any]
    solution: dict[str, Any]


class Events(BaseModel):
    events: list[dict[str, Any]]


class Health(BaseModel):
    status: Literal["ok"]
    clock: Literal["wall", "manual"]
    t: float


class Error(BaseModel):
    detail: str


def dump(model: BaseModel) -> dict[str, Any]:
    """A body as the formats' parser takes it: the keys the caller gave, nothing added."""
    return model.model_dump(exclude_unset=True, mode="json")
