"""Built-in multi-agent solvers: DTAPP-IICR (the paper's Alg. 3) and the PP baseline."""

from __future__ import annotations

from dtapp.hookspecs import hookimpl
from dtapp.registry import Registry


def _iicr() -> object:
    from dtapp.solve.iicr import solve_iicr

    return solve_iicr


def _pp() -> object:
    from dtapp.solve.pp import solve_pp

    return solve_pp


@hookimpl
def dtapp_register_solvers(registry: Registry) -> None:
    registry.add(
        "dtapp-iicr", _iicr, "prioritised SFIPP-ST plan + LNS repair on the collision graph"
    )
    registry.add("pp", _pp, "prioritised planning, other UAVs as hard obstacles (paper baseline)")
