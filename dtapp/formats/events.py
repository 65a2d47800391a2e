"""Request streams, ``dtapp-events/1`` (FORMATS.md, "Request streams"): a header line, then
one event a line (``request``, ``constraint``, ``cancel``), sorted by ``t``.

:class:`EventReader` checks each line as it comes, with the state a stream's rules need
(the last ``t``, the ids used so far), so a controller can take a stream line by line and a
live caller gets the same message for the same fault. A fault raises
:class:`~dtapp.errors.EventsError` starting with the line number (when known) and the JSON
path; the lines before it stand.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.errors import EventsError
from dtapp.formats import jsontext
from dtapp.formats.checks import ROOT, Reader, describe, join, number_text
from dtapp.formats.reading import check_format
from dtapp.formats.scenario import parse_no_fly_zone, parse_uav
from dtapp.model import Fleet, NoFlyZone, Scenario

EVENTS_FORMAT = "dtapp-events/1"
EVENT_TYPES = ("request", "constraint", "cancel")


@dataclass(frozen=True, eq=False)
class RequestEvent:
    """An operation request received at ``t``: ``uav`` is its one-row fleet."""

    t: float
    uav: Fleet

    @property
    def id(self) -> str:
        return self.uav.ids[0]


@dataclass(frozen=True, eq=False)
class ConstraintEvent:
    """A temporary no-fly zone announced at ``t``."""

    t: float
    nfz: NoFlyZone

    @property
    def id(self) -> str:
        return self.nfz.id


@dataclass(frozen=True)
class CancelEvent:
    """The withdrawal, at ``t``, of the request ``id``."""

    t: float
    id: str


Event = RequestEvent | ConstraintEvent | CancelEvent


class EventReader:
    """Checks a stream's events one by one against the map and the events before them."""

    def __init__(self, map_scenario: Scenario) -> None:
        self.map = map_scenario
        self._mask: NDArray[np.bool_] | None = (
            None if map_scenario.obstacles.is_empty() else map_scenario.obstacle_mask
        )
        self.last_t = 0.0
        self.requests: set[str] = set()
        self.zones: set[str] = {z.id for z in map_scenario.no_fly_zones}

    def header(self, data: Any, line: int | None = 1) -> None:
        """Check the header object (``format`` and an optional ``map`` name)."""
        r = Reader(EventsError)
        try:
            check_format(r, data, EVENTS_FORMAT)
            top = r.obj(data, ROOT, required=("format",), optional=("map",))
            if "map" in top:
                r.string(top["map"], "map")
        except EventsError as err:
            raise _at(line, err) from None

    def event(self, data: Any, line: int | None = None) -> Event:
        """One event object, checked (and remembered: its id is used from now on)."""
        try:
            event = self._parse(data)
        except EventsError as err:
            raise _at(line, err) from None
        self.last_t = event.t
        if isinstance(event, RequestEvent):
            self.requests.add(event.id)
        elif isinstance(event, ConstraintEvent):
            self.zones.add(event.id)
        return event

    def check(self, data: Any, line: int | None = None) -> Event:
        """One event object, checked against the events so far but not remembered (a live
        caller's event, refused or taken on its own)."""
        try:
            return self._parse(data)
        except EventsError as err:
            raise _at(line, err) from None

    def _parse(self, data: Any) -> Event:
        r = Reader(EventsError)
        o = r.obj(data, ROOT, required=("t", "type"), optional=("uav", "nfz", "id"))
        t = r.number(o["t"], "t", ge=0.0)
        if t < self.last_t:
            raise r.fail(
                "t",
                f"must be >= the previous event's t ({number_text(self.last_t)}), got "
                f"{number_text(t)}",
            )
        kind = o["type"]
        if kind not in EVENT_TYPES:
            raise r.fail("type", f"must be one of {list(EVENT_TYPES)}, got {describe(kind)}")
        needed = {"request": "uav", "constraint": "nfz", "cancel": "id"}[kind]
        for key in ("uav", "nfz", "id"):
            if key == needed and key not in o:
                raise r.fail(key, f"required key is missing (a {kind} event)")
            if key != needed and key in o:
                raise r.fail(key, f"not a key of a {kind} event")
        if kind == "request":
            uav = parse_uav(o["uav"], "uav", self.map.grid, self._mask, EventsError)
            uid = uav.ids[0]
            if uid in self.requests:
                raise r.fail("uav.id", f"duplicate id {uid!r} (requested before)")
            t_init = float(uav.t_init[0])
            if t_init < t:
                raise r.fail(
                    "uav.t_init", f"must be >= t ({number_text(t)}), got {number_text(t_init)}"
                )
            return RequestEvent(t, uav)
        if kind == "constraint":
            zone = parse_no_fly_zone(o["nfz"], "nfz", self.map.grid.shape, EventsError)
            if zone.id in self.zones:
                raise r.fail("nfz.id", f"duplicate id {zone.id!r} (used by the map or before)")
            if zone.t_start < t:
                raise r.fail(
                    "nfz.t_start",
                    f"must be >= t ({number_text(t)}): nothing is retroactive, got "
                    f"{number_text(zone.t_start)}",
                )
            return ConstraintEvent(t, zone)
        target = r.string(o["id"], "id", nonempty=True)
        if target not in self.requests:
            raise r.fail("id", f"unknown request {target!r} (not requested before)")
        return CancelEvent(t, target)


def _at(line: int | None, err: EventsError) -> EventsError:
    return EventsError(f"line {line}: {err}" if line is not None else str(err))


def parse_line(text: str, line: int | None) -> Any:
    """One line's JSON (strict: the text rules of :mod:`dtapp.formats.jsontext`)."""
    try:
        return jsontext.loads(text)
    except jsontext.JsonSyntaxError as err:
        raise EventsError(f"line {line}: {err}" if line is not None else str(err)) from None


def read_events(lines: Iterable[str], map_scenario: Scenario) -> Iterator[Event]:
    """The events of a stream's lines (header first), checked as they are read; blank lines
    are skipped (they still count in line numbers)."""
    reader = EventReader(map_scenario)
    seen_header = False
    for number, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        data = parse_line(text, number)
        if not seen_header:
            reader.header(data, number)
            seen_header = True
            continue
        yield reader.event(data, number)
    if not seen_header:
        raise EventsError("line 1: the stream is empty (expected a dtapp-events/1 header)")


def open_events(path: str | os.PathLike[str]) -> Iterator[str]:
    """A stream file's lines, read lazily; unreadable files raise :class:`EventsError`."""
    try:
        handle = open(path, encoding="utf-8")  # noqa: SIM115 - closed by the generator
    except OSError as err:
        raise EventsError(f"{os.fspath(path)}: cannot read: {err.strerror or err}") from None
    with handle:
        try:
            yield from handle
        except UnicodeDecodeError:
            raise EventsError(f"{os.fspath(path)}: not UTF-8 text") from None


def header_json(map_name: str) -> dict[str, Any]:
    return {"format": EVENTS_FORMAT, "map": map_name}


def event_to_json(event: Event) -> dict[str, Any]:
    """The event as a ``dtapp-events/1`` line's object."""
    from dtapp.formats.scenario import scenario_uav_json, zone_json

    if isinstance(event, RequestEvent):
        return {"t": event.t, "type": "request", "uav": scenario_uav_json(event.uav, 0)}
    if isinstance(event, ConstraintEvent):
        return {"t": event.t, "type": "constraint", "nfz": zone_json(event.nfz)}
    return {"t": event.t, "type": "cancel", "id": event.id}


def events_text(map_name: str, events: Iterable[Event]) -> str:
    """A whole stream as text, one compact JSON object a line."""
    rows = [header_json(map_name), *(event_to_json(e) for e in events)]
    return "".join(jsontext.dumps_line(row) + "\n" for row in rows)


__all__ = [
    "EVENTS_FORMAT",
    "CancelEvent",
    "ConstraintEvent",
    "Event",
    "EventReader",
    "RequestEvent",
    "event_to_json",
    "events_text",
    "join",
    "open_events",
    "read_events",
]
