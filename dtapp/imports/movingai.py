"""MovingAI 2D grid maps (``.map``) to a voxel map (``dtapp import movingai``).

The format (movingai.com/benchmarks/formats.html): a header ``type octile``, ``height H``,
``width W``, ``map``, then ``H`` rows of ``W`` characters. For a UAV (the benchmark's
terrain rules are for ground agents):

- ``.`` ``G`` (ground), ``S`` (swamp) and ``W`` (water) are free air: a UAV flies over them;
- ``@`` and ``O`` (out of bounds) are buildings, extruded from the ground to ``--height``
  metres, or with ``--seed`` to a height drawn per block (a 4-connected component of
  building cells) uniformly in ``[--min-height, --max-height]``;
- ``T`` (trees) are obstacles ``--tree-height`` metres high, whatever the buildings' height.

Axes: one map cell is one voxel column of ``--voxel-size`` metres. Rows are read as drawn,
north at the top: column ``c`` of row ``r`` is voxel ``x = c``, ``y = H - 1 - r``. Heights
become layers by the rule of :mod:`dtapp.imports.voxels` (layer 0 is centred on the ground).
``--ceiling`` (metres) defaults to the tallest obstacle plus 10 m of free air. The map has
no geographic position, so ``grid.geo`` is left out.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dtapp.errors import DtappError
from dtapp.imports import voxels as vx
from dtapp.model import Fleet, Grid, Scenario, VoxelSet

DEFAULT_VOXEL_SIZE_M = 1.0
DEFAULT_HEIGHT_M = 10.0
DEFAULT_HEIGHT_RANGE_M = (5.0, 30.0)
DEFAULT_TREE_HEIGHT_M = 6.0
DEFAULT_HEADROOM_M = 10.0
FREE = frozenset(".GSW")
BUILDING = frozenset("@O")
TREE = frozenset("T")


def read_map(path: str | os.PathLike[str]) -> np.ndarray:
    """The map's characters as an ``(H, W)`` array of one-character strings, rows as drawn."""
    where = os.fspath(path)
    try:
        lines = Path(path).read_text(encoding="ascii").splitlines()
    except OSError as err:
        raise DtappError(f"{where}: cannot read: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise DtappError(f"{where}: not a MovingAI map (not ASCII text)") from None
    header: dict[str, str] = {}
    for number, line in enumerate(lines[:4], start=1):
        key, _, value = line.strip().partition(" ")
        header[key] = value.strip()
        if key == "map":
            break
        if key not in ("type", "height", "width"):
            raise DtappError(f"{where}: line {number}: unexpected header line {line.strip()!r}")
    if "map" not in header:
        raise DtappError(f"{where}: header: needs 'type', 'height', 'width' and 'map' lines")
    try:
        height, width = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise DtappError(f"{where}: header: 'height' and 'width' must be integers") from None
    if height < 1 or width < 1:
        raise DtappError(f"{where}: header: height and width must be >= 1")
    first = 4
    rows = lines[first : first + height]
    if len(rows) < height:
        raise DtappError(f"{where}: has {len(rows)} map rows, header says height {height}")
    known = FREE | BUILDING | TREE
    for k, row in enumerate(rows):
        row = row.rstrip("\r")
        if len(row) != width:
            raise DtappError(
                f"{where}: line {first + k + 1}: has {len(row)} cells, header says width {width}"
            )
        bad = set(row) - known
        if bad:
            raise DtappError(
                f"{where}: line {first + k + 1}: unknown terrain {sorted(bad)[0]!r} "
                f"(known: {''.join(sorted(known))})"
            )
    return np.array([list(row.rstrip("\r")) for row in rows])


def import_movingai(
    path: str | os.PathLike[str],
    *,
    voxel_size: float = DEFAULT_VOXEL_SIZE_M,
    ceiling: float | None = None,
    height: float = DEFAULT_HEIGHT_M,
    seed: int | None = None,
    height_range: tuple[float, float] = DEFAULT_HEIGHT_RANGE_M,
    tree_height: float = DEFAULT_TREE_HEIGHT_M,
    name: str | None = None,
) -> Scenario:
    """The MovingAI 2D map ``path`` as a scenario with no UAVs (see the module docstring)."""
    from scipy import ndimage

    cells = read_map(path)[::-1].T  # [x, y], y = north
    building = np.isin(cells, list(BUILDING))
    tree = np.isin(cells, list(TREE))
    heights = np.where(tree, tree_height, 0.0)
    if seed is None:
        heights = np.where(building, height, heights)
    else:
        lo, hi = height_range
        if not 0 <= lo <= hi:
            raise DtappError(f"--min-height/--max-height: need 0 <= min <= max, got {lo}, {hi}")
        labels, blocks = ndimage.label(building)
        drawn = np.random.default_rng(seed).uniform(lo, hi, blocks)
        heights = np.where(building, np.concatenate([[0.0], drawn])[labels], heights)
    top = float(heights.max()) + DEFAULT_HEADROOM_M if ceiling is None else ceiling
    shape = (cells.shape[0], cells.shape[1], vx.height_layers(top, voxel_size))
    vx.check_grid_size(shape, f"--ceiling {top:g}")
    layers = np.floor(heights / voxel_size + 1e-9).astype(np.int64) + 1
    layers = np.where(building | tree, np.minimum(layers, shape[2]), 0)
    blocked = np.arange(shape[2])[None, None, :] < layers[:, :, None]
    return Scenario(
        grid=Grid(shape=shape, voxel_size=voxel_size, corner_cutting=True),
        fleet=Fleet.empty(),
        name=Path(path).stem if name is None else name,
        obstacles=VoxelSet(boxes=vx.mask_to_boxes(blocked)),
    )
