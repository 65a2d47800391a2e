"""A database's identity: the map, planner settings and clock mode its decisions were
taken with, written when it is made and checked at every start (the decisions are rebuilt
from them, so a restart with others would rebuild another airspace)."""

from __future__ import annotations

import json
import os
import time

from dtapp.controller import ControllerConfig
from dtapp.errors import DtappError
from dtapp.formats import scenario_to_json
from dtapp.model import Scenario

from .engine import settings_from_json, settings_json
from .store import Store, canonical


def prepare(
    store: Store,
    path: str | os.PathLike[str],
    map_scenario: Scenario,
    config: ControllerConfig,
    clock: str,
) -> None:
    the_map = canonical(scenario_to_json(map_scenario))
    settings = settings_json(config)
    if store.meta("map") is None:
        with store.transaction() as db:
            Store.set_meta(db, "map", the_map)
            Store.set_meta(db, "settings", settings)
            Store.set_meta(db, "clock_mode", clock)
            Store.set_meta(db, "epoch", repr(time.time()))
            Store.set_meta(db, "clock", "0.0")
        return
    where = f"--db {os.fspath(path)}"
    if store.meta("map") != the_map:
        raise DtappError(f"{where}: made with another map; give the same MAP file")
    if store.meta("clock_mode") != clock:
        raise DtappError(f"{where}: made with --clock {store.meta('clock_mode')}; give the same")
    stored = settings_from_json(store.meta("settings") or "{}")
    if settings_json(stored) != settings:
        was, now = json.loads(settings_json(stored)), json.loads(settings)
        first = _first_difference(was, now)
        raise DtappError(
            f"{where}: made with other planner settings ({first}); restart with the same flags"
        )


def _first_difference(was: dict[str, object], now: dict[str, object], at: str = "") -> str:
    for key in sorted(set(was) | set(now)):
        a, b = was.get(key), now.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            inner = _first_difference(a, b, f"{at}{key}.")
            if inner:
                return inner
        elif a != b:
            return f"{at}{key}: {a!r} then, {b!r} now"
    return ""
