"""Kernels compiled before the first decision: a throwaway controller plans a few
roundtrips, so that a service says it is ready (or a planning helper starts taking groups)
only once the kernels are compiled or loaded from Taichi's cache."""

from __future__ import annotations

import contextlib
from dataclasses import replace

import numpy as np

from dtapp.errors import DtappError
from dtapp.model import Scenario

from .config import ControllerConfig
from .controller import Controller


def warm_up(map_scenario: Scenario, config: ControllerConfig) -> None:
    """Plan throwaway roundtrips on a throwaway controller, so that the kernels are compiled
    (or loaded from Taichi's cache) before the service says it is ready, not during an
    operator's first call.

    Two batches: the first plans one roundtrip in an empty airspace (the search without
    traffic), the second two more, one crossing it, against it as an approved flight (the
    search with traffic). In one batch planned by hub, each roundtrip would be planned
    alone, and the search with traffic, the larger kernel, would compile during the first
    real batch that meets an approved flight."""
    free = np.argwhere(~map_scenario.obstacle_mask)
    if len(free) < 4:
        return
    a, b, c, d = (free[k].tolist() for k in (0, len(free) - 1, len(free) // 3, len(free) // 2))
    # no fields for it; its batches planned in this process alone
    controller = Controller(map_scenario, replace(config, hubs=()))
    requests = [
        {"t": 0.0, "type": "request",
         "uav": {"id": f"warm-up-{k}", "hub": hub, "delivery": there, "t_init": 1.0,
                 "speed": 1.0, "radius": 0.1}}
        for k, (hub, there) in enumerate(((a, b), (b, a), (c, d)))
        if hub != there
    ]  # fmt: skip
    with contextlib.suppress(DtappError):  # an odd map: the first real call compiles
        controller.submit_batch(requests[:1])
        controller.submit_batch(requests[1:])
