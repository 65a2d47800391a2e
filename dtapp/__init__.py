"""dtapp: preflight 4D planning for fleets of delivery UAVs (DTAPP-IICR).

The public Python API. Importing dtapp is cheap: each name below is imported on first use
(PEP 562), and Taichi is initialised only when a kernel first runs (see
:mod:`dtapp.kernels.runtime`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dtapp.check import ValidationReport, Violation, validate
    from dtapp.config import PlanConfig
    from dtapp.controller import Controller, ControllerConfig, Decision
    from dtapp.controller.replay import replay
    from dtapp.errors import DtappError, EventsError, ScenarioError, SolutionError
    from dtapp.formats import (
        load_scenario,
        load_solution,
        parse_scenario,
        parse_solution,
        save_scenario,
        save_solution,
        scenario_to_json,
        solution_to_json,
    )
    from dtapp.hookspecs import hookimpl
    from dtapp.model import Fleet, Grid, NoFlyZone, Scenario, Solution, UavPath, VoxelSet
    from dtapp.solve.planning import plan

__version__ = "0.1.0"

_HOMES: dict[str, str] = {
    "ValidationReport": "dtapp.check",
    "Violation": "dtapp.check",
    "validate": "dtapp.check",
    "PlanConfig": "dtapp.config",
    "Controller": "dtapp.controller",
    "ControllerConfig": "dtapp.controller",
    "Decision": "dtapp.controller",
    "replay": "dtapp.controller.replay",
    "DtappError": "dtapp.errors",
    "EventsError": "dtapp.errors",
    "ScenarioError": "dtapp.errors",
    "SolutionError": "dtapp.errors",
    "load_scenario": "dtapp.formats",
    "load_solution": "dtapp.formats",
    "parse_scenario": "dtapp.formats",
    "parse_solution": "dtapp.formats",
    "save_scenario": "dtapp.formats",
    "save_solution": "dtapp.formats",
    "scenario_to_json": "dtapp.formats",
    "solution_to_json": "dtapp.formats",
    "hookimpl": "dtapp.hookspecs",
    "Fleet": "dtapp.model",
    "Grid": "dtapp.model",
    "NoFlyZone": "dtapp.model",
    "Scenario": "dtapp.model",
    "Solution": "dtapp.model",
    "UavPath": "dtapp.model",
    "VoxelSet": "dtapp.model",
    "plan": "dtapp.solve.planning",
}
"""Each public name -> the module that defines it."""

__all__ = [
    "Controller",
    "ControllerConfig",
    "Decision",
    "DtappError",
    "EventsError",
    "Fleet",
    "Grid",
    "NoFlyZone",
    "PlanConfig",
    "Scenario",
    "ScenarioError",
    "Solution",
    "SolutionError",
    "UavPath",
    "ValidationReport",
    "Violation",
    "VoxelSet",
    "__version__",
    "hookimpl",
    "load_scenario",
    "load_solution",
    "parse_scenario",
    "parse_solution",
    "plan",
    "replay",
    "save_scenario",
    "save_solution",
    "scenario_to_json",
    "solution_to_json",
    "validate",
]


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'dtapp' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOMES))
