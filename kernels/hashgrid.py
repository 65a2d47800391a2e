"""The space-time hash grid of the separation checks (the paper's Sec. 4.1 and 4.5).

Both indexes of other UAVs' segments, the fleet-wide conflict check
(:mod:`dtapp.kernels.conflicts`) and the soft obstacles of the search
(:mod:`dtapp.kernels.traffic`), list each segment in the (time bucket, cell x, cell y) cells
its box covers, hashed into a power-of-two table. These are the two functions they share.
"""

import functools
from dataclasses import dataclass
from typing import Any

from dtapp.kernels.runtime import compile_kernel, taichi

CELL_LIMIT = float(1 << 30)
"""Cell numbers are clamped to ``[-CELL_LIMIT, CELL_LIMIT]`` (they stay i32)."""


@dataclass(frozen=True)
class HashFuncs:
    slot_of: Any
    """``slot_of(tb, cx, cy, mask)``: the table slot of cell ``(tb, cx, cy)``."""
    cell_of: Any
    """``cell_of(x, origin, scale)``: ``floor((x - origin) / scale)``, clamped, as i32."""


@functools.cache
def hash_funcs() -> HashFuncs:
    ti = taichi()

    def slot_of(tb: int, cx: int, cy: int, mask: int) -> Any:
        h = (
            (ti.cast(tb, ti.u32) * ti.u32(73856093))
            ^ (ti.cast(cx, ti.u32) * ti.u32(19349663))
            ^ (ti.cast(cy, ti.u32) * ti.u32(83492791))
        )
        h ^= h >> 13
        return ti.cast(h & ti.cast(mask, ti.u32), ti.i32)

    def cell_of(x: float, origin: float, scale: float) -> Any:
        c = ti.floor((x - origin) / scale)
        return ti.cast(ti.min(ti.max(c, -CELL_LIMIT), CELL_LIMIT), ti.i32)

    return HashFuncs(compile_kernel(slot_of, "func"), compile_kernel(cell_of, "func"))
