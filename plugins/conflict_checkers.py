"""Built-in fleet conflict checkers (FORMATS.md rule 5; the paper's geometric collision graph).

``taichi`` is the compiled space-time-hashed kernel; ``numpy-reference`` the brute-force
NumPy reference it is tested against.
"""

from __future__ import annotations

from dtapp.check import ConflictChecker
from dtapp.hookspecs import hookimpl
from dtapp.kernels import conflicts
from dtapp.registry import Registry


def _taichi() -> ConflictChecker:
    return conflicts.find_conflicts


def _reference() -> ConflictChecker:
    return conflicts.find_conflicts_reference


@hookimpl
def dtapp_register_conflict_checkers(registry: Registry) -> None:
    registry.add(
        "taichi", _taichi, "compiled Taichi kernel: space-time hash broad phase, exact CPA"
    )
    registry.add("numpy-reference", _reference, "pure NumPy brute force over all segment pairs")
