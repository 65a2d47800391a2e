"""The approved flights in the air (or still to fly), kept for planning between batches.

Each live operation holds a *slot*: its row in a fleet table of fixed capacity and in one
:class:`~dtapp.kernels.traffic.TrafficIndex` that lives as long as the controller. A batch
plans its new UAVs in free slots of that same table and index, so nothing is rebuilt per
batch: a flight's segments go in once, when it is approved (or replanned), and out once,
when it lands or is cancelled. Free slots are reused lowest first, so the table's size
follows the traffic in the air, not the day's length. When every slot is taken the
capacity doubles; the index keeps its segments and takes the longer columns.

Approved paths are *hard* rows of the index: a leg search never takes a move that meets
one, so a search in dense traffic explores only the conflict-free states instead of
going on, once those are spent, through every state that meets an approved flight for a
path the batch would reject anyway. The batch's own new UAVs are soft for each other
until they are approved, so that the repair can settle them together.
"""

from __future__ import annotations

import heapq
from typing import Any

import numpy as np

from dtapp.kernels.traffic import TrafficIndex
from dtapp.model import Fleet, UavPath
from dtapp.segments import path_segments

INITIAL_CAPACITY = 512
COLUMNS = (
    "hub",
    "delivery",
    "t_init",
    "speed",
    "radius",
    "wait",
    "deadline",
    "endurance",
    "outbound",
)
"""The fleet columns a slot holds besides its id."""
CHANGES = ("take", "set_t_init", "put", "clear", "free")
"""The methods whose calls a :attr:`LiveTraffic.journal` records."""


class LiveTraffic:
    """The slot table and its traffic index (see the module docstring)."""

    def __init__(self, safety_buffer: float, voxel_size: float, capacity: int = INITIAL_CAPACITY):
        self.safety_buffer = float(safety_buffer)
        self.voxel_size = float(voxel_size)
        self.paths: dict[int, UavPath] = {}
        """The approved path of each slot that has one."""
        self.journal: list[tuple[Any, ...]] | None = None
        """When a list, every change of the table is appended to it (:func:`apply`), for a
        copy in another process (:mod:`dtapp.controller.helper`) to make the same."""
        self._allocate(capacity)

    def _allocate(self, capacity: int) -> None:
        self._columns(capacity)
        self.ids = [""] * capacity
        self.index = TrafficIndex(self.radius, self.safety_buffer)
        self._free = list(range(capacity))

    def _columns(self, capacity: int) -> None:
        self.capacity = capacity
        self.hub = np.zeros((capacity, 3), np.int64)
        self.delivery = np.ones((capacity, 3), np.int64)
        self.t_init = np.full(capacity, np.inf)
        self.speed = np.ones(capacity)
        self.radius = np.zeros(capacity)
        self.wait = np.zeros(capacity)
        self.deadline = np.full(capacity, np.nan)
        self.endurance = np.full(capacity, np.nan)
        self.outbound = np.zeros(capacity, np.bool_)

    def take(self, uav: Fleet, t_init: float | None = None) -> int:
        """A free slot for the one-row fleet ``uav`` (planned from ``t_init`` if given)."""
        if not self._free:
            self._grow()
        if self.journal is not None:
            self.journal.append(("take", uav, t_init))
        slot = heapq.heappop(self._free)
        self.ids[slot] = uav.ids[0]
        for column in COLUMNS:
            getattr(self, column)[slot] = getattr(uav, column)[0]
        if t_init is not None:
            self.t_init[slot] = t_init
        return slot

    def set_t_init(self, slot: int, t_init: float) -> None:
        if self.journal is not None:
            self.journal.append(("set_t_init", slot, t_init))
        self.t_init[slot] = t_init

    def put(self, slot: int, path: UavPath, indexed: bool = False) -> None:
        """``path`` as slot ``slot``'s approved path, in the traffic as a hard row: no
        later search meets it (``indexed``: the batch's planning put it in the index
        already, soft)."""
        if self.journal is not None:
            self.journal.append(("put", slot, path))
        self._put(slot, path, indexed)

    def _put(self, slot: int, path: UavPath, indexed: bool = False) -> None:
        self.paths[slot] = path
        if indexed:
            self.index.set_hard(slot)
        else:
            self.index.insert(slot, path_segments(path, slot, self.voxel_size), hard=True)

    def clear(self, slot: int) -> None:
        """Slot ``slot``'s path out of the traffic (the slot stays taken)."""
        if self.journal is not None:
            self.journal.append(("clear", slot))
        self._clear(slot)

    def _clear(self, slot: int) -> None:
        self.paths.pop(slot, None)
        self.index.remove(slot)

    def free(self, slot: int) -> None:
        if self.journal is not None:
            self.journal.append(("free", slot))
        self._clear(slot)
        self.ids[slot] = ""
        self.t_init[slot] = np.inf
        self.radius[slot] = 0.0
        heapq.heappush(self._free, slot)

    def fleet(self) -> Fleet:
        """The table as a fleet (empty slots are placeholders no search ever plans)."""
        return Fleet(
            ids=tuple(self.ids),
            hub=self.hub,
            delivery=self.delivery,
            t_init=self.t_init,
            speed=self.speed,
            radius=self.radius,
            wait=self.wait,
            deadline=self.deadline,
            endurance=self.endurance,
            outbound=self.outbound,
        )

    def _grow(self) -> None:
        """Twice the slots (every one is taken). The index keeps its segments and only
        takes the longer radius column: inserting a busy airspace's paths again would stall
        the batch that grows it (0.42 s for 1,019 paths, growing to 2,048 slots)."""
        old = {name: getattr(self, name) for name in COLUMNS}
        n = self.capacity
        self._columns(2 * n)
        for name, values in old.items():
            getattr(self, name)[:n] = values
        self.ids += [""] * n
        self.index.resize_rows(self.radius)
        self._free = list(range(n, 2 * n))  # not journaled: a copy grows by itself

    def apply(self, change: tuple[Any, ...]) -> None:
        """Make one change of another table's :attr:`journal` (its ``put`` as a hard row of
        this index: the soft rows of that table's batches are not copied)."""
        kind, *args = change
        if kind not in CHANGES:
            raise ValueError(f"unknown change {kind!r}")
        getattr(self, kind)(*args)
