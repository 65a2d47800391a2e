"""The ``mcs`` and ``city`` scenario generators (the paper's Section 5 and Experiment 4)."""

from __future__ import annotations

import math
from functools import cache
from typing import Any, Literal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from dtapp.formats import jsontext, parse_scenario, save_scenario, scenario_to_json
from dtapp.model import Scenario, octile3d
from dtapp.plugins import generators
from dtapp.registry import Registry

CityConfig, CityGenerator = generators.CityConfig, generators.CityGenerator
McsConfig, McsGenerator = generators.McsConfig, generators.McsGenerator
SQRT2 = math.sqrt(2.0)


@cache
def mcs(**options: Any) -> Scenario:
    return McsGenerator().generate(McsConfig(**options))


@cache
def city(**options: Any) -> Scenario:
    return CityGenerator().generate(CityConfig(**options))


def text(scenario: Scenario) -> str:
    return jsontext.dumps(scenario_to_json(scenario))


def endpoints(s: Scenario) -> np.ndarray:
    return np.concatenate([s.fleet.hub, s.fleet.delivery])


# ----------------------------------------------------------------------------- independent checks


def tops(s: Scenario) -> np.ndarray:
    """Per column, highest obstacle z + 1 (0 when empty), computed without the generators."""
    mask = s.obstacle_mask
    z = np.arange(1, s.grid.shape[2] + 1)
    return np.max(np.where(mask, z, 0), axis=2)


def t_up(s: Scenario) -> np.ndarray:
    """The constructive bound: up to the cruise level, octile in that plane, down."""
    cruise = int(tops(s).max())
    f = s.fleet
    d = np.abs(f.hub[:, :2] - f.delivery[:, :2])
    plane = (SQRT2 - 1) * d.min(axis=1) + d.max(axis=1)
    climb = (cruise - f.hub[:, 2]) + (cruise - f.delivery[:, 2])
    assert np.all(climb >= 0)
    return (climb + plane) * s.grid.voxel_size / f.speed


def constructive_path(s: Scenario, i: int, cruise: int) -> list[tuple[int, int, int]]:
    """The voxels of the path behind ``t_up``: straight up, octile at cruise, straight down."""
    (hx, hy, hz), (dx, dy, dz) = s.fleet.hub[i].tolist(), s.fleet.delivery[i].tolist()
    cells = [(hx, hy, z) for z in range(hz, cruise + 1)]
    x, y = hx, hy
    while (x, y) != (dx, dy):
        x += int(np.sign(dx - x))
        y += int(np.sign(dy - y))
        cells.append((x, y, cruise))
    cells += [(dx, dy, z) for z in range(cruise - 1, dz - 1, -1)]
    return cells


def check_invariants(s: Scenario, slack: float) -> None:
    """Every promise the generators make, checked from the scenario alone."""
    mask, f = s.obstacle_mask, s.fleet
    # round trip
    again = parse_scenario(jsontext.loads(text(s)))
    assert text(again) == text(s)
    # hubs and deliveries on the ground or on a rooftop, never mid-air, column above free
    assert not np.any(np.all(f.hub == f.delivery, axis=1))
    for cells in (f.hub, f.delivery):
        x, y, z = cells.T
        assert not mask[x, y, z].any()
        below = np.where(z > 0, mask[x, y, np.maximum(z - 1, 0)], True)
        assert below.all()
        assert np.all(z == tops(s)[x, y])
    # NFZ boxes avoid hub/delivery voxels and their 26-neighbours
    ends = endpoints(s)
    for zone in s.no_fly_zones:
        grown = ndimage.binary_dilation(zone.region.mask(s.grid.shape), np.ones((3, 3, 3), bool))
        assert not grown[ends[:, 0], ends[:, 1], ends[:, 2]].any(), zone.id
    # deadlines and endurance
    up = t_up(s)
    last = max((z.t_end for z in s.no_fly_zones), default=-math.inf)
    ground_wait = np.maximum(0.0, last - f.t_init)
    assert np.all(up >= octile3d(f.hub, f.delivery) / f.speed - 1e-9)
    np.testing.assert_allclose(f.deadline, f.t_init + slack * up + ground_wait, rtol=1e-12)
    assert np.all(f.deadline >= f.t_init + up)
    outbound = f.outbound
    expected = np.where(outbound, slack * up, slack * 2 * up + f.wait) + ground_wait
    np.testing.assert_allclose(f.endurance, expected, rtol=1e-12)
    assert np.all(f.endurance >= np.where(outbound, up, 2 * up + f.wait))


# ----------------------------------------------------------------------------- registration


def test_hook_registers_the_generators() -> None:
    registry = Registry("generator")
    generators.dtapp_register_generators(registry)
    assert registry.names() == ["mcs", "city", "day"]
    for part in registry:
        generator = part.factory()
        if part.name == "day":  # a stream of requests; its map has no fleet
            config = generator.config_type(requests=3, hours=0.1)
            the_map, events = generator.generate_day(config)
            assert len(the_map.fleet) == 0 and len(events) == 3
            continue
        config = generator.config_type(agents=3)
        assert len(generator.generate(config).fleet) == 3


@pytest.mark.parametrize("config_type", [McsConfig, CityConfig])
def test_config_fields_have_defaults_and_help(config_type: type[Any]) -> None:
    import dataclasses

    names = [f.name for f in dataclasses.fields(config_type)]
    assert {"agents", "nfz", "mission", "deadline_slack", "seed"} <= set(names)
    for f in dataclasses.fields(config_type):
        assert f.default is not dataclasses.MISSING
        assert f.metadata["help"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(config_type(), "agents", 5)  # noqa: B010


# ----------------------------------------------------------------------------- determinism


@pytest.mark.parametrize(
    ("make", "options"),
    [(mcs, {"agents": 60, "nfz": 3, "seed": 7}), (city, {"agents": 80, "nfz": 2, "seed": 7})],
)
def test_same_config_same_text_and_other_seed_differs(make: Any, options: dict[str, Any]) -> None:
    generate = make.__wrapped__
    first, second = text(generate(**options)), text(generate(**options))
    assert first == second
    assert text(generate(**{**options, "seed": 8})) != first


def test_saved_files_are_byte_identical(tmp_path: Any) -> None:
    for k in range(2):
        save_scenario(
            McsGenerator().generate(McsConfig(agents=20, nfz=1, seed=3)), tmp_path / f"{k}"
        )
    assert (tmp_path / "0").read_bytes() == (tmp_path / "1").read_bytes()


def test_name_comes_from_the_config() -> None:
    assert mcs(agents=100, nfz=2, seed=7).name == "mcs-100-nfz2-seed7"
    s = mcs(agents=10, nfz=0, density=0.1, mission="outbound", deadline_slack=1.5, seed=1)
    assert s.name == "mcs-10-nfz0-density0.1-outbound-slack1.5-seed1"
    assert city(agents=10, seed=3).name == "city-10-nfz0-seed3"
    kept = parse_scenario(scenario_to_json(s)).extensions["x-generator"]
    assert kept["name"] == "mcs" and kept["config"]["density"] == 0.1


def test_changing_only_nfz_keeps_the_map_and_the_fleet() -> None:
    a, b = mcs(agents=50, nfz=0, seed=4), mcs(agents=50, nfz=4, seed=4)
    assert np.array_equal(a.obstacles.boxes, b.obstacles.boxes)
    for column in ("hub", "delivery", "t_init", "speed", "radius"):
        assert np.array_equal(getattr(a.fleet, column), getattr(b.fleet, column))


# ----------------------------------------------------------------------------- mcs (Sec. 5)


@pytest.mark.parametrize("density", [0.0, 0.05, 0.1, 0.39])
def test_mcs_map(density: float) -> None:
    s = mcs(agents=200, nfz=2, density=density, seed=2)
    assert s.grid.shape == (100, 100, 10)
    assert s.grid.voxel_size == 1.0 and s.grid.corner_cutting
    assert s.safety_buffer == 0.5
    mask = s.obstacle_mask
    assert not mask[:, :, 4:].any()
    assert mask.sum() == round(density * mask.size)
    z = np.arange(10)
    assert np.array_equal(mask, z < tops(s)[..., None])  # columns from the ground up
    assert len(s.obstacles.boxes) == int(mask.any(axis=2).sum())  # one box per column
    heights = tops(s)[tops(s) > 0]
    assert heights.size == 0 or (heights.min() >= 1 and heights.max() <= 4)
    check_invariants(s, 2.0)


def test_mcs_fleet_and_nfz_ranges() -> None:
    s = mcs(agents=1000, nfz=6, seed=5)
    f = s.fleet
    assert len(f) == 1000 and len(set(f.ids)) == 1000
    assert f.t_init.min() >= 1 and f.t_init.max() <= 1000
    assert f.speed.min() >= 1 and f.speed.max() <= 5
    assert f.radius.min() >= 0.5 and f.radius.max() <= 2
    assert np.all(f.wait == 10.0)
    assert len(np.unique(f.hub, axis=0)) == 1000  # each UAV its own hub
    assert len(s.no_fly_zones) == 6
    for zone in s.no_fly_zones:
        assert 100 <= zone.t_start <= zone.t_end <= 500
        ((x0, y0, z0, x1, y1, z1),) = zone.region.boxes.tolist()
        assert 10 <= x1 - x0 <= 30 and 10 <= y1 - y0 <= 30
        assert 4 <= z0 < z1 <= 10
    check_invariants(s, 2.0)


def test_mcs_more_uavs_than_sites_share_hubs() -> None:
    s = mcs(agents=10_500, seed=1, density=0.02)
    counts = np.unique(s.fleet.hub, axis=0, return_counts=True)[1]
    assert len(counts) == 10_000 and counts.max() == 2


# ----------------------------------------------------------------------------- city (Exp. 4)


def test_city_map_and_fleet() -> None:
    s = city(agents=500, nfz=4, seed=11)
    assert s.grid.shape == (400, 400, 25)
    assert s.grid.voxel_size == 1.0 and s.grid.corner_cutting
    mask = s.obstacle_mask
    assert 0.18 <= mask.mean() <= 0.27
    assert not mask[:, :, 24].any()  # every roof < 25: the air above every roof is free
    f = s.fleet
    hubs = np.unique(f.hub, axis=0)
    assert len(hubs) == 3 and np.all(hubs[:, 2] == 0)
    spread = [np.hypot(*(a - b)[:2]) for k, a in enumerate(hubs) for b in hubs[k + 1 :]]
    assert min(spread) >= 100
    assert f.t_init.min() > 0 and f.t_init.max() <= 900
    assert f.speed.min() >= 1.5 and f.speed.max() <= 3.0
    assert f.radius.min() >= 1.0 and f.radius.max() <= 2.0
    assert np.all(f.wait == 10.0)
    # about 10% inter-hub missions: the delivery is next to another hub
    cheb = np.abs(f.delivery[:, None, :] - hubs[None]).max(axis=2)
    near_other = ((cheb == 1) & np.any(hubs[None] != f.hub[:, None], axis=2)).any(axis=1)
    assert 0.05 <= near_other.mean() <= 0.15
    assert (f.delivery[:, 2] > 0).mean() > 0.4  # rooftops
    assert ((f.delivery[:, 2] == 0) & ~near_other).mean() > 0.2  # ground
    assert len(s.no_fly_zones) == 4
    for zone in s.no_fly_zones:
        assert 0 <= zone.t_start <= zone.t_end <= 1800
        assert 200 - 1e-9 <= zone.t_end - zone.t_start <= 600 + 1e-9
        ((x0, y0, z0, x1, y1, z1),) = zone.region.boxes.tolist()
        assert 500 <= (x1 - x0) * (y1 - y0) * (z1 - z0) <= 2000
        assert z0 >= 12 and z1 <= 25
    check_invariants(s, 2.0)


def test_city_outbound_and_tight_slack() -> None:
    s = city(agents=100, nfz=2, mission="outbound", deadline_slack=1.0, inter_hub=0.5, seed=2)
    assert s.fleet.outbound.all()
    check_invariants(s, 1.0)


@pytest.mark.parametrize(("make", "index"), [(mcs, 0), (mcs, 7), (city, 0), (city, 3)])
def test_constructive_path_is_free(make: Any, index: int) -> None:
    s = make(agents=40, nfz=2, seed=index)
    mask, cruise, bound = s.obstacle_mask, int(tops(s).max()), t_up(s)
    for i in range(len(s.fleet)):
        path = np.asarray(constructive_path(s, i, cruise))
        assert not mask[path[:, 0], path[:, 1], path[:, 2]].any()
        steps = np.abs(np.diff(path, axis=0))
        assert np.all(steps.max(axis=1) == 1)  # 26-adjacent moves
        length = np.sqrt((steps**2).sum(axis=1)).sum()
        assert length / s.fleet.speed[i] == pytest.approx(bound[i], rel=1e-12)


# ----------------------------------------------------------------------------- random configs


@settings(max_examples=15, deadline=None)
@given(
    agents=st.integers(0, 300),
    nfz=st.integers(0, 5),
    density=st.floats(0.0, 0.39, allow_subnormal=False),
    mission=st.sampled_from(["roundtrip", "outbound"]),
    slack=st.floats(1.0, 4.0, allow_subnormal=False),
    seed=st.integers(0, 2**32),
)
def test_mcs_invariants_hold_for_any_config(
    agents: int,
    nfz: int,
    density: float,
    mission: Literal["roundtrip", "outbound"],
    slack: float,
    seed: int,
) -> None:
    config = McsConfig(agents, nfz, density, mission, slack, seed)
    s = McsGenerator().generate(config)
    assert len(s.fleet) == agents
    check_invariants(s, slack)


# ----------------------------------------------------------------------------- bad options


@pytest.mark.parametrize(
    ("config_type", "options", "message"),
    [
        (McsConfig, {"agents": -3}, "--agents: must be >= 0, got -3"),
        (McsConfig, {"agents": 2.5}, "--agents: must be an integer"),
        (McsConfig, {"nfz": -1}, "--nfz: must be >= 0, got -1"),
        (McsConfig, {"density": 0.4}, "--density: must be in [0, 0.4), got 0.4"),
        (McsConfig, {"density": -0.01}, "--density: "),
        (McsConfig, {"density": float("nan")}, "--density: "),
        (McsConfig, {"deadline_slack": 0.9}, "--deadline-slack: must be >= 1, got 0.9"),
        (McsConfig, {"deadline_slack": float("inf")}, "--deadline-slack: "),
        (McsConfig, {"mission": "oneway"}, "--mission: must be one of"),
        (McsConfig, {"seed": -1}, "--seed: must be >= 0"),
        (CityConfig, {"agents": -1}, "--agents: "),
        (CityConfig, {"deadline_slack": 0.0}, "--deadline-slack: "),
        (CityConfig, {"inter_hub": 1.5}, "--inter-hub: must be in [0, 1], got 1.5"),
    ],
)
def test_bad_options_name_their_flag(
    config_type: type[Any], options: dict[str, Any], message: str
) -> None:
    with pytest.raises(ValueError) as err:
        config_type(**options)
    assert str(err.value).startswith(message)


def test_generate_wants_its_own_config() -> None:
    with pytest.raises(TypeError):
        McsGenerator().generate(CityConfig())
