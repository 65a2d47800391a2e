"""The controller on seeded random days (``dtapp generate day`` on a small map): the rules
C1-C4 (:mod:`tests.controller_rules`), prefix replays, determinism, and a state that follows
the traffic in the air, not the day's length."""

from __future__ import annotations

import json
import tracemalloc
from typing import Any

import pytest

from dtapp import parse_scenario
from dtapp.controller import Controller, without_timing
from dtapp.formats.events import events_text
from plugins.generator_day import DayConfig, DayGenerator
from tests import builders as b
from tests.controller_rules import check_rules

BLOCKS = [[6, 6, 0, 10, 12, 3], [16, 4, 0, 20, 8, 5], [14, 16, 0, 22, 20, 2], [4, 18, 0, 8, 22, 4]]


def _small_map() -> Any:
    return parse_scenario(
        b.scenario([], shape=(28, 28, 7), safety_buffer=0.3, obstacles={"boxes": BLOCKS})
    )


def _day(seed: int, requests: int = 36, hours: float = 0.15, constraints: int = 2) -> list[str]:
    config = DayConfig(
        requests=requests,
        hours=hours,
        constraints=constraints,
        cancel_share=0.1,
        lead=(5.0, 120.0),
        seed=seed,
    )
    the_map, events = DayGenerator().generate_day(config, _small_map())
    lines = events_text(the_map.name, events).splitlines()
    if constraints:
        # a block over the middle of the map, announced half a minute ahead: the flights it
        # cuts are replanned round it (or wait), airborne or not
        t = 0.4 * hours * 3600
        block = {
            "id": "block",
            "boxes": [[10, 8, 0, 18, 20, 7]],
            "t_start": t + 30,
            "t_end": t + 330,
        }
        event = json.dumps({"t": t, "type": "constraint", "nfz": block})
        at = next(k for k, line in enumerate(lines[1:], 1) if json.loads(line)["t"] > t)
        lines.insert(at, event)
    return lines


def _replay(lines: list[str]) -> tuple[Controller, list[str]]:
    controller = Controller(_small_map())
    out = []
    for k, line in enumerate(lines[1:]):
        out += [d.line() for d in controller.submit(line, k + 2)]
    out += [d.line() for d in controller.finish()]
    return controller, out


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_days_keep_every_rule(seed: int) -> None:
    lines = _day(seed, requests=60)
    controller, decisions = _replay(lines)
    assert check_rules(lines, decisions, controller.airspace()) == []
    counts = controller.counts
    assert counts["accepted"] >= 0.8 * (counts["accepted"] + counts["rejected"])
    assert counts["constraints"] == 3
    assert counts["replanned"] + counts["contingent"] >= 1


def test_the_same_day_gives_the_same_decisions() -> None:
    lines = _day(4)
    _, first = _replay(lines)
    _, second = _replay(lines)
    assert [without_timing(d) for d in first] == [without_timing(d) for d in second]


def test_a_prefix_of_a_day_gives_the_same_decisions_until_its_cut() -> None:
    lines = _day(5)
    _, whole = _replay(lines)
    for cut in (len(lines) // 3, 2 * len(lines) // 3):
        missing = json.loads(lines[cut])["t"]
        _, part = _replay(lines[:cut])
        before = [without_timing(d) for d in whole if json.loads(d)["t"] < missing]
        got = [without_timing(d) for d in part if json.loads(d)["t"] < missing]
        assert got == before


def test_state_and_batch_work_follow_the_air_not_the_day() -> None:
    # the same request rate over a quarter of an hour and over an hour: the live flights, the
    # slot table, the segments in the traffic index, the Python heap and the median work per
    # batch (leg-search expansions: what its time is made of, without a clock) stay the same
    figures = []
    for hours in (0.25, 1.0):
        lines = _day(6, requests=int(160 * hours), hours=hours, constraints=0)
        controller = Controller(_small_map())
        tracemalloc.start()
        live, segments, work = 0, 0, []
        for k, line in enumerate(lines[1:]):
            before, expanded = controller.batches, controller.counts["expanded"]
            controller.submit(line, k + 2)
            if controller.batches > before:
                work.append(controller.counts["expanded"] - expanded)
            index = controller.traffic.index
            live = max(live, len(controller.live))
            segments = max(segments, index.n_seg - index.n_dead)
        heap = tracemalloc.get_traced_memory()[0]
        tracemalloc.stop()
        work.sort()
        figures.append((live, controller.traffic.capacity, segments, heap, work[len(work) // 2]))
    (live_1, cap_1, seg_1, heap_1, work_1), (live_4, cap_4, seg_4, heap_4, work_4) = figures
    assert live_4 <= 1.5 * live_1 + 2
    assert cap_4 == cap_1
    assert seg_4 <= 1.5 * seg_1 + 50
    assert heap_4 <= 1.5 * heap_1 + 2_000_000
    assert work_4 <= 2.0 * work_1 + 100
