"""dtapp: preflight 4D planning for fleets of delivery UAVs (DTAPP-IICR).

The public Python API. Importing dtapp is cheap: Taichi is initialised only when a kernel
first runs (see :mod:`dtapp.kernels.runtime`).
"""

from __future__ import annotations

from dtapp.config import PlanConfig
from dtapp.errors import DtappError, ScenarioError, SolutionError
from dtapp.hookspecs import hookimpl
from dtapp.io import (
    load_scenario,
    load_solution,
    parse_scenario,
    parse_solution,
    save_scenario,
    save_solution,
    scenario_to_json,
    solution_to_json,
)
from dtapp.model import Fleet, Grid, NoFlyZone, Scenario, Solution, UavPath, VoxelSet
from dtapp.solver import plan
from dtapp.validate import ValidationReport, Violation, validate

__version__ = "0.1.0"

__all__ = [
    "DtappError",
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
    "save_scenario",
    "save_solution",
    "scenario_to_json",
    "solution_to_json",
    "validate",
]
