"""The package's layers: every import points down, modules stay small, and a solve walks down.

The layers, bottom to top: the kernels; the shared data (model, errors, config, plugin
registry, tolerances); the formats; the single-agent search and the validator; the
multi-agent solvers; the controller; the viewer, imports and exports; the HTTP service; the
command line.
"""

from __future__ import annotations

import ast
import dataclasses
import sys
from pathlib import Path
from types import FrameType
from typing import Any

import pytest

from dtapp import PlanConfig, parse_scenario, validate
from tests import builders as b

ROOT = Path(__file__).resolve().parent.parent
PACKAGE_DIRS = {"dtapp": ROOT / "dtapp", "dtapp.kernels": ROOT / "kernels"}

LAYERS: tuple[tuple[str, ...], ...] = (
    ("dtapp.kernels",),
    (
        "dtapp.errors",
        "dtapp.model",
        "dtapp.config",
        "dtapp.registry",
        "dtapp.hookspecs",
        "dtapp.plugin_manager",
        "dtapp.generation",
        "dtapp.segments",
        "dtapp.boxes",
        "dtapp.geodesy",
        "dtapp.formats.tolerances",
    ),
    ("dtapp.formats",),
    ("dtapp.search", "dtapp.check"),
    ("dtapp.solve",),
    ("dtapp.controller",),
    ("dtapp.viewer", "dtapp.imports", "dtapp.exports"),
    ("dtapp.service",),
    (
        "dtapp.cli",
        "dtapp",
        "dtapp.viewer.command",
        "dtapp.imports.command",
        "dtapp.exports.command",
        "dtapp.controller.command",
        "dtapp.service.command",
    ),
)
"""Module-name prefixes by layer, bottom first; the longest matching prefix decides (the
``command`` modules of the viewer, imports and exports are the command line's)."""

MAX_LINES = 420
"""Lines a module may have, outside the kernels (about 400)."""


def _modules() -> dict[str, Path]:
    found: dict[str, Path] = {}
    for package, folder in PACKAGE_DIRS.items():
        for path in sorted(folder.rglob("*.py")):
            if package == "dtapp" and path.is_relative_to(PACKAGE_DIRS["dtapp.kernels"]):
                continue
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join([package, *parts])] = path
    return found


MODULES = _modules()


def _layer(module: str) -> int:
    best, rank = "", -1
    for k, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > len(best):
                best, rank = prefix, k
    assert rank >= 0, f"{module} is in no layer"
    return rank


def _imports(path: Path, *, top_level_only: bool) -> set[str]:
    """The dtapp modules ``path`` imports (``TYPE_CHECKING`` blocks left out)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    for node in nodes:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            sub = [f"{node.module}.{a.name}" for a in node.names]
            names = [n for n in sub if n in MODULES] or [node.module]
        out.update(n for n in names if n in MODULES)
    if not top_level_only:
        for node in ast.walk(tree):
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                for inner in ast.walk(node):
                    if isinstance(inner, ast.ImportFrom) and inner.module:
                        out.discard(inner.module)
                        out.difference_update(f"{inner.module}.{a.name}" for a in inner.names)
    return out


def test_every_import_points_down_or_across_its_own_layer() -> None:
    upward = [
        f"{module} (layer {_layer(module)}) imports {target} (layer {_layer(target)})"
        for module, path in MODULES.items()
        for target in _imports(path, top_level_only=False)
        if _layer(target) > _layer(module)
    ]
    assert not upward, "\n".join(upward)


def test_the_module_import_graph_has_no_cycle() -> None:
    graph = {m: _imports(p, top_level_only=True) - {m} for m, p in MODULES.items()}
    # a package imports what its __init__ re-exports: that is not a cycle through it
    for m in graph:
        graph[m] = {t for t in graph[m] if not m.startswith(t + ".")}
    state: dict[str, int] = {}
    cycle: list[str] = []

    def visit(m: str, stack: list[str]) -> bool:
        state[m] = 1
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycle.extend([*stack[stack.index(t) :], t] if t in stack else [m, t])
                return True
            if t not in state and visit(t, [*stack, t]):
                return True
        state[m] = 2
        return False

    for m in sorted(graph):
        if m not in state and visit(m, [m]):
            break
    assert not cycle, " -> ".join(cycle)


def test_modules_outside_the_kernels_stay_small() -> None:
    folders = [ROOT / "dtapp", ROOT / "plugins"]
    long = {
        str(p.relative_to(ROOT)): n
        for folder in folders
        for p in folder.rglob("*.py")
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert not long, long


def _reachable(start: str) -> set[str]:
    graph = {m: _imports(p, top_level_only=False) for m, p in MODULES.items()}
    seen, todo = {start}, [start]
    while todo:
        for t in graph[todo.pop()]:
            if t not in seen:
                seen.add(t)
                todo.append(t)
    return seen


def _module_of(frame: FrameType) -> str | None:
    name = frame.f_globals.get("__name__", "")
    return name if name in MODULES else None


@pytest.mark.parametrize("solver", ["dtapp-iicr", "pp"])
def test_a_solve_only_calls_down_the_import_graph(solver: str) -> None:
    # no call from one dtapp module goes back up into a module that imports it, directly or
    # through others: the walk from the solver only goes down (or across, to a part it was
    # handed, such as a registered solver or a landmark table)
    scenario = parse_scenario(
        b.scenario(
            [
                b.uav("a", hub=(1, 2, 0), delivery=(8, 2, 0)),
                b.uav("c", hub=(8, 2, 0), delivery=(1, 2, 0)),
                b.uav("d", hub=(4, 0, 0), delivery=(4, 6, 0)),
            ],
            shape=(10, 8, 3),
        )
    )
    config = dataclasses.replace(PlanConfig(seed=1), solver=solver, max_iterations=5)
    from dtapp.solve.planning import plan

    plan(scenario, config)  # compiled and warm: the traced run is the planning alone
    below = {m: _reachable(m) for m in MODULES}
    upward: set[tuple[str, str]] = set()

    def profile(frame: FrameType, event: str, arg: Any) -> None:
        if event != "call" or frame.f_back is None:
            return
        callee, caller = _module_of(frame), _module_of(frame.f_back)
        if callee and caller and callee != caller and caller in below[callee]:
            upward.add((caller, callee))

    sys.setprofile(profile)
    try:
        solution = plan(scenario, config)
    finally:
        sys.setprofile(None)
    assert validate(scenario, solution).valid
    assert not upward, sorted(upward)
