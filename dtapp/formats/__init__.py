"""The formats of FORMATS.md: ``dtapp-scenario/1`` and ``dtapp-solution/1``, loaded with
every rule checked (errors name the JSON path), and saved atomically; the JSON text rules
(:mod:`~dtapp.formats.jsontext`) and the tolerances the validator allows
(:mod:`~dtapp.formats.tolerances`)."""

from dtapp.formats.scenario import (
    SCENARIO_FORMAT,
    load_scenario,
    parse_scenario,
    save_scenario,
    scenario_to_json,
)
from dtapp.formats.solution import (
    SOLUTION_FORMAT,
    load_solution,
    parse_solution,
    save_solution,
    solution_to_json,
)

__all__ = [
    "SCENARIO_FORMAT",
    "SOLUTION_FORMAT",
    "load_scenario",
    "load_solution",
    "parse_scenario",
    "parse_solution",
    "save_scenario",
    "save_solution",
    "scenario_to_json",
    "solution_to_json",
]
