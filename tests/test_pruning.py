"""Pruning rules as tables (Algorithm 2): the alignment conditions, entry by entry."""

from __future__ import annotations

import numpy as np
import pytest

from dtapp.plugin_manager import collect_parts, get_plugin_manager
from dtapp.plugins.pruning import directional_keep
from dtapp.search.pruning import OFFSETS, SECTORS, PruningTable, sector_index


def algorithm2(goal: tuple[int, int, int], nb: tuple[int, int, int]) -> bool:
    """Algorithm 2's condition, written as in the paper."""
    sg, sn = goal, nb
    return (
        (sn[0] == sg[0] and sn[1] == sg[1])
        or (sn[0] == sg[0] and sn[0] != 0 and sn[1] == 0)
        or (sn[1] == sg[1] and sn[1] != 0 and sn[0] == 0)
        or (sn[2] == sg[2] and sn[2] != 0)
    )


def test_table_is_algorithm_2_entry_by_entry() -> None:
    keep = directional_keep()
    for i, sector in enumerate(SECTORS.tolist()):
        for j, offset in enumerate(OFFSETS.tolist()):
            assert keep[i, j] == algorithm2(tuple(sector), tuple(offset)), (sector, offset)


def test_examples_from_the_paper() -> None:
    keep = directional_keep()
    north_east = int(sector_index(np.array([5, 7, 0])))
    kept = {tuple(o) for o in OFFSETS[keep[north_east]].tolist()}
    assert (1, 1, 0) in kept and (1, 1, 1) in kept and (1, 1, -1) in kept
    # the pseudo-code's cardinal condition keeps east and north for a north-east goal
    assert (1, 0, 0) in kept and (0, 1, 0) in kept
    assert (-1, 0, 0) not in kept and (0, -1, 0) not in kept and (1, -1, 0) not in kept
    due_north_up = int(sector_index(np.array([0, 3, 2])))
    kept = {tuple(o) for o in OFFSETS[keep[due_north_up]].tolist()}
    assert (0, 1, 0) in kept and (0, 1, 1) in kept
    assert (-1, -1, 1) in kept  # any climb towards the goal's level
    assert (1, 0, 0) not in kept


def test_sector_and_offset_orders() -> None:
    assert len(OFFSETS) == 26 and len(SECTORS) == 27
    assert sector_index(SECTORS).tolist() == list(range(27))
    assert (0, 0, 0) not in {tuple(o) for o in OFFSETS.tolist()}


def test_registered_rules() -> None:
    parts = collect_parts(get_plugin_manager(autoload=False))["pruning"]
    assert parts.names() == ["directional", "directional-defer", "directional-paper", "none"]
    d, defer, paper, none = (parts.create(n) for n in parts.names())
    assert (d.policy, defer.policy, paper.policy) == ("partial", "defer", "fallback")
    assert np.array_equal(d.keep, paper.keep) and np.array_equal(defer.keep, paper.keep)
    assert none.keep.all()
    assert 0 < d.keep.sum() < 27 * 26


def test_table_shape_is_checked() -> None:
    with pytest.raises(ValueError, match="27, 26"):
        PruningTable(np.ones((26, 26), dtype=np.bool_), "defer")
