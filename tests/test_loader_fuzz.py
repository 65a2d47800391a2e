"""Hypothesis fuzzing of the loaders: any JSON gives a model object or a one-line error."""

from __future__ import annotations

import json
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dtapp import ScenarioError, SolutionError, parse_scenario, parse_solution
from dtapp.formats.jsontext import JsonSyntaxError, loads
from tests import builders as b

scalars = (
    st.none()
    | st.booleans()
    | st.integers(-(10**6), 10**6)
    | st.floats(allow_nan=True)
    | st.text(max_size=8)
)
json_values = st.recursive(
    scalars,
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4)
    ),
    max_leaves=20,
)

KEYS = [
    "format",
    "grid",
    "shape",
    "uavs",
    "id",
    "hub",
    "delivery",
    "t_init",
    "speed",
    "radius",
    "wait",
    "deadline",
    "endurance",
    "mission",
    "no_fly_zones",
    "t_start",
    "t_end",
    "voxels",
    "boxes",
    "obstacles",
    "safety_buffer",
    "voxel_size",
    "corner_cutting",
    "geo",
    "x-note",
]


def _mutations(base: dict[str, Any]) -> st.SearchStrategy[Any]:
    """A valid scenario with one value somewhere replaced, removed or added."""

    def apply(data: Any, path: list[int], key: str, value: Any, action: int) -> Any:
        node = data
        for step in path:
            children = list(node.values()) if isinstance(node, dict) else node
            if not isinstance(children, list) or not children:
                break
            nxt = children[step % len(children)]
            if not isinstance(nxt, dict | list):
                break
            node = nxt
        if isinstance(node, dict):
            if action == 0 and node:
                node.pop(sorted(node)[len(key) % len(node)])
            else:
                target = key if action == 1 or not node else sorted(node)[len(key) % len(node)]
                node[target] = value
        elif isinstance(node, list):
            if action == 0 and node:
                node.pop(len(key) % len(node))
            elif node:
                node[len(key) % len(node)] = value
            else:
                node.append(value)
        return data

    return st.builds(
        apply,
        st.just(None).map(lambda _: b.clone(base)),
        st.lists(st.integers(0, 7), max_size=4),
        st.sampled_from(KEYS),
        json_values,
        st.integers(0, 2),
    )


BASE = b.scenario(
    [b.uav(), b.uav("u1", hub=(2, 2, 0), delivery=(7, 7, 3), deadline=50.0, endurance=100.0)],
    obstacles={"voxels": [[4, 4, 0]], "boxes": [[8, 8, 0, 10, 10, 2]]},
    no_fly_zones=[{"id": "z0", "boxes": [[3, 3, 1, 6, 6, 4]], "t_start": 5.0, "t_end": 9.0}],
)


def _one_line(err: Exception) -> None:
    text = str(err)
    assert text and "\n" not in text, text


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(json_values)
def test_any_json_value_gives_scenario_or_scenario_error(value: Any) -> None:
    try:
        parse_scenario(value)
    except ScenarioError as err:
        _one_line(err)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutations(BASE))
def test_mutated_scenarios_give_scenario_or_scenario_error(value: Any) -> None:
    try:
        parse_scenario(loads(json.dumps(value)))
    except ScenarioError as err:
        _one_line(err)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=40))
def test_any_text_parses_or_fails_with_a_position(text: str) -> None:
    try:
        value = loads(text)
    except JsonSyntaxError as err:
        assert str(err).startswith("line ")
        return
    try:
        parse_scenario(value)
    except ScenarioError as err:
        _one_line(err)


SOLUTION = b.solution(
    [b.path("u0", b.roundtrip_rows((1, 1, 0), (5, 1, 0), 1.0, 2.0))], stats={"conflicts": 0}
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutations(SOLUTION) | json_values)
def test_any_json_gives_solution_or_solution_error(value: Any) -> None:
    try:
        parse_solution(loads(json.dumps(value)))
    except SolutionError as err:
        _one_line(err)
