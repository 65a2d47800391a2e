"""Taichi functions over the voxel grid that every search kernel shares."""

import functools
from typing import Any

from dtapp.kernels.runtime import U8_1, compile_kernel


@functools.cache
def free_block_func() -> Any:
    """``free_block(free, cx, cy, cz, nx, ny, nz)``: the free voxels of the 3x3x3 block round
    voxel ``(cx, cy, cz)`` of the flat (C order) grid ``free``, as bit ``9(dx+1) + 3(dy+1) +
    dz+1`` (voxels outside the grid are not free); the moves a search may make follow from it
    and the passability masks (``dtapp.kernels.sfipp``)."""

    def free_block(free: U8_1, cx: int, cy: int, cz: int, nx: int, ny: int, nz: int) -> Any:
        block = 0
        for q in range(27):
            x = cx + q // 9 - 1
            y = cy + (q // 3) % 3 - 1
            z = cz + q % 3 - 1
            # nested: Taichi's `and` does not short-circuit (no out-of-bounds read)
            if x >= 0 and x < nx and y >= 0 and y < ny and z >= 0 and z < nz:  # noqa: SIM102
                if free[(x * ny + y) * nz + z] != 0:
                    block |= 1 << q
        return block

    return compile_kernel(free_block, "func")
