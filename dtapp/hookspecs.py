"""Every pluggy hook of dtapp: how parts are registered, and nothing else.

A part (solver, single-agent planner, pruning rule, neighbourhood heuristic, conflict checker,
scenario generator) is registered by name into a :class:`~dtapp.registry.Registry` of its kind;
configuration then picks parts by name. Parts that steer a compiled hot loop hand it data
(tables), never Python callbacks. Built-ins and third-party plugins use the same hooks; the
latter are found through the entry-point group ``dtapp``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from dtapp.registry import Registry

PROJECT = "dtapp"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


# ------------------------------------------------------------------ planning (Alg. 1 and 3)


@hookspec
def dtapp_register_solvers(registry: Registry) -> None:
    """Register multi-agent solvers (the paper's DTAPP-IICR, Alg. 3; the PP baseline).

    :param registry: the solver registry; call ``registry.add(name, factory, description)``.
    """


@hookspec
def dtapp_register_planners(registry: Registry) -> None:
    """Register single-agent 4D planners (the paper's SFIPP-ST, Alg. 1).

    A planner's factory returns a leg planner, :data:`dtapp.search.planner.LegPlanner`:
    ``(space, request, options, soft_obstacles, own_row) -> LegResult``; the roundtrip
    (take-off, outbound, handover, return) is composed from its legs.

    :param registry: the planner registry; call ``registry.add(name, factory, description)``.
    """


@hookspec
def dtapp_register_pruning_rules(registry: Registry) -> None:
    """Register neighbour pruning rules (the paper's directional pruning, Alg. 2).

    A rule is handed to the search kernel as a table (goal-direction sector x neighbour
    offset), not as a callback.

    :param registry: the pruning-rule registry.
    """


@hookspec
def dtapp_register_neighbourhoods(registry: Registry) -> None:
    """Register LNS neighbourhood heuristics (the paper's Section 4.5 collision graph).

    :param registry: the neighbourhood registry.
    """


# ------------------------------------------------------------------ checking (rule 5)


@hookspec
def dtapp_register_conflict_checkers(registry: Registry) -> None:
    """Register fleet conflict checkers (pairwise separation, FORMATS.md rule 5).

    A checker's factory returns a callable ``(segments, radius, safety_buffer, tol) ->
    ConflictPairs`` over :class:`dtapp.kernels.conflicts.Segments`.

    :param registry: the conflict-checker registry.
    """


# ------------------------------------------------------------------ scenarios (Sec. 5)


@hookspec
def dtapp_register_generators(registry: Registry) -> None:
    """Register scenario generators (the paper's Section 5 settings).

    A generator's factory returns a :class:`dtapp.generation.Generator`: a frozen config
    dataclass type (its fields become CLI flags) and ``generate(config) -> Scenario``.

    :param registry: the generator registry.
    """
