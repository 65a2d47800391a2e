"""Built-in single-agent planners: SFIPP-ST (the paper's Sec. 4.2, Algorithm 1).

``sfipp-st`` is the compiled search (one Taichi kernel call per leg); ``sfipp-st-reference``
the pure-Python reference that specifies it, for tests and reading. Both are leg planners
(:data:`dtapp.search.planner.LegPlanner`); :func:`dtapp.solve.roundtrip.plan_roundtrip`
composes them into a UAV's mission.
"""

from __future__ import annotations

from dtapp.hookspecs import hookimpl
from dtapp.registry import Registry
from dtapp.search.planner import LegPlanner


def _kernel() -> LegPlanner:
    from dtapp.search.sfipp import plan_leg_kernel

    return plan_leg_kernel


def _reference() -> LegPlanner:
    from dtapp.search.sfipp_reference import plan_leg_reference

    return plan_leg_reference


@hookimpl
def dtapp_register_planners(registry: Registry) -> None:
    registry.add("sfipp-st", _kernel, "SFIPP-ST compiled: one Taichi kernel call per leg")
    registry.add("sfipp-st-reference", _reference, "SFIPP-ST in pure Python (the specification)")
