"""Reading and writing ``dtapp-solution/1`` (FORMATS.md).

A solution is checked for its *form* only (:class:`SolutionError`); whether its plan is
valid is :func:`dtapp.validate`'s job, so that a wrong plan is reported as a violation,
never as an unreadable file. Files are written atomically.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from typing import Any, TextIO

import numpy as np

from dtapp.errors import SolutionError
from dtapp.formats import jsontext
from dtapp.formats.atomic import atomic_path
from dtapp.formats.checks import INT_LIMIT, ROOT, Reader, describe, join
from dtapp.formats.reading import check_format, loads, read_text
from dtapp.model import STATUSES, Solution, UavPath

SOLUTION_FORMAT = "dtapp-solution/1"

_SOLUTION_KEYS = ("scenario", "rejected", "reasons", "stats")


def load_solution(path: str | os.PathLike[str]) -> Solution:
    """Read a solution file and check its form (not its plan)."""
    text = read_text(path, SolutionError)
    try:
        return parse_solution(loads(text, SolutionError))
    except SolutionError as err:
        raise SolutionError(f"{os.fspath(path)}: {err}") from None


def parse_solution(data: Any) -> Solution:
    """Check parsed JSON against the form of ``dtapp-solution/1`` and build the Solution.

    Rows must be ``[x, y, z, t]`` with integer voxel indices and a finite time; what the rows
    mean (adjacency, durations, grid bounds, ids) is left to the validator.
    """
    r = Reader(SolutionError)
    check_format(r, data, SOLUTION_FORMAT)
    top = r.obj(data, ROOT, required=("format", "status", "paths"), optional=_SOLUTION_KEYS)
    status = top["status"]
    if status not in STATUSES:
        raise r.fail("status", f"must be one of {list(STATUSES)}, got {describe(status)}")
    scenario = r.string(top.get("scenario", ""), "scenario")
    paths = tuple(
        _path(r, item, join("paths", k)) for k, item in enumerate(r.lst(top["paths"], "paths"))
    )
    rejected = tuple(
        r.string(v, join("rejected", k))
        for k, v in enumerate(r.lst(top.get("rejected", []), "rejected"))
    )
    reasons_obj = r.mapping(top.get("reasons", {}), "reasons")
    reasons = {k: r.string(v, join("reasons", k)) for k, v in reasons_obj.items()}
    stats = r.mapping(top.get("stats", {}), "stats")
    if "conflicts" in stats:
        r.integer(stats["conflicts"], "stats.conflicts", ge=0)
    if "flowtime" in stats:
        r.number(stats["flowtime"], "stats.flowtime")
    return Solution(
        scenario=scenario,
        status=status,
        paths=paths,
        rejected=rejected,
        reasons=reasons,
        stats=dict(stats),
        extensions=r.extensions(top),
    )


def _path(r: Reader, value: Any, path: str) -> UavPath:
    o = r.obj(value, path, required=("uav", "waypoints"))
    uav = r.string(o["uav"], join(path, "uav"))
    rows = r.lst(o["waypoints"], join(path, "waypoints"))
    cells = np.zeros((len(rows), 3), np.int64)
    times = np.zeros(len(rows), np.float64)
    for k, row in enumerate(rows):
        here = join(join(path, "waypoints"), k)
        if not (isinstance(row, list) and len(row) == 4):
            r.lst(row, here, 4)
        x, y, z, t = row
        for axis, v in enumerate((x, y, z)):
            if isinstance(v, bool) or not isinstance(v, int) or abs(v) >= INT_LIMIT:
                r.integer(v, join(here, axis))
            cells[k, axis] = v
        times[k] = r.number(t, join(here, 3))
    return UavPath(uav=uav, cells=cells, times=times, extensions=r.extensions(o))


def solution_to_json(solution: Solution) -> dict[str, Any]:
    """The solution as ``dtapp-solution/1`` JSON data."""
    out: dict[str, Any] = {
        "format": SOLUTION_FORMAT,
        "scenario": solution.scenario,
        "status": solution.status,
        "paths": [_path_json(p) for p in solution.paths],
    }
    if solution.rejected or solution.status == "partial":
        out["rejected"] = list(solution.rejected)
        out["reasons"] = dict(solution.reasons)
    if solution.stats:
        out["stats"] = _plain(solution.stats)
    out.update(solution.extensions)
    return out


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def _path_json(p: UavPath) -> dict[str, Any]:
    rows = [[*cell, t] for cell, t in zip(p.cells.tolist(), p.times.tolist(), strict=True)]
    return {"uav": p.uav, "waypoints": rows, **p.extensions}


_PATHS_MARK = "\x00paths\x00"


def write_solution_text(solution: Solution, handle: TextIO) -> None:
    """Write ``jsontext.dumps(solution_to_json(solution))`` to ``handle`` one path at a
    time: the same bytes, without the whole day's rows as Python lists and text at once (a
    controller's final airspace holds every flight of the day)."""
    if not solution.paths:
        handle.write(jsontext.dumps(solution_to_json(solution)))
        return
    marked = solution_to_json(dataclasses.replace(solution, paths=()))
    marked["paths"] = [_PATHS_MARK]
    before, after = jsontext.dumps(marked).split(f"[{json.dumps(_PATHS_MARK)}]")
    handle.write(before + "[\n")
    last = len(solution.paths) - 1
    for k, p in enumerate(solution.paths):
        handle.write("    " + jsontext.dumps(_path_json(p), level=2)[:-1])
        handle.write(",\n" if k < last else "\n")
    handle.write("  ]" + after)


def save_solution(solution: Solution, path: str | os.PathLike[str]) -> None:
    """Write the solution atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as handle:
        write_solution_text(solution, handle)
