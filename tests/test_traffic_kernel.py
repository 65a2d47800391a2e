"""The compiled soft-obstacle store and queries against the NumPy reference, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dtapp.kernels.conflicts import Segments
from dtapp.kernels.occupancy import SoftObstacles, ball_exit, hover_entry, move_window
from dtapp.kernels.traffic import EXITS, TrafficIndex, probe_geometry, probe_queries
from dtapp.search.reference_traffic import ReferenceTraffic


def random_case(rng: np.random.Generator) -> list[float]:
    p = rng.uniform(-3, 3, 3)
    off = rng.integers(-1, 2, 3).astype(float)
    d = float(np.linalg.norm(off) / rng.uniform(0.5, 3)) or 1.0
    q0 = rng.uniform(-3, 3, 3)
    a = float(rng.uniform(-4, 4))
    b = a + float(rng.uniform(0.2, 5))
    u = rng.uniform(-3, 3, 3) / (b - a) if rng.random() < 0.8 else np.zeros(3)
    return [
        *p,
        *(off / d),
        d,
        *q0,
        *u,
        a,
        b,
        float(rng.uniform(0.5, 3)),
        *rng.uniform(-3, 3, 3),
        float(rng.uniform(-5, 5)),
    ]


def test_geometry_is_bit_identical() -> None:
    rng = np.random.default_rng(7)
    cases = np.array([random_case(rng) for _ in range(600)])
    out = probe_geometry(cases)
    for c, o in zip(cases.tolist(), out.tolist(), strict=True):
        p, v, d, q0, u = tuple(c[0:3]), tuple(c[3:6]), c[6], tuple(c[7:10]), tuple(c[10:13])
        a, b, rho, pt, tf = c[13], c[14], c[15], tuple(c[16:19]), c[19]
        w = move_window(p, v, d, q0, u, a, b, rho)  # type: ignore[arg-type]
        assert (o[0] == 1.0) == (w is not None)
        if w is not None:
            assert (o[1], o[2]) == w
        assert o[3] == hover_entry(pt, tf, q0, u, a, b, rho)  # type: ignore[arg-type]
        assert o[4] == ball_exit(pt, q0, u, a, b, rho)  # type: ignore[arg-type]


def random_walk(rng: np.random.Generator, row: int, t0: float, n: int = 0) -> Segments:
    n = n or int(rng.integers(3, 12))
    cells = [rng.integers(0, 8, 3)]
    for _ in range(n):
        step = rng.integers(-1, 2, 3) if rng.random() < 0.8 else np.zeros(3, np.int64)
        cells.append(np.clip(cells[-1] + step, 0, 7))
    pos = np.array(cells, np.float64)
    dur = np.where(
        np.all(pos[1:] == pos[:-1], axis=1),
        rng.uniform(0.5, 3, n),
        np.linalg.norm(pos[1:] - pos[:-1], axis=1) / rng.uniform(0.5, 2),
    )
    t = t0 + np.concatenate([[0.0], np.cumsum(dur)])
    return Segments(uav=np.full(n, row, np.int32), t0=t[:-1], t1=t[1:], p0=pos[:-1], p1=pos[1:])


@pytest.mark.parametrize("seed", range(6))
def test_queries_match_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_uav = 10
    radius = rng.uniform(0.3, 1.2, n_uav)
    buffer = float(rng.uniform(0, 0.5))
    soft = SoftObstacles(radius=radius, safety_buffer=buffer)
    index = TrafficIndex(
        radius, buffer, cell=float(rng.uniform(2, 9)), bucket=float(rng.uniform(0.5, 5)), slots=64
    )
    for row in range(1, n_uav):
        seg = random_walk(rng, row, float(rng.uniform(0, 10)))
        soft.insert(row, seg)
        index.insert(row, seg)
    for row in (3, 5):  # in-place removal, and re-insertion of another path
        soft.remove(row)
        index.remove(row)
    seg = random_walk(rng, 5, 2.0)
    soft.insert(5, seg)
    index.insert(5, seg)
    me_r = 0.6
    ref = ReferenceTraffic(soft, 0, me_r, 1.0)
    cases = []
    for _ in range(200):
        here = rng.integers(0, 8, 3)
        there = np.clip(here + rng.integers(-1, 2, 3), 0, 7)
        if np.array_equal(here, there):
            there = here + np.array([1, 0, 0])
        d = float(np.linalg.norm(there - here)) / 1.3
        g = float(rng.uniform(0, 15))
        x = g + float(rng.uniform(0, 3))
        cases.append(
            [
                *here,
                *there,
                g,
                float(rng.random() < 0.7),
                x,
                d,
                x + 20.0,
                15.0,
                float(rng.uniform(0, 4)),
            ]
        )
    out = probe_queries(index, 0, me_r, np.array(cases))
    for case, o in zip(cases, out.tolist(), strict=True):
        here = tuple(int(v) for v in case[0:3])
        there = tuple(int(v) for v in case[3:6])
        g, hover, x, d, x_max, horizon, wait = (
            case[6],
            bool(case[7]),
            case[8],
            case[9],
            case[10],
            case[11],
            case[12],
        )
        assert o[0] == len(ref.transition(here, there, g, hover, x, d)), (seed, case)  # type: ignore[arg-type]
        assert o[1] == ref.free_departure(here, there, g, hover, x, d, x_max, wait), (seed, case)  # type: ignore[arg-type]
        assert o[2] == ref.free_until(here, g, horizon), (seed, case)  # type: ignore[arg-type]
        assert o[3] == len(ref.goal_wait(here, g, wait)), (seed, case)  # type: ignore[arg-type]
        exits = ref.exits(here, g, g + horizon)[:EXITS]  # type: ignore[arg-type]
        assert o[4] == len(exits) and o[5 : 5 + len(exits)] == exits, (seed, case)
        late = ref.free_departure(here, there, g, hover, x, d, x_max, late=True)  # type: ignore[arg-type]
        assert o[5 + EXITS] == late, (seed, case)


def test_removal_compacts_without_losing_paths() -> None:
    index = TrafficIndex(np.ones(4), 0.5, slots=16)
    rng = np.random.default_rng(1)
    paths = {row: random_walk(rng, row, 0.0, n=6) for row in range(4)}
    for row, seg in paths.items():
        index.insert(row, seg)
    index.remove(0)
    assert index.rows() == {1, 2, 3}
    index.remove(1)
    index.remove(2)  # the dead now outnumber the living: compacted
    assert index.n_dead == 0 and index.rows() == {3}
    assert index.n_seg == len(paths[3])
    kept = index.segments()
    assert np.array_equal(kept.p1, paths[3].p1) and np.array_equal(kept.t0, paths[3].t0)
    assert np.array_equal(kept.uav, np.full(len(paths[3]), 3))
    assert math.isfinite(float(index.seg_f[: index.n_seg, 0].max()))


def test_segments_near_a_point_are_those_whose_box_reaches_it() -> None:
    index = TrafficIndex(np.ones(4), 0.5)

    def line(a: list[float], b: list[float]) -> Segments:
        return Segments(
            np.zeros(1, np.int32), np.array([0.0]), np.array([5.0]), np.array([a]), np.array([b])
        )

    index.insert(0, line([0, 0, 0], [10, 0, 0]))
    index.insert(1, line([0, 20, 0], [10, 20, 0]))
    index.insert(2, line([5, 5, 0], [5, 15, 0]))
    near = index.near(np.array([5.0, 3.0, 0.0]), 3.5)
    assert sorted(near.uav.tolist()) == [0, 2]
    assert len(index.near(np.array([50.0, 50.0, 0.0]), 3.5)) == 0
    index.remove(2)
    index.insert(3, line([4, 4, 0], [6, 4, 0]))
    near = index.near(np.array([5.0, 3.0, 0.0]), 3.5)
    assert sorted(near.uav.tolist()) == [0, 3]
    np.testing.assert_array_equal(index.segments().uav, [0, 1, 3])


def test_near_finds_every_segment_within_reach_as_inserted() -> None:
    rng = np.random.default_rng(11)
    index = TrafficIndex(np.full(40, 0.5), 0.5)
    paths = {}
    for row in range(40):
        n = int(rng.integers(1, 30))
        t = np.cumsum(rng.uniform(0.1, 3.0, n + 1)) + rng.uniform(0, 200)
        p = np.cumsum(rng.uniform(-2, 2, (n + 1, 3)), axis=0) + rng.uniform(0, 60, 3)
        paths[row] = Segments(np.full(n, row, np.int32), t[:-1], t[1:], p[:-1], p[1:])
        index.insert(row, paths[row])
    for row in range(0, 40, 3):
        index.remove(row)  # dead segments are never found
    living = index.segments()
    lo = np.minimum(living.p0, living.p1)[:, :2]
    hi = np.maximum(living.p0, living.p1)[:, :2]
    for _ in range(50):
        point = rng.uniform(0, 60, 3)
        reach = float(rng.uniform(0.5, 8.0))
        gap = np.linalg.norm(np.maximum(np.maximum(lo - point[:2], point[:2] - hi), 0), axis=1)
        near = index.near(point, reach)
        found = {(int(u), float(a)) for u, a in zip(near.uav, near.t0, strict=True)}
        within = {
            (int(u), float(a))
            for u, a, close in zip(living.uav, living.t0, gap <= reach, strict=True)
            if close
        }
        assert within <= found
        assert len(found) == len(near)  # each once
        # from an instant on: every one of them that ends then or later, and none before
        # its time bucket
        after = float(rng.uniform(0, 260))
        later = index.near(point, reach, after)
        kept = {(int(u), float(a)) for u, a in zip(later.uav, later.t0, strict=True)}
        ends = zip(near.uav, near.t0, near.t1, strict=True)
        ending = {(int(u), float(a)) for u, a, b in ends if b >= after}
        assert ending <= kept <= found
        bucket = index.grid.bucket
        assert np.all(np.floor(later.t1 / bucket) >= np.floor(after / bucket))
        # up to an instant (one of them begins then): every one of them that begins then
        # or earlier, none after its time bucket
        if len(later):
            before = float(later.t0[int(rng.integers(len(later)))])
            between = index.near(point, reach, after, before)
            pairs = zip(between.uav, between.t0, strict=True)
            kept_between = {(int(u), float(a)) for u, a in pairs}
            begins = zip(later.uav, later.t0, strict=True)
            beginning = {(int(u), float(a)) for u, a in begins if a <= before}
            assert beginning <= kept_between <= kept
            assert np.all(np.floor(between.t0 / bucket) <= np.floor(before / bucket))
            assert np.all(between.t0 <= before)
        # only the grid's cell granularity adds more: nothing beyond a cell's diagonal
        cell = index.grid.cell
        assert found <= {
            (int(u), float(a))
            for u, a, close in zip(living.uav, living.t0, gap <= reach + 2 * cell, strict=True)
            if close
        }
        # as inserted, bit for bit
        for u, a, b, p0, p1 in zip(near.uav, near.t0, near.t1, near.p0, near.p1, strict=True):
            mine = paths[int(u)]
            i = int(np.flatnonzero(mine.t0 == a)[0])
            assert b == mine.t1[i]
            assert np.array_equal(p0, mine.p0[i]) and np.array_equal(p1, mine.p1[i])


def test_hard_near_finds_every_hard_segment_whose_box_meets_a_box() -> None:
    rng = np.random.default_rng(12)
    index = TrafficIndex(np.full(40, 0.5), 0.5)
    for row in range(40):
        n = int(rng.integers(1, 30))
        t = np.cumsum(rng.uniform(0.1, 3.0, n + 1)) + rng.uniform(0, 200)
        p = np.cumsum(rng.uniform(-2, 2, (n + 1, 3)), axis=0) + rng.uniform(0, 60, 3)
        segments = Segments(np.full(n, row, np.int32), t[:-1], t[1:], p[:-1], p[1:])
        index.insert(row, segments, hard=row % 2 == 0)
    for row in range(0, 40, 5):
        index.remove(row)  # dead segments are never found
    living = index.segments()
    hard = np.isin(living.uav, sorted(index.hard_rows()))
    lo, hi = np.minimum(living.p0, living.p1), np.maximum(living.p0, living.p1)
    for _ in range(30):
        m = int(rng.integers(1, 20))
        corner = rng.uniform(0, 60, (m, 3))
        start = rng.uniform(0, 250, m)
        boxes = np.column_stack(
            [corner, corner + rng.uniform(0, 6, (m, 3)), start, start + rng.uniform(0, 10, m)]
        )
        after = float(rng.uniform(0, 150))
        got = index.hard_near(boxes, after)
        found = list(zip(got.uav.tolist(), got.t0.tolist(), strict=True))
        assert found == sorted(set(found))  # each once, rows ascending, each in time order
        meets = np.zeros(len(living), bool)
        for box in boxes:
            meets |= (
                np.all(hi >= box[0:3], axis=1)
                & np.all(lo <= box[3:6], axis=1)
                & (living.t1 >= box[6])
                & (living.t0 <= box[7])
            )
        wanted = meets & hard & (living.t1 > after)
        want = set(zip(living.uav[wanted].tolist(), living.t0[wanted].tolist(), strict=True))
        assert want <= set(found)
        assert np.all(np.isin(got.uav, sorted(index.hard_rows())) & (got.t1 > after))
        for u, a, p1 in zip(got.uav, got.t0, got.p1, strict=True):  # as inserted
            k = np.flatnonzero((living.uav == u) & (living.t0 == a))[0]
            assert np.array_equal(p1, living.p1[k])
