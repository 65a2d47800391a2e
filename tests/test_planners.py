"""Both SFIPP-ST planners are registered, selectable by name, and plan the same roundtrips."""

from __future__ import annotations

import numpy as np

from dtapp import parse_scenario
from dtapp.plugin_manager import collect_parts, get_plugin_manager
from dtapp.search.legs import SearchOptions
from dtapp.search.planner import search_space
from dtapp.solve.roundtrip import plan_roundtrip
from tests import builders as b
from tests.search_helpers import validate_alone


def test_planners_are_registered_and_agree() -> None:
    parts = collect_parts(get_plugin_manager(autoload=False))
    planners, pruning = parts["planner"], parts["pruning"]
    assert planners.names() == ["sfipp-st", "sfipp-st-reference"]
    zones = [{"id": "z", "boxes": [[3, 0, 0, 5, 8, 2]], "t_start": 0.0, "t_end": 9.0}]
    s = parse_scenario(
        b.scenario(
            [b.uav(hub=(0, 1, 0), delivery=(8, 6, 1), wait=3.0, deadline=60.0, endurance=90.0)],
            shape=(10, 8, 3),
            no_fly_zones=zones,
        )
    )
    space = search_space(s)
    for rule in pruning.names():
        options = SearchOptions(pruning.create(rule))
        paths = [
            plan_roundtrip(s, space, 0, options, planners.create(n)).path for n in planners.names()
        ]
        assert paths[0] is not None and paths[1] is not None
        assert np.array_equal(paths[0].cells, paths[1].cells)
        assert np.array_equal(paths[0].times, paths[1].times)
        assert validate_alone(s, paths[0]).valid
