"""MovingAI 3D voxel benchmark maps (``.3dmap``) to a scenario (``dtapp import movingai3d``).

The format: a header line ``voxel X Y Z`` (the grid's size), then one blocked voxel
``x y z`` per line. The benchmark's coordinates are taken as they are (``x``, ``y``, ``z`` of
the file are the grid's), and its movement rule, 26 neighbours without cutting the corner
of a blocked voxel, is ``grid.corner_cutting: false``. ``--voxel-size`` defaults to 1 m;
the map has no geographic position, so ``grid.geo`` is left out.

Speed: the largest maps list about 70 million voxels, so the text is checked and parsed as
one byte buffer with numpy (no Python object per number) and the voxels are written as
merged boxes (:func:`dtapp.imports.voxels.mask_to_boxes`).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from dtapp.errors import DtappError
from dtapp.imports import voxels as vx
from dtapp.model import Fleet, Grid, Scenario, VoxelSet

DEFAULT_VOXEL_SIZE_M = 1.0
_ALLOWED = np.zeros(256, dtype=np.bool_)
_ALLOWED[list(b"0123456789 \t\r\n")] = True
_SPACE = np.zeros(256, dtype=np.bool_)
_SPACE[list(b" \t\r\n")] = True


def read_voxels(path: str | os.PathLike[str]) -> tuple[tuple[int, int, int], vx.IntArray]:
    """The grid size and the ``(n, 3)`` blocked voxels listed in the file."""
    where = os.fspath(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as err:
        raise DtappError(f"{where}: cannot read: {err.strerror or err}") from None
    head, _, body = raw.partition(b"\n")
    fields = head.split()
    if len(fields) != 4 or fields[0] != b"voxel" or not all(f.isdigit() for f in fields[1:]):
        raise DtappError(f"{where}: line 1: must be 'voxel X Y Z', got {head[:60]!r}")
    shape = (int(fields[1]), int(fields[2]), int(fields[3]))
    if min(shape) < 1:
        raise DtappError(f"{where}: line 1: the grid size must be >= 1 along every axis")
    vx.check_grid_size(shape, f"{where}: line 1")
    data = np.frombuffer(body, dtype=np.uint8)
    bad = np.flatnonzero(~_ALLOWED[data])
    if len(bad):
        line = 2 + int(np.count_nonzero(data[: bad[0]] == ord("\n")))
        raise DtappError(f"{where}: line {line}: expected three non-negative integers")
    space = _SPACE[data]
    tokens = int(np.count_nonzero(~space[:-1] & space[1:])) + int(len(data) > 0 and not space[-1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        values = np.fromstring(body, dtype=np.int64, sep=" ") if tokens else np.zeros(0, np.int64)
    if len(values) != tokens or tokens % 3:
        raise DtappError(f"{where}: every line after the first must be three integers 'x y z'")
    cells = values.reshape(-1, 3)
    outside = np.flatnonzero(np.any(cells >= np.asarray(shape), axis=1))
    if len(outside):
        k = int(outside[0])
        raise DtappError(
            f"{where}: voxel {k} {cells[k].tolist()} is outside the grid {list(shape)}"
        )
    return shape, cells


def import_movingai3d(
    path: str | os.PathLike[str],
    *,
    voxel_size: float = DEFAULT_VOXEL_SIZE_M,
    name: str | None = None,
) -> Scenario:
    """The MovingAI 3D map ``path`` as a scenario with no UAVs, no corner cutting."""
    shape, cells = read_voxels(path)
    blocked = np.zeros(shape, dtype=np.bool_)
    blocked[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    return Scenario(
        grid=Grid(shape=shape, voxel_size=voxel_size, corner_cutting=False),
        fleet=Fleet.empty(),
        name=Path(path).stem if name is None else name,
        obstacles=VoxelSet(boxes=vx.mask_to_boxes(blocked)),
    )
