"""What the two scenario generators share besides the map and fleet helpers of
:mod:`dtapp.plugins.generator_common`: the checks of their configs, their random streams
(map, fleet, NFZs: ``default_rng(seed).spawn(3)``), the handover wait and safety buffer of
the paper's Section 5, and the assembly of a drawn fleet with its NFZs into a scenario."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from dtapp.model import MISSIONS, Scenario

from . import generator_common as gc


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_int(name: str, value: Any, *, ge: int) -> None:
    """``value`` is an integer (not a bool) ``>= ge``; the error names the CLI flag."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{_flag(name)}: must be an integer, got {value!r}")
    if value < ge:
        raise ValueError(f"{_flag(name)}: must be >= {ge}, got {value}")


def check_number(
    name: str, value: Any, *, ge: float, lt: float | None = None, le: float | None = None
) -> None:
    """``value`` is a finite number ``>= ge`` (and ``< lt``, ``<= le``); errors name the flag."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{_flag(name)}: must be a number, got {value!r}")
    if lt is not None and not ge <= value < lt:
        raise ValueError(f"{_flag(name)}: must be in [{ge:g}, {lt:g}), got {value!r}")
    if le is not None and not ge <= value <= le:
        raise ValueError(f"{_flag(name)}: must be in [{ge:g}, {le:g}], got {value!r}")
    if not (math.isfinite(value) and value >= ge):
        raise ValueError(f"{_flag(name)}: must be >= {ge:g}, got {value!r}")


def check_mission(value: Any) -> None:
    if value not in MISSIONS:
        raise ValueError(f"--mission: must be one of {list(MISSIONS)}, got {value!r}")


WAIT_S = 10.0
SAFETY_BUFFER_M = 0.5


def field_help(text: str, tag: str = "") -> dict[str, str]:
    """Field metadata: CLI help, and the tag naming a non-default value in the scenario name."""
    return {"help": text, "tag": tag} if tag else {"help": text}


def random_streams(config: Any, config_type: type[Any], needs: str) -> list[np.random.Generator]:
    """The random streams of a generator's ``config``: map, fleet, NFZs (module docstring)."""
    if not isinstance(config, config_type):
        raise TypeError(f"{needs}, got {type(config).__name__}")
    streams: list[np.random.Generator] = np.random.default_rng(config.seed).spawn(3)
    return streams


def check_common(config: Any) -> None:
    check_int("agents", config.agents, ge=0)
    check_int("nfz", config.nfz, ge=0)
    check_mission(config.mission)
    check_number("deadline_slack", config.deadline_slack, ge=1.0)
    check_int("seed", config.seed, ge=0)


def assemble_scenario(
    kind: str,
    config: Any,
    drawn: gc.FleetDraw,
    nfz_rng: np.random.Generator,
    intervals: gc.FloatArray,
    nfz_box: Callable[..., list[int]],
    endpoints: gc.IntArray,
    on: gc.NewMap | Scenario,
) -> Scenario:
    """The scenario of a drawn fleet on its map: NFZ boxes drawn by ``nfz_box`` (scaled to
    the grid) clear of the ``endpoints``, active on ``intervals``."""
    shape = on.grid.shape
    boxes = gc.place_boxes(nfz_rng, config.nfz, lambda rng: nfz_box(rng, shape), endpoints)
    return gc.assemble(
        kind, config, drawn, boxes, intervals, on=on, wait=WAIT_S, safety_buffer=SAFETY_BUFFER_M
    )


def map_sites(base: Scenario) -> gc.IntArray:
    """The sites of a given map (see :mod:`dtapp.plugins.generator_common`)."""
    mask = base.obstacle_mask
    return gc.standing_sites(mask, gc.free_region(mask, base.grid.corner_cutting))
