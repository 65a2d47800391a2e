"""The initial plan by hub (:mod:`dtapp.controller.initial`) and its helper process
(:mod:`dtapp.controller.helper`): valid airspaces on hand-written and seeded streams, and
the same decisions with a real second process as without one, or with one killed midway."""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np
import pytest

from dtapp import parse_scenario
from dtapp.controller import Controller, ControllerConfig
from dtapp.controller.initial import hub_groups
from dtapp.controller.traffic import LiveTraffic
from dtapp.model import Fleet, UavPath
from tests import builders as b
from tests.controller_rules import check_rules

BY_HUB = ControllerConfig(initial="by-hub")
HUBS = [(0, 0, 0), (11, 0, 0), (0, 11, 0), (11, 11, 0)]


def _fleet(uavs: list[dict[str, Any]]) -> Fleet:
    return parse_scenario(b.scenario(uavs, shape=(12, 12, 3))).fleet


def _request(t: float, uid: str, hub: tuple[int, int, int], there: tuple[int, int, int],
             t_init: float) -> dict[str, Any]:  # fmt: skip
    return {"t": t, "type": "request", "uav": b.uav(uid, hub, there, t_init=t_init, radius=0.4)}


def _stream(seed: int, n: int = 36) -> list[dict[str, Any]]:
    """Requests from four corner hubs to random cells, in batches of a few seconds, with a
    zone announced and a cancel midway."""
    rng = np.random.default_rng(seed)
    events: list[dict[str, Any]] = []
    for k in range(n):
        t = 2.0 * k
        hub = HUBS[int(rng.integers(len(HUBS)))]
        there = (int(rng.integers(2, 10)), int(rng.integers(2, 10)), 0)
        events.append(_request(t, f"r{k:02d}", hub, there, t + float(rng.uniform(5, 15))))
        if k == n // 2:
            nfz = {"id": "z", "boxes": [[4, 4, 0, 7, 7, 3]], "t_start": t + 20, "t_end": t + 60}
            events.append({"t": t, "type": "constraint", "nfz": nfz})
        if k == n // 3:
            events.append({"t": t, "type": "cancel", "id": "r01"})
    return events


def _decide(config: ControllerConfig, events: list[dict[str, Any]], helper: bool = False,
            kill_after: int | None = None) -> tuple[list[dict[str, Any]], Controller]:  # fmt: skip
    the_map = parse_scenario(b.scenario([], shape=(12, 12, 3)))
    controller = Controller(the_map, config, helper=helper)
    try:
        if helper:
            assert controller.helper is not None
            give_up = time.monotonic() + 300
            while not controller.helper.ready() and time.monotonic() < give_up:
                time.sleep(0.2)
            assert controller.helper.ready()
        out = []
        for k, event in enumerate(events):
            if kill_after is not None and k == kill_after and controller.helper is not None:
                controller.helper.kill()
            out += controller.submit(event, k + 2)
        out += controller.finish()
        rows = [d.to_json() for d in out]
        lines = [json.dumps({"format": "dtapp-events/1", "map": "tiny"})]
        lines += [json.dumps(e) for e in events]
        assert check_rules(lines, rows, controller.airspace()) == []
        return [{k: v for k, v in r.items() if k != "latency_s"} for r in rows], controller
    finally:
        controller.close()


def test_groups_follow_the_hubs_in_the_batch_order() -> None:
    fleet = _fleet(
        [b.uav(f"u{k}", hub, (5, 5, 0)) for k, hub in enumerate([*HUBS[1::-1], HUBS[1]])]
    )
    assert hub_groups(fleet, [2, 1, 0]) == [[2, 0], [1]]
    assert hub_groups(fleet, [0, 1, 2]) == [[0, 2], [1]]


def test_head_on_flights_of_two_hubs_are_planned_apart_then_one_again() -> None:
    # a corridor: planned apart, the two meet head-on; the later one is planned again
    the_map = parse_scenario(b.scenario([], shape=(12, 1, 1)))
    events = [
        _request(0.0, "east", (0, 0, 0), (11, 0, 0), 1.0),
        _request(0.0, "west", (11, 0, 0), (0, 0, 0), 1.0),
    ]
    for config in (ControllerConfig(), BY_HUB):
        controller = Controller(the_map, config)
        out = [d for e in events for d in controller.submit(e)] + controller.finish()
        lines = [json.dumps({"format": "dtapp-events/1", "map": "tiny"})]
        lines += [json.dumps(e) for e in events]
        rows = [d.to_json() for d in out]
        assert check_rules(lines, rows, controller.airspace()) == []
        # neither can pass the other: the later waits for the corridor, whichever plan
        assert {r["id"]: r["event"] for r in rows} == {"east": "accepted", "west": "accepted"}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_seeded_streams_planned_by_hub_keep_every_rule(seed: int) -> None:
    by_hub, _ = _decide(BY_HUB, _stream(seed))
    again, _ = _decide(BY_HUB, _stream(seed))
    assert by_hub == again  # deterministic
    assert sum(r["event"] == "accepted" for r in by_hub) >= 20


def test_a_helper_process_gives_the_same_decisions() -> None:
    events = _stream(3)
    alone, _ = _decide(BY_HUB, events)
    shared, controller = _decide(BY_HUB, events, helper=True)
    assert controller.helper is None  # closed
    assert shared == alone


def test_the_helper_plans_some_groups() -> None:
    the_map = parse_scenario(b.scenario([], shape=(12, 12, 3)))
    controller = Controller(the_map, BY_HUB, helper=True)
    try:
        helper = controller.helper
        assert helper is not None
        give_up = time.monotonic() + 300
        while not helper.ready() and time.monotonic() < give_up:
            time.sleep(0.2)
        batch = [_request(0.0, f"h{k}", HUBS[k % 4], (5 + k % 3, 6, 0), 5.0 + k)
                 for k in range(12)]  # fmt: skip
        rows = [d.to_json() for d in controller.submit_batch(batch)]
        assert len(rows) == 12
        assert helper.groups >= 1
    finally:
        controller.close()


def test_a_helper_killed_midway_changes_no_decision() -> None:
    events = _stream(4)
    alone, _ = _decide(BY_HUB, events)
    killed, _ = _decide(BY_HUB, events, helper=True, kill_after=len(events) // 2)
    assert killed == alone


def test_a_table_copied_by_its_journal_is_the_same() -> None:
    live = LiveTraffic(0.2, 1.0, capacity=2)
    live.journal = []
    copy = LiveTraffic(0.2, 1.0, capacity=2)
    uavs = [_fleet([b.uav(f"u{k}", (k, 0, 0), (k, 5, 0))]) for k in range(5)]
    slots = [live.take(u, 3.0 + k) for k, u in enumerate(uavs)]  # grows twice
    path = UavPath("u1", np.array([[1, 0, 0], [1, 1, 0]]), np.array([4.0, 5.0]))
    live.put(slots[1], path)
    live.set_t_init(slots[1], 2.5)
    live.free(slots[0])
    live.clear(slots[1])
    live.put(slots[1], path)
    for change in live.journal:
        copy.apply(change)
    assert copy.ids == live.ids and copy.capacity == live.capacity
    assert np.array_equal(copy.t_init, live.t_init)
    assert set(copy.paths) == set(live.paths) == {slots[1]}
    assert copy.index.hard_rows() == live.index.hard_rows() == {slots[1]}
    with pytest.raises(ValueError, match="unknown change"):
        copy.apply(("move", 1))


def test_the_initial_plan_is_a_setting_a_database_keeps() -> None:
    from dtapp.service.engine import settings_from_json, settings_json

    assert settings_from_json(settings_json(BY_HUB)).initial == "by-hub"
    older = json.loads(settings_json(ControllerConfig()))
    del older["initial"]  # a database made before the setting was
    assert settings_from_json(json.dumps(older)).initial == "sequential"
    with pytest.raises(ValueError, match="--initial-plan: one of sequential, by-hub"):
        ControllerConfig(initial="random")


def test_a_helper_still_starting_is_closed_at_once() -> None:
    the_map = parse_scenario(b.scenario([], shape=(12, 12, 3)))
    controller = Controller(the_map, BY_HUB, helper=True)
    helper = controller.helper
    assert helper is not None
    started = time.monotonic()
    controller.close()  # before its kernels are compiled: nothing to wait for
    assert time.monotonic() - started < 5.0
    assert not helper.alive and controller.helper is None
