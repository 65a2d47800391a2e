"""The ``dtapp import`` command: a real map into a ``dtapp-scenario/1`` with no UAVs.

``dtapp import cityjson|movingai|movingai3d FILE -o OUT`` writes a new map;
``dtapp import geojson-nfz ZONES --scenario BASE -o OUT`` adds no-fly zones to a scenario.
The scenario is checked by :func:`dtapp.formats.parse_scenario` before it is written (atomically;
``-o -`` writes to stdout). The kinds' defaults are documented in their modules.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from dtapp.cli import argtypes
from dtapp.errors import DtappError


def configure(parser: argparse.ArgumentParser) -> None:
    """Add one sub-command per kind of map."""
    from dtapp.imports import cityjson, movingai, movingai3d

    kinds = parser.add_subparsers(dest="kind", required=True, parser_class=type(parser))

    def kind(name: str, text: str, file_help: str) -> argparse.ArgumentParser:
        sub = kinds.add_parser(name, help=text, description=text)
        sub.add_argument("file", help=file_help)
        sub.add_argument("-o", "--output", required=True, help="scenario to write ('-': stdout)")
        return sub

    def map_flags(sub: argparse.ArgumentParser, voxel: float, ceiling: bool = True) -> None:
        sub.add_argument(
            "--voxel-size",
            type=argtypes.positive,
            default=voxel,
            help=f"metres (default {voxel:g})",
        )
        if ceiling:
            sub.add_argument(
                "--ceiling",
                type=argtypes.non_negative,
                help="grid height, metres above the ground (default: tallest obstacle + 10)",
            )
        sub.add_argument("--name", help="scenario name (default: the file's stem)")

    city = kind("cityjson", "CityJSON 1.x/2.x buildings, by footprint and height", "CityJSON")
    map_flags(city, cityjson.DEFAULT_VOXEL_SIZE_M)

    grid2d = kind(
        "movingai", "a MovingAI 2D .map, blocked cells extruded to buildings", "MovingAI .map"
    )
    map_flags(grid2d, movingai.DEFAULT_VOXEL_SIZE_M)
    heights = grid2d.add_mutually_exclusive_group()
    heights.add_argument(
        "--height",
        type=argtypes.non_negative,
        default=movingai.DEFAULT_HEIGHT_M,
        help=f"every building's height, metres (default {movingai.DEFAULT_HEIGHT_M:g})",
    )
    heights.add_argument(
        "--seed",
        type=argtypes.non_negative_int,
        help="draw one height per block, uniform in [min, max]",
    )
    lo, hi = movingai.DEFAULT_HEIGHT_RANGE_M
    grid2d.add_argument(
        "--min-height", type=argtypes.non_negative, default=lo, help=f"(default {lo:g})"
    )
    grid2d.add_argument(
        "--max-height", type=argtypes.non_negative, default=hi, help=f"(default {hi:g})"
    )
    grid2d.add_argument(
        "--tree-height",
        type=argtypes.non_negative,
        default=movingai.DEFAULT_TREE_HEIGHT_M,
        help=f"height of 'T' cells, metres (default {movingai.DEFAULT_TREE_HEIGHT_M:g})",
    )

    voxel = kind(
        "movingai3d", "a MovingAI 3D voxel map (.3dmap), no corner cutting", "MovingAI .3dmap"
    )
    map_flags(voxel, movingai3d.DEFAULT_VOXEL_SIZE_M, ceiling=False)

    zones = kind(
        "geojson-nfz",
        "add GeoJSON (ED-269 style) no-fly zones to a scenario with grid.geo",
        "GeoJSON FeatureCollection of Polygon/MultiPolygon zones",
    )
    zones.add_argument("--scenario", required=True, help="the scenario to add the zones to")


def run(args: argparse.Namespace) -> int:
    """Run the chosen import; 0 when the scenario was written."""
    from dtapp.formats import jsontext, parse_scenario, scenario_to_json
    from dtapp.formats.atomic import write_text_atomic

    notes: list[str] = []
    scenario = _build(args, notes)
    data = scenario_to_json(scenario)
    try:
        parse_scenario(data)
    except DtappError as err:
        raise DtappError(f"{args.file}: the imported scenario is not valid: {err}") from None
    text = jsontext.dumps(data)
    if args.output == "-":
        sys.stdout.write(text)
    else:
        write_text_atomic(args.output, text)
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    nx, ny, nz = scenario.grid.shape
    where = "stdout" if args.output == "-" else args.output
    print(
        f"wrote {where}: {scenario.name!r}, {nx}x{ny}x{nz} voxels of "
        f"{scenario.grid.voxel_size:g} m, {int(scenario.obstacle_mask.sum())} blocked in "
        f"{len(scenario.obstacles.boxes)} boxes, {len(scenario.no_fly_zones)} no-fly zones",
        file=sys.stderr,
    )
    return 0


def _build(args: argparse.Namespace, notes: list[str]) -> Any:
    if args.kind == "cityjson":
        from dtapp.imports.cityjson import import_cityjson

        return import_cityjson(
            args.file, voxel_size=args.voxel_size, ceiling=args.ceiling, name=args.name
        )
    if args.kind == "movingai":
        from dtapp.imports.movingai import import_movingai

        return import_movingai(
            args.file,
            voxel_size=args.voxel_size,
            ceiling=args.ceiling,
            height=args.height,
            seed=args.seed,
            height_range=(args.min_height, args.max_height),
            tree_height=args.tree_height,
            name=args.name,
        )
    if args.kind == "movingai3d":
        from dtapp.imports.movingai3d import import_movingai3d

        return import_movingai3d(args.file, voxel_size=args.voxel_size, name=args.name)
    from dtapp.formats import load_scenario
    from dtapp.imports.geojson_nfz import merge_geojson_nfz

    result = merge_geojson_nfz(args.file, load_scenario(args.scenario))
    notes.extend(f"{args.file}: {line}: skipped" for line in result.skipped)
    return result.scenario
