"""The controller on hand-written streams (FORMATS.md, "Request streams"): each case's
decisions, and the rules C1-C4 checked by a second reading of the format on every one."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from dtapp import parse_scenario, validate
from dtapp.controller import Controller, ControllerConfig
from dtapp.errors import EventsError
from tests import builders as b
from tests.controller_rules import check_rules

CORRIDOR = dict(shape=(12, 1, 1))
"""A one-voxel corridor: two UAVs can neither pass nor cross in it."""


def _map(**top: Any) -> Any:
    return parse_scenario(b.scenario([], **top))


def _request(
    t: float, uav_id: str, hub: tuple[int, int, int], delivery: tuple[int, int, int], **fields: Any
) -> dict[str, Any]:
    item = b.uav(uav_id, hub, delivery, **{"radius": 0.4, **fields})
    return {"t": t, "type": "request", "uav": item}


def _zone(t: float, zone_id: str, box: list[int], start: float, end: float) -> dict[str, Any]:
    return {
        "t": t,
        "type": "constraint",
        "nfz": {"id": zone_id, "boxes": [box], "t_start": start, "t_end": end},
    }


def _run(
    the_map: Any, events: list[dict[str, Any]], config: ControllerConfig | None = None
) -> tuple[Controller, list[dict[str, Any]]]:
    controller = Controller(the_map, config)
    lines = [json.dumps({"format": "dtapp-events/1", "map": "tiny"})] + [
        json.dumps(e) for e in events
    ]
    out = []
    for k, event in enumerate(events):
        out += controller.submit(event, k + 2)
    out += controller.finish()
    rows = [d.to_json() for d in out]
    problems = check_rules(lines, rows, controller.airspace())
    assert problems == []
    return controller, rows


def _one(rows: list[dict[str, Any]], uid: str, event: str) -> dict[str, Any]:
    found = [r for r in rows if r["id"] == uid and r["event"] == event]
    assert len(found) == 1, (uid, event, rows)
    return found[0]


def _leaves_delivery(path: list[list[float]], delivery: tuple[int, int, int]) -> float:
    at = [k for k, r in enumerate(path) if tuple(int(v) for v in r[:3]) == delivery]
    k = at[0]
    while k + 1 < len(path) and tuple(int(v) for v in path[k + 1][:3]) == delivery:
        k += 1
    return float(path[k][3])


def test_a_request_fits_only_after_an_approved_flight_passes() -> None:
    the_map = _map(**CORRIDOR)
    events = [
        _request(0.5, "a", (0, 0, 0), (11, 0, 0)),
        _request(12.0, "b", (11, 0, 0), (0, 0, 0), t_init=13.0),
    ]
    _, rows = _run(the_map, events)
    a = _one(rows, "a", "accepted")
    bee = _one(rows, "b", "accepted")
    assert a["t"] == 10.0 and bee["t"] == 20.0
    assert a["path"][0][3] == 10.0  # a left when it was approved
    handover_end = _leaves_delivery(a["path"], (11, 0, 0))
    assert bee["path"][0][3] >= handover_end  # b waited on the ground for a to leave
    assert not [r for r in rows if r["event"] == "replanned"]  # a was not moved for b


def test_approved_flights_are_hard_rows_of_the_traffic_and_new_ones_soft() -> None:
    # an approved flight is an obstacle no later search meets; the batch's own new UAVs
    # are soft for each other while it is planned (the repair settles their conflicts)
    the_map = _map(shape=(12, 3, 1))
    first = [
        _request(0.5, "a", (0, 1, 0), (11, 1, 0)),
        _request(10.5, "b", (11, 1, 0), (0, 1, 0), t_init=11.0),
    ]
    controller, rows = _run(the_map, first)
    assert _one(rows, "a", "accepted") and _one(rows, "b", "accepted")
    index = controller.traffic.index
    approved = {op.slot for op in controller.live.values()}
    assert index.rows() == approved and index.hard_rows() == approved
    seen: list[tuple[int, set[int], set[int]]] = []
    planner = controller.ctx.leg_planner

    def spy(space: Any, request: Any, options: Any, soft: Any, row: int) -> Any:
        seen.append((row, soft.rows(), soft.hard_rows()))
        return planner(space, request, options, soft, row)

    controller.ctx.leg_planner = spy
    common = dict(t_init=31.0, wait=0.0, mission="outbound")
    out = controller.submit(_request(30.5, "p", (0, 0, 0), (11, 0, 0), **common), 4)
    out += controller.submit(_request(30.6, "q", (11, 0, 0), (0, 0, 0), **common), 5)
    out += controller.finish()
    assert sorted(d.event for d in out) == ["accepted", "accepted"]
    assert seen and all(hard == approved for _, _, hard in seen)
    assert any(rows_then - approved - {row} for row, rows_then, _ in seen)  # a soft peer
    assert index.hard_rows() == {op.slot for op in controller.live.values()} > approved


def test_two_requests_of_one_batch_are_repaired_against_each_other() -> None:
    # p and q swap ends of a corridor with a bay at x = 3, both from t = 15. p (the earlier
    # deadline, planned first) takes the straight line and arrives at 23; q then cannot
    # reach the bay before p passes it, and waiting on the ground for p lands it at 31,
    # after its deadline 27. The repair plans q first: q straight (23), p waits in the bay
    # and arrives by its deadline.
    the_map = _map(shape=(9, 2, 1), obstacles={"boxes": [[0, 1, 0, 3, 2, 1], [4, 1, 0, 9, 2, 1]]})
    common = dict(t_init=15.0, wait=0.0, mission="outbound")
    events = [
        _request(1.0, "p", (0, 0, 0), (8, 0, 0), deadline=26.0, **common),
        _request(2.0, "q", (8, 0, 0), (0, 0, 0), deadline=27.0, **common),
    ]
    controller, rows = _run(the_map, events)
    p, q = _one(rows, "p", "accepted"), _one(rows, "q", "accepted")
    assert controller.counts["iterations"] >= 1
    assert q["path"][-1][3] == pytest.approx(23.0)
    assert [3, 1, 0] in [r[:3] for r in p["path"]]
    assert 23.0 < p["path"][-1][3] <= 26.0


def test_an_nfz_over_an_approved_route_before_take_off_replans_it_whole() -> None:
    the_map = _map(shape=(12, 3, 1))
    events = [
        _request(0.5, "a", (0, 1, 0), (11, 1, 0), t_init=100.0),
        _zone(20.0, "tfr", [5, 0, 0, 7, 2, 1], 20.0, 1000.0),
    ]
    _, rows = _run(the_map, events)
    new = _one(rows, "a", "replanned")
    assert new["version"] == 2 and new["t"] == 20.0
    assert new["path"][0][3] >= 100.0
    assert all(not (5 <= r[0] < 7 and r[1] < 2) for r in new["path"])


def test_an_nfz_over_an_airborne_flight_replans_it_from_where_it_is() -> None:
    the_map = _map(shape=(12, 3, 1))
    events = [
        _request(0.5, "a", (0, 1, 0), (11, 1, 0), t_init=1.0),
        _zone(12.5, "tfr", [6, 0, 0, 8, 2, 1], 12.5, 1000.0),
    ]
    _, rows = _run(the_map, events)
    old = _one(rows, "a", "accepted")["path"]
    new = _one(rows, "a", "replanned")["path"]
    assert old[0][3] == 10.0
    # it was between x=2 (t=12) and x=3 (t=13): that move stands, the rest is new
    kept = [r for r in old if r[3] <= 13.0]
    assert new[: len(kept)] == kept
    assert new != old


def test_an_nfz_that_leaves_no_way_out_makes_the_flight_contingent() -> None:
    the_map = _map(**CORRIDOR)
    events = [
        _request(0.5, "a", (0, 0, 0), (11, 0, 0), t_init=1.0, endurance=60.0),
        _zone(12.0, "wall", [6, 0, 0, 7, 1, 1], 12.0, 5000.0),
    ]
    controller, rows = _run(the_map, events)
    mark = _one(rows, "a", "contingent")
    assert mark["reason"].startswith('rule 4: no-fly zone "wall"')
    scenario, solution = controller.airspace()
    assert solution.extensions["x-contingent"] == {"a": mark["reason"]}
    report = validate(scenario, solution)
    assert report.valid and any("contingent 'a'" in w for w in report.warnings)


@pytest.mark.parametrize("initial", ["sequential", "by-hub"])
def test_a_delivery_an_approved_handover_blocks_is_rejected_before_any_search(
    initial: str,
) -> None:
    # a hands over at (6, 1, 0) for 300 s; b's delivery is 1 m from it, inside their
    # separation (1.2 m), and b's deadline falls inside a's handover; c, filed with b from
    # another hub, is not blocked
    the_map = _map(shape=(12, 3, 1))
    config = ControllerConfig(initial=initial)
    events = [
        _request(0.5, "a", (0, 0, 0), (6, 1, 0), radius=0.6, wait=300.0),
        _request(12.0, "b", (11, 2, 0), (6, 2, 0), radius=0.6, t_init=13.0, deadline=60.0),
        _request(12.0, "c", (11, 0, 0), (9, 0, 0), radius=0.2, t_init=13.0),
    ]
    controller, rows = _run(the_map, events, config)
    refusal = _one(rows, "b", "rejected")
    assert refusal["reason"].startswith("its delivery is not clear of the approved flights")
    _one(rows, "c", "accepted")
    without_b, _ = _run(the_map, [e for e in events if e["uav"]["id"] != "b"], config)
    assert controller.counts["expanded"] == without_b.counts["expanded"]  # b cost no search


def test_a_flight_two_zones_cut_is_contingent_for_both() -> None:
    the_map = _map(**CORRIDOR)
    events = [
        _request(0.5, "a", (0, 0, 0), (11, 0, 0), t_init=1.0, endurance=60.0),
        _zone(12.0, "wall", [6, 0, 0, 7, 1, 1], 12.0, 5000.0),
        _zone(12.5, "wall2", [7, 0, 0, 8, 1, 1], 12.5, 5000.0),
    ]
    controller, rows = _run(the_map, events)
    marks = [r for r in rows if r["event"] == "contingent"]
    assert [m["t"] for m in marks] == [12.0, 12.5]
    reason = controller.airspace()[1].extensions["x-contingent"]["a"]
    assert '"wall"' in reason and '"wall2"' in reason


def test_windows_of_any_length_end_at_or_after_their_requests() -> None:
    config = ControllerConfig(batch_window=0.1)
    for t in (120.70000000000002, 0.30000000000000004, 7.0, 0.0):
        assert config.window_end(t) >= t
    the_map = _map(**CORRIDOR)
    events = [
        _request(120.70000000000002, "a", (0, 0, 0), (11, 0, 0), t_init=130.0),
        _request(120.70000000000002, "b", (11, 0, 0), (0, 0, 0), t_init=300.0),
    ]
    controller, rows = _run(the_map, events, config)
    assert controller.batches == 1 and all(r["t"] >= 120.70000000000002 for r in rows)


def test_a_cancel_frees_the_slot_the_next_request_takes() -> None:
    the_map = _map(**CORRIDOR)
    first = _request(0.5, "a", (0, 0, 0), (11, 0, 0), t_init=30.0)
    second = _request(16.0, "b", (11, 0, 0), (0, 0, 0), t_init=17.0)
    _, kept = _run(the_map, [first, second])
    assert _one(kept, "b", "accepted")["path"][0][3] > 20.0  # behind a
    _, freed = _run(the_map, [first, {"t": 15.0, "type": "cancel", "id": "a"}, second])
    assert _one(freed, "a", "cancelled")["t"] == 15.0
    assert _one(freed, "b", "accepted")["path"][0][3] == 20.0  # at its decision


def test_a_cancel_after_take_off_is_refused() -> None:
    the_map = _map(**CORRIDOR)
    events = [_request(0.5, "a", (0, 0, 0), (11, 0, 0)), {"t": 12.0, "type": "cancel", "id": "a"}]
    _, rows = _run(the_map, events)
    refusal = _one(rows, "a", "cancel-refused")
    assert "airborne" in refusal["reason"]
    assert _one(rows, "a", "accepted")


def test_a_request_cancelled_before_its_batch_gets_one_answer() -> None:
    the_map = _map(**CORRIDOR)
    events = [_request(1.0, "a", (0, 0, 0), (11, 0, 0)), {"t": 4.0, "type": "cancel", "id": "a"}]
    _, rows = _run(the_map, events)
    assert [r["event"] for r in rows] == ["cancelled"]


def test_window_zero_decides_each_request_when_it_arrives() -> None:
    the_map = _map(**CORRIDOR)
    events = [_request(0.5, "a", (0, 0, 0), (11, 0, 0)), _request(0.7, "b", (11, 0, 0), (0, 0, 0))]
    _, rows = _run(the_map, events, ControllerConfig(batch_window=0.0))
    assert [(r["id"], r["t"]) for r in rows] == [("a", 0.5), ("b", 0.7)]


@pytest.mark.parametrize(
    ("event", "message"),
    [
        (
            {"t": 5.0, "type": "request", "uav": b.uav("x", (0, 0, 0), (11, 0, 0), t_init=4.0)},
            "line 3: uav.t_init: must be >= t",
        ),
        ({"t": 0.5, "type": "cancel", "id": "a"}, "line 3: t: must be >= the previous"),
        ({"t": 2.0, "type": "cancel", "id": "nobody"}, "line 3: id: unknown request 'nobody'"),
        (
            {"t": 2.0, "type": "request", "uav": b.uav("a", (0, 0, 0), (11, 0, 0))},
            "line 3: uav.id: duplicate id 'a'",
        ),
        ({"t": 2.0, "type": "land", "id": "a"}, "line 3: type: must be one of"),
        (
            {
                "t": 9.0,
                "type": "constraint",
                "nfz": {"id": "z", "boxes": [[1, 0, 0, 2, 1, 1]], "t_start": 8.0, "t_end": 9.0},
            },
            "line 3: nfz.t_start: must be >= t",
        ),
        (
            {"t": 2.0, "type": "request", "uav": b.uav("y", (0, 0, 0), (11, 0, 0), speed=-1)},
            "line 3: uav.speed: must be > 0",
        ),
    ],
)
def test_events_that_break_the_rules_are_refused_with_line_and_path(
    event: dict[str, Any], message: str
) -> None:
    controller = Controller(_map(**CORRIDOR))
    controller.submit(
        {"t": 1.0, "type": "request", "uav": b.uav("a", (0, 0, 0), (11, 0, 0), t_init=3.0)}, 2
    )
    with pytest.raises(EventsError, match="^" + message.replace("(", r"\(").replace("[", r"\[")):
        controller.submit(event, 3)


def test_a_map_with_uavs_is_refused() -> None:
    with pytest.raises(EventsError, match="uavs must be empty"):
        Controller(parse_scenario(b.scenario()))


def test_an_approved_path_keeps_its_rows_exactly_in_the_airspace() -> None:
    the_map = _map(shape=(12, 3, 1))
    controller, rows = _run(the_map, [_request(0.5, "a", (0, 1, 0), (11, 1, 0))])
    _, solution = controller.airspace()
    (path,) = solution.paths
    assert np.array_equal(np.column_stack([path.cells, path.times]), np.asarray(rows[0]["path"]))
    assert solution.status == "solved"


def test_the_slot_table_grows_and_reuses_its_slots() -> None:
    from dtapp.controller.traffic import LiveTraffic
    from dtapp.model import UavPath

    the_map = _map(shape=(12, 3, 1))
    one = parse_scenario(
        b.scenario([b.uav("x", (0, 1, 0), (11, 1, 0), radius=0.7)], shape=(12, 3, 1))
    )
    live = LiveTraffic(0.0, 1.0, capacity=2)
    path = UavPath("x", np.array([[0, 1, 0], [1, 1, 0]]), np.array([1.0, 2.0]))
    slots = [live.take(one.fleet) for _ in range(5)]
    for slot in slots:
        live.put(slot, path)
    assert slots == [0, 1, 2, 3, 4] and live.capacity == 8
    assert live.index.rows() == set(slots) == live.index.hard_rows()
    assert live.index.radius is live.radius and len(live.index.mark) == 8  # one column
    assert list(live.radius[:5]) == [0.7] * 5 and live.fleet().ids[:5] == ("x",) * 5
    live.free(1)
    live.free(3)
    assert live.index.rows() == {0, 2, 4} and 1 not in live.paths
    assert live.take(one.fleet) == 1  # the lowest free slot first
    everywhere = np.array([[-1e3, -1e3, -1e3, 1e3, 1e3, 1e3, 0.0, 10.0]])
    assert len(live.index.hard_near(everywhere, after=1.5)) == 3
    assert len(live.index.hard_near(everywhere, after=2.0)) == 0
    assert the_map.grid.shape == (12, 3, 1)


def test_the_spooled_archive_gives_back_what_it_kept() -> None:
    from dtapp.controller import Record, SpoolArchive
    from dtapp.model import UavPath

    scenario = parse_scenario(b.scenario([b.uav("x", deadline=50.0)], shape=(12, 3, 1)))
    path = UavPath("x", np.array([[1, 1, 0], [2, 1, 0]]), np.array([1.0, 2.0 + 1e-13]))
    archive = SpoolArchive(scenario.grid)
    archive.keep(Record(scenario.fleet, path, contingent='rule 4: no-fly zone "z" ...'))
    archive.keep(Record(scenario.fleet, None, reason="no path"))
    first, second = list(archive.records())
    assert np.array_equal(first.path.times, path.times) and first.contingent is not None
    assert second.path is None and second.reason == "no path"
    assert float(first.uav.deadline[0]) == 50.0
    archive.close()


def test_a_day_with_more_hubs_than_the_batch_planner_takes_still_gets_their_fields() -> None:
    # nine depots: the batch planner's limit is seven, the controller's fifteen
    hubs = [(x, y, 0) for x in (0, 5, 10) for y in (0, 5, 10)]
    events = [
        _request(0.0, f"u{k}", hub, (11 - hub[0], 11 - hub[1], 1), speed=2.0, deadline=80.0)
        for k, hub in enumerate(hubs)
    ]
    controller, rows = _run(_map(shape=(12, 12, 2)), events)
    assert sorted(r["event"] for r in rows) == ["accepted"] * len(hubs)
    table = controller.ctx.options(np.array(hubs)).landmarks
    assert table is not None and sorted(map(tuple, table.cells.tolist())) == sorted(hubs)


def test_the_approved_segments_a_batch_index_leaves_out_meet_none_of_its_paths() -> None:
    from dtapp.controller.traffic import LiveTraffic
    from dtapp.kernels.conflicts import Segments, find_conflicts
    from dtapp.model import UavPath
    from dtapp.segments import fleet_segments, segment_boxes

    rng = np.random.default_rng(5)
    one = parse_scenario(b.scenario([b.uav("x", (0, 0, 0), (1, 0, 0))], shape=(2, 1, 1)))
    live = LiveTraffic(0.5, 1.0, capacity=64)

    def walk(size: int, t_lo: float, t_hi: float) -> UavPath:
        cells = np.cumsum(np.vstack([rng.integers(0, size, 3), rng.integers(-1, 2, (8, 3))]), 0)
        times = rng.uniform(t_lo, t_hi) + np.cumsum(rng.uniform(0.5, 3.0, 9))
        return UavPath("x", cells, times)

    # approved flights all over a 16 m cube for a minute, new ones in a 10 m corner; and one
    # new UAV hovering alone with an approved one 3 m off (separation 3.5 m): outside the
    # hover's box, within its reach
    approved = [walk(16, 0, 60) for _ in range(50)]
    approved.append(UavPath("x", np.array([[30, 33, 30]] * 2), np.array([25.0, 30.0])))
    new = [walk(10, 20, 40) for _ in range(10)]
    new.append(UavPath("x", np.array([[30, 30, 30]] * 2), np.array([20.0, 40.0])))
    for path in approved:
        slot = live.take(one.fleet)
        live.radius[slot] = rng.uniform(0.3, 1.5)
        live.put(slot, path)
    rows = list(range(64 - len(new), 64))
    radius = live.radius.copy()
    radius[rows] = rng.uniform(0.3, 1.5, len(rows))
    radius[[50, 63]] = 1.5
    planned = fleet_segments(new, rows, 1.0)

    def planned_pairs(fixed: Segments) -> set[tuple[int, int, float]]:
        both = Segments(
            *(
                np.concatenate([getattr(fixed, f), getattr(planned, f)])
                for f in ("uav", "t0", "t1", "p0", "p1")
            )
        )
        pairs = find_conflicts(both, radius, 0.5)
        return {
            (int(a), int(c), float(t))
            for a, c, t in zip(pairs.a, pairs.b, pairs.time, strict=True)
            if c in rows
        }

    whole = live.index.segments()
    kept = live.index.hard_near(segment_boxes(planned, 2 * 1.5 + 0.5 + 1e-6), after=0.0)
    assert 0 < len(kept) < len(whole) // 2
    pairs = planned_pairs(whole)
    assert (50, 63) in {(a, c) for a, c, _ in pairs}
    assert sum(a < 50 for a, _, _ in pairs) >= 3  # planned paths meet approved ones here
    assert planned_pairs(kept) == pairs


@pytest.mark.parametrize(
    ("cap", "window"), [(100_000, 20_000), (30_000, 10_000), (5_000, 1_666), (2, 1)]
)
def test_window_tries_take_at_most_a_third_of_the_full_searchs_cap(cap: int, window: int) -> None:
    controller = Controller(_map(), ControllerConfig(max_expansions=cap))
    options = controller.ctx.options(np.empty((0, 3), np.int64))
    assert options.max_expansions == cap and options.window_expansions == window
