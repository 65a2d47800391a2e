"""The geometry of soft obstacles as Taichi functions (the paper's Sec. 4.1 soft constraints).

:mod:`dtapp.kernels.occupancy` is the specification, line for line: the same scalar
operations in the same order, so that the traffic queries of the search
(:mod:`dtapp.kernels.traffic_queries`) answer bit for bit what the NumPy reference answers.
:func:`probe_geometry` runs them on rows of cases, for the tests.
"""

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.runtime import F64_2, compile_kernel, taichi


@dataclass(frozen=True)
class GeometryFuncs:
    roots: Any
    dot: Any
    move_window: Any
    """``move_window(start, vel, d, q0, u, a, b, rho)``: ``(found, lo, hi)``, as
    :func:`dtapp.kernels.occupancy.move_window`."""
    hover_entry: Any
    """``hover_entry(point, t_from, q0, u, a, b, rho)``: as ``occupancy.hover_entry``."""
    ball_exit: Any
    """``ball_exit(point, q0, u, a, b, rho)``: as ``occupancy.ball_exit``."""
    ball_window: Any
    """``ball_window(point, q0, u, a, b, rho)``: ``(t_in, t_out)``, as
    ``occupancy.ball_window``."""


@functools.cache
def geometry_funcs() -> GeometryFuncs:
    ti = taichi()
    inf = math.inf

    def roots(qa: float, qb: float, qc: float) -> Any:
        # (count, r0, r1) of qa x^2 + qb x + qc = 0, as occupancy._quadratic_roots
        n = 0
        r0 = 0.0
        r1 = 0.0
        if qa == 0.0:
            if qb != 0.0:
                n = 1
                r0 = -qc / qb
        else:
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                root = ti.sqrt(disc)
                n = 2
                r0 = (-qb - root) / (2.0 * qa)
                r1 = (-qb + root) / (2.0 * qa)
        return ti.Vector([ti.cast(n, ti.f64), r0, r1])

    roots_f = compile_kernel(roots, "func")

    def dot(a: Any, b: Any) -> Any:
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    dot_f = compile_kernel(dot, "func")

    def move_window(
        start: Any, vel: Any, d: float, q0: Any, u: Any, a: float, b: float, rho: float
    ) -> Any:
        # (found, lo, hi) exactly as occupancy.move_window
        base = ti.Vector(
            [start[0] - q0[0] + u[0] * a, start[1] - q0[1] + u[1] * a, start[2] - q0[2] + u[2] * a]
        )
        bx = ti.Vector([-u[0], -u[1], -u[2]])
        bs = ti.Vector([vel[0] - u[0], vel[1] - u[1], vel[2] - u[2]])
        r2 = rho * rho
        aa = dot_f(base, base)
        ab = dot_f(base, bx)
        as_ = dot_f(base, bs)
        xx = dot_f(bx, bx)
        xs_ = dot_f(bx, bs)
        ss = dot_f(bs, bs)
        lo = inf
        hi = -inf
        found = 0
        for corner in ti.static(range(4)):
            x = a
            s = 0.0
            if ti.static(corner == 1):
                x = b
            if ti.static(corner == 2):
                x = a - d
                s = d
            if ti.static(corner == 3):
                x = b - d
                s = d
            fv = aa + 2.0 * x * ab + 2.0 * s * as_ + x * x * xx + 2.0 * x * s * xs_ + s * s * ss
            if fv <= r2:
                lo = ti.min(lo, x)
                hi = ti.max(hi, x)
                found = 1
        for edge in ti.static(range(2)):
            s = 0.0
            if ti.static(edge == 1):
                s = d
            rr = roots_f(xx, 2.0 * (ab + xs_ * s), aa + 2.0 * as_ * s + ss * s * s - r2)
            for k in ti.static(range(2)):
                if rr[0] > k:
                    x = rr[1 + k]
                    eps = 1e-12 * ti.max(1.0, ti.abs(x) + ti.abs(s))
                    if -eps <= s and s <= d + eps and a - eps <= x + s and x + s <= b + eps:
                        lo = ti.min(lo, x)
                        hi = ti.max(hi, x)
                        found = 1
        dd = ti.Vector([bs[0] - bx[0], bs[1] - bx[1], bs[2] - bx[2]])
        for edge in ti.static(range(2)):
            c = a
            if ti.static(edge == 1):
                c = b
            e0 = ti.Vector([base[0] + c * bx[0], base[1] + c * bx[1], base[2] + c * bx[2]])
            rr = roots_f(dot_f(dd, dd), 2.0 * dot_f(e0, dd), dot_f(e0, e0) - r2)
            for k in ti.static(range(2)):
                if rr[0] > k:
                    s = rr[1 + k]
                    x = c - s
                    eps = 1e-12 * ti.max(1.0, ti.abs(x) + ti.abs(s))
                    if -eps <= s and s <= d + eps and a - eps <= x + s and x + s <= b + eps:
                        lo = ti.min(lo, x)
                        hi = ti.max(hi, x)
                        found = 1
        if ss > 0.0:
            k0 = -as_ / ss
            k1 = -xs_ / ss
            c0 = ti.Vector([base[0] + k0 * bs[0], base[1] + k0 * bs[1], base[2] + k0 * bs[2]])
            c1 = ti.Vector([bx[0] + k1 * bs[0], bx[1] + k1 * bs[1], bx[2] + k1 * bs[2]])
            rr = roots_f(dot_f(c1, c1), 2.0 * dot_f(c0, c1), dot_f(c0, c0) - r2)
            for k in ti.static(range(2)):
                if rr[0] > k:
                    x = rr[1 + k]
                    s = k0 + k1 * x
                    eps = 1e-12 * ti.max(1.0, ti.abs(x) + ti.abs(s))
                    if -eps <= s and s <= d + eps and a - eps <= x + s and x + s <= b + eps:
                        lo = ti.min(lo, x)
                        hi = ti.max(hi, x)
                        found = 1
        ok = 0.0
        if found == 1 and hi > lo:
            ok = 1.0
        return ti.Vector([ok, lo, hi])

    def hover_entry(
        point: Any, t_from: float, q0: Any, u: Any, a: float, b: float, rho: float
    ) -> Any:
        result = inf
        lo = ti.max(t_from, a)
        if lo < b:
            d0 = ti.Vector([
                q0[0] + u[0] * (lo - a) - point[0],
                q0[1] + u[1] * (lo - a) - point[1],
                q0[2] + u[2] * (lo - a) - point[2],
            ])  # fmt: skip
            c = dot_f(d0, d0) - rho * rho
            if c < 0.0:
                result = lo
            else:
                qa = dot_f(u, u)
                if qa != 0.0:
                    rr = roots_f(qa, 2.0 * dot_f(d0, u), c)
                    if rr[0] >= 2 and rr[1] >= 0.0 and rr[2] > rr[1]:
                        entry = lo + rr[1]
                        if entry < b:
                            result = entry
        return result

    def ball_exit(point: Any, q0: Any, u: Any, a: float, b: float, rho: float) -> Any:
        result = -inf
        d0 = ti.Vector([q0[0] - point[0], q0[1] - point[1], q0[2] - point[2]])
        c = dot_f(d0, d0) - rho * rho
        qa = dot_f(u, u)
        if qa == 0.0:
            if c < 0.0:
                result = b
        else:
            rr = roots_f(qa, 2.0 * dot_f(d0, u), c)
            if rr[0] >= 2 and rr[2] > rr[1]:
                lo = a + rr[1]
                hi = a + rr[2]
                if hi > a and lo < b:
                    result = ti.min(hi, b)
        return result

    def ball_window(point: Any, q0: Any, u: Any, a: float, b: float, rho: float) -> Any:
        # (t_in, t_out) exactly as occupancy.ball_window; (inf, -inf) if never inside
        lo = inf
        hi = -inf
        d0 = ti.Vector([q0[0] - point[0], q0[1] - point[1], q0[2] - point[2]])
        c = dot_f(d0, d0) - rho * rho
        qa = dot_f(u, u)
        if qa == 0.0:
            if c < 0.0:
                lo = a
                hi = b
        else:
            rr = roots_f(qa, 2.0 * dot_f(d0, u), c)
            if rr[0] >= 2 and rr[2] > rr[1]:
                lo2 = ti.max(a + rr[1], a)
                hi2 = ti.min(a + rr[2], b)
                if hi2 > lo2:
                    lo = lo2
                    hi = hi2
        return ti.Vector([lo, hi])

    return GeometryFuncs(
        roots=roots_f,
        dot=dot_f,
        move_window=compile_kernel(move_window, "func"),
        hover_entry=compile_kernel(hover_entry, "func"),
        ball_exit=compile_kernel(ball_exit, "func"),
        ball_window=compile_kernel(ball_window, "func"),
    )


@functools.cache
def _probe() -> Any:
    ti = taichi()
    fn = geometry_funcs()

    def geometry_probe(cases: F64_2, out: F64_2, n: int) -> None:
        # case rows = start(3) vel(3) d q0(3) u(3) a b rho point(3) t_from
        for i in range(n):
            start = ti.Vector([cases[i, 0], cases[i, 1], cases[i, 2]])
            vel = ti.Vector([cases[i, 3], cases[i, 4], cases[i, 5]])
            q0 = ti.Vector([cases[i, 7], cases[i, 8], cases[i, 9]])
            u = ti.Vector([cases[i, 10], cases[i, 11], cases[i, 12]])
            point = ti.Vector([cases[i, 16], cases[i, 17], cases[i, 18]])
            w = fn.move_window(
                start, vel, cases[i, 6], q0, u, cases[i, 13], cases[i, 14], cases[i, 15]
            )
            out[i, 0] = w[0]
            out[i, 1] = w[1]
            out[i, 2] = w[2]
            out[i, 3] = fn.hover_entry(
                point, cases[i, 19], q0, u, cases[i, 13], cases[i, 14], cases[i, 15]
            )
            out[i, 4] = fn.ball_exit(point, q0, u, cases[i, 13], cases[i, 14], cases[i, 15])

    return compile_kernel(geometry_probe, "kernel")


def probe_geometry(cases: NDArray[np.float64]) -> NDArray[np.float64]:
    """Run the Taichi geometry on rows of cases (for tests against the NumPy reference)."""
    cases = np.ascontiguousarray(cases, np.float64)
    out = np.zeros((len(cases), 5), np.float64)
    if len(cases):
        _probe()(cases, out, len(cases))
    return out
