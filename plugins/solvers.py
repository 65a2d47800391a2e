"""Built-in multi-agent solvers: DTAPP-IICR (the paper's Alg. 3) and the baselines of its
Sec. 5: PP, batch CBS and batch ECBS."""

from __future__ import annotations

from dtapp.hookspecs import hookimpl
from dtapp.registry import Registry


def _iicr() -> object:
    from dtapp.solve.iicr import solve_iicr

    return solve_iicr


def _pp() -> object:
    from dtapp.solve.pp import solve_pp

    return solve_pp


def _cbs() -> object:
    from dtapp.solve.cbs import solve_cbs

    return solve_cbs


def _ecbs() -> object:
    from dtapp.solve.cbs import solve_ecbs

    return solve_ecbs


@hookimpl
def dtapp_register_solvers(registry: Registry) -> None:
    registry.add(
        "dtapp-iicr", _iicr, "prioritised SFIPP-ST plan + LNS repair on the collision graph"
    )
    registry.add("pp", _pp, "prioritised planning, other UAVs as hard obstacles (paper baseline)")
    registry.add("cbs", _cbs, "batch CBS (Ho et al.): optimal per batch of requests")
    registry.add(
        "ecbs", _ecbs, "batch ECBS (Ho et al.): within --focal-weight of the optimum per batch"
    )
