"""What the validator reports: each broken rule as a :class:`Violation`, and the plan's
figures in a :class:`ValidationReport` (FORMATS.md, "What a valid plan is")."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.conflicts import ConflictPairs, Segments

Rule = Literal["motion", "roundtrip", "delivery", "obstacles", "nfz", "separation", "claims"]
RULES: tuple[Rule, ...] = (
    "motion",
    "roundtrip",
    "delivery",
    "obstacles",
    "nfz",
    "separation",
    "claims",
)

ConflictChecker = Callable[[Segments, NDArray[np.float64], float, float], ConflictPairs]


@dataclass(frozen=True)
class Violation:
    """One broken rule: which rule, which UAVs, and where and when it first shows."""

    rule: Rule
    uavs: tuple[str, ...]
    message: str
    time: float | None = None
    voxel: tuple[int, int, int] | None = None
    zone: str | None = field(default=None, compare=False)
    """The no-fly zone an ``nfz`` violation is about."""

    def to_json(self) -> dict[str, Any]:
        return {
            "rule": self.rule,
            "uavs": list(self.uavs),
            "time": self.time,
            "voxel": list(self.voxel) if self.voxel is not None else None,
            "message": self.message,
        }

    def __str__(self) -> str:
        where = [] if self.time is None else [f"t={self.time:.6f}"]
        if self.voxel is not None:
            where.append(f"voxel={list(self.voxel)}")
        return f"{self.rule}: {','.join(self.uavs) or '-'}: {' '.join([*where, self.message])}"


@dataclass(frozen=True)
class ValidationReport:
    """What the validator found, and the plan's figures."""

    violations: tuple[Violation, ...]
    n_uavs: int
    n_paths: int
    flowtime: float
    lower_bound: float
    makespan: float
    takeoff_delay: dict[str, float]
    conflicting_pairs: tuple[tuple[str, str, float], ...]
    warnings: tuple[str, ...] = field(default=())

    @property
    def valid(self) -> bool:
        return not self.violations

    @property
    def flowtime_ratio(self) -> float:
        return self.flowtime / self.lower_bound if self.lower_bound > 0 else float("nan")

    def rules_broken(self) -> set[Rule]:
        return {v.rule for v in self.violations}

    def to_json(self) -> dict[str, Any]:
        ratio = self.flowtime_ratio
        return {
            "valid": self.valid,
            "uavs": self.n_uavs,
            "paths": self.n_paths,
            "flowtime": self.flowtime,
            "lower_bound": self.lower_bound,
            "flowtime_ratio": None if np.isnan(ratio) else ratio,
            "makespan": self.makespan,
            "takeoff_delay": self.takeoff_delay,
            "conflicts": len(self.conflicting_pairs),
            "conflicting_pairs": [
                {"uavs": [a, b], "time": t} for a, b, t in self.conflicting_pairs
            ],
            "violations": [v.to_json() for v in self.violations],
            "warnings": list(self.warnings),
        }


def summary(values: NDArray[np.float64]) -> dict[str, float]:
    if len(values) == 0:
        return {"median": 0.0, "p95": 0.0, "max": 0.0}
    return {
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "max": float(values.max()),
    }


def claim(message: str, *uavs: str) -> Violation:
    return Violation("claims", tuple(uavs), message)
