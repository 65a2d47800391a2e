"""Reading request streams (``dtapp-events/1``): each line checked as it comes, faults named
by line and JSON path, and writing them back byte for byte."""

from __future__ import annotations

import json

import pytest

from dtapp import parse_scenario
from dtapp.errors import EventsError
from dtapp.formats.events import (
    CancelEvent,
    ConstraintEvent,
    RequestEvent,
    event_to_json,
    events_text,
    read_events,
)
from tests import builders as b

HEADER = json.dumps({"format": "dtapp-events/1", "map": "tiny"})
ZONE = {"id": "z", "boxes": [[1, 1, 1, 2, 2, 2]], "t_start": 3.0, "t_end": 9.0}


def _map() -> object:
    return parse_scenario(
        b.scenario(
            [],
            obstacles={"boxes": [[4, 4, 0, 6, 6, 2]]},
            no_fly_zones=[
                {"id": "old", "boxes": [[0, 0, 3, 2, 2, 4]], "t_start": 0.0, "t_end": 5.0}
            ],
        )
    )


def _lines(*events: dict[str, object]) -> list[str]:
    return [HEADER, *(json.dumps(e) for e in events)]


def test_a_stream_reads_into_typed_events_and_back() -> None:
    lines = _lines(
        {"t": 0.5, "type": "request", "uav": b.uav("a", t_init=1.0)},
        {
            "t": 0.5,
            "type": "constraint",
            "nfz": {"id": "z", "boxes": [[1, 1, 1, 2, 2, 2]], "t_start": 3.0, "t_end": 9.0},
        },
        {"t": 0.75, "type": "cancel", "id": "a"},
    )
    events = list(read_events(lines, _map()))
    assert [type(e) for e in events] == [RequestEvent, ConstraintEvent, CancelEvent]
    assert events[0].id == "a" and events[1].nfz.t_end == 9.0
    again = events_text("tiny", events).splitlines()
    assert list(read_events(again, _map()))[2] == events[2]
    assert json.loads(again[1])["uav"]["wait"] == 2.0  # defaults written out
    assert event_to_json(events[2]) == {"t": 0.75, "type": "cancel", "id": "a"}


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("{", "line 2: line 1 column 2: not valid JSON"),
        ('{"t": 1, "type": "request"}', "line 2: uav: required key is missing"),
        ('{"t": -1, "type": "cancel", "id": "a"}', "line 2: t: must be >= 0"),
        ('{"t": 1, "type": "cancel", "id": "a", "uav": {}}', "line 2: uav: not a key of a cancel"),
        (
            json.dumps({"t": 1, "type": "request", "uav": b.uav("u", (4, 4, 0), (1, 1, 0))}),
            "line 2: uav.hub: [4, 4, 0] is inside an obstacle",
        ),
        (
            json.dumps({"t": 1, "type": "constraint", "nfz": {**ZONE, "id": "old"}}),
            "line 2: nfz.id: duplicate id 'old'",
        ),
        (
            json.dumps({"t": 1, "type": "request", "uav": b.uav("u", colour=3)}),
            "line 2: uav.colour: unknown key",
        ),
    ],
)
def test_a_bad_line_is_refused_with_its_number_and_path(line: str, message: str) -> None:
    with pytest.raises(EventsError) as caught:
        list(read_events([HEADER, line], _map()))
    assert str(caught.value).startswith(message)


def test_the_header_comes_first() -> None:
    with pytest.raises(EventsError, match=r"^line 1: format: required key is missing"):
        list(read_events(['{"t": 1, "type": "cancel", "id": "a"}'], _map()))
    with pytest.raises(EventsError, match=r"^line 1: format: must be 'dtapp-events/1'"):
        list(read_events(['{"format": "dtapp-scenario/1"}'], _map()))
    with pytest.raises(EventsError, match="stream is empty"):
        list(read_events(["", "  "], _map()))
