"""dtapp-solution/1: form errors are SolutionErrors with a JSON path; content is the validator's."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dtapp import SolutionError, load_solution, parse_solution, save_solution
from tests import builders as b

ROWS = b.roundtrip_rows((1, 1, 0), (5, 1, 0), 1.0, 2.0)


def test_round_trip_keeps_full_precision(tmp_path: Path) -> None:
    rows = [[1, 1, 0, 0.1 + 0.2], [2, 2, 1, 1.0 / 3.0 + 1e-13]]
    sol = parse_solution(b.solution([b.path("u0", rows)], stats={"conflicts": 0, "runtime_s": 0.5}))
    out = tmp_path / "plan.json"
    save_solution(sol, out)
    again = load_solution(out)
    assert again.paths[0].times.tolist() == [0.1 + 0.2, 1.0 / 3.0 + 1e-13]
    assert again.paths[0].cells.dtype == np.int64
    assert again.stats == {"conflicts": 0, "runtime_s": 0.5}
    assert "[1, 1, 0, 0.30000000000000004]" in out.read_text()


@pytest.mark.parametrize(
    ("edit", "prefix"),
    [
        (lambda d: d.update(format="dtapp-solution/0"), "format: must be 'dtapp-solution/1'"),
        (lambda d: d.update(status="done"), "status: must be one of"),
        (lambda d: d.pop("paths"), "paths: required key is missing"),
        (lambda d: d.update(paths={}), "paths: must be a list"),
        (lambda d: d["paths"][0].pop("uav"), "paths[0].uav: required key is missing"),
        (lambda d: d["paths"][0].update(colour=1), "paths[0].colour: unknown key"),
        (
            lambda d: d["paths"][0]["waypoints"][2].pop(),
            "paths[0].waypoints[2]: must be a list of 4",
        ),
        (
            lambda d: d["paths"][0]["waypoints"][2].__setitem__(0, 1.5),
            "paths[0].waypoints[2][0]: must be an integer",
        ),
        (
            lambda d: d["paths"][0]["waypoints"][2].__setitem__(3, "late"),
            "paths[0].waypoints[2][3]: must be a number",
        ),
        (lambda d: d.update(stats={"conflicts": -1}), "stats.conflicts: must be >= 0"),
        (lambda d: d.update(stats={"conflicts": 1.5}), "stats.conflicts: must be an integer"),
        (lambda d: d.update(stats=[]), "stats: must be an object"),
        (lambda d: d.update(rejected="u1"), "rejected: must be a list"),
        (lambda d: d.update(reasons={"u1": 3}), "reasons.u1: must be a string"),
        (lambda d: d.update(extra=True), "extra: unknown key"),
    ],
)
def test_form_errors_name_the_json_path(edit: Any, prefix: str) -> None:
    data = b.solution([b.path("u0", b.clone(ROWS))])
    edit(data)
    with pytest.raises(SolutionError) as err:
        parse_solution(data)
    assert str(err.value).startswith(prefix), str(err.value)


def test_content_problems_are_not_form_errors() -> None:
    # unknown UAVs, out-of-grid cells and jumps parse; the validator judges them
    rows = [[100, -3, 0, 5.0], [0, 0, 0, 1.0]]
    sol = parse_solution(b.solution([b.path("ghost", rows), b.path("ghost", [])]))
    assert [p.uav for p in sol.paths] == ["ghost", "ghost"]


def test_out_of_range_coordinates_and_duplicate_stats_keys() -> None:
    data = b.solution([b.path("u0", [[2**63, 0, 0, 1.0]])])
    with pytest.raises(
        SolutionError, match=r"^paths\[0\]\.waypoints\[0\]\[0\]: must be an integer of"
    ):
        parse_solution(data)
    from dtapp.formats.jsontext import loads

    text = '{"format": "dtapp-solution/1", "status": "solved", "paths": [], '
    with pytest.raises(SolutionError, match=r"^stats\.conflicts: key given more than once"):
        parse_solution(loads(text + '"stats": {"conflicts": 3, "conflicts": 0}}'))
    with pytest.raises(SolutionError, match=r"^reasons\.u1: key given more than once"):
        parse_solution(loads(text + '"reasons": {"u1": "a", "u1": "b"}}'))


def test_the_streamed_solution_text_is_the_same_bytes() -> None:
    """``write_solution_text`` (one path at a time) writes what ``jsontext.dumps`` of the
    whole solution's JSON writes, on seeded random solutions of every shape."""
    import io

    import numpy as np

    from dtapp.formats import jsontext, solution_to_json
    from dtapp.formats.solution import write_solution_text
    from dtapp.model import Solution, UavPath

    rng = np.random.default_rng(11)
    for n in (0, 1, 2, 7):
        paths = []
        for k in range(n):
            rows = int(rng.integers(1, 6))
            cells = rng.integers(0, 9, (rows, 3))
            extensions = {"x-note": [k, "a"]} if k % 2 else {}
            paths.append(UavPath(f"u{k}", cells, np.cumsum(rng.random(rows)), extensions))
        for partial in (False, True):
            solution = Solution(
                scenario="s",
                status="partial" if partial else "solved",
                paths=tuple(paths),
                rejected=("r1",) if partial else (),
                reasons={"r1": "no path"} if partial else {},
                stats={"flowtime": float(rng.random()), "count": np.int64(n)},
                extensions={"x-contingent": {"u0": "rule 4"}} if partial and n else {},
            )
            handle = io.StringIO()
            write_solution_text(solution, handle)
            assert handle.getvalue() == jsontext.dumps(solution_to_json(solution))
