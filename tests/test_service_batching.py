"""The planning worker's batch window (:mod:`dtapp.service.worker`), on a real engine and a
real SQLite file: a window counts from its first call's arrival, so calls that queued while
the worker was busy are planned as soon as it is free, and a call that arrives after a
window closed waits for the next batch."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from dtapp import parse_scenario
from dtapp.controller import ControllerConfig
from dtapp.service.answers import Answer
from dtapp.service.engine import Engine, OperationCall
from dtapp.service.setup import prepare
from dtapp.service.store import Store
from dtapp.service.worker import Job, PlanningWorker
from tests.service_server import tiny_map, uav

WINDOW = 3.0
"""Seconds: far above a tiny map's planning, so that a wait of one window stands out."""


@pytest.fixture
def worker(tmp_path: Path) -> Iterator[tuple[PlanningWorker, Store]]:
    the_map = parse_scenario(tiny_map())
    config = ControllerConfig(batch_window=0.0)
    store = Store(tmp_path / "db.sqlite")
    prepare(store, tmp_path / "db.sqlite", the_map, config, "manual")
    engine = Engine(the_map, config, store, "manual")
    running = PlanningWorker(engine, WINDOW)
    running.start()
    # the kernels compile in the first batch of several, outside the timings below
    _in_threads(running, ["warm-1", "warm-2", "warm-3"], gap=0.0)
    yield running, store
    running.stop()
    store.close()


def _file(worker: PlanningWorker, uid: str, k: int) -> tuple[Answer, float]:
    """File operation ``uid`` (the ``k``-th, its own delivery); its answer and when it came."""
    call = OperationCall(uid, "uss-a", uid, {**uav((0, 0, 0), (11, k % 12, 0), 60.0), "id": uid})
    answer = worker.submit(Job(call=call))
    return answer, time.monotonic()


def _in_threads(worker: PlanningWorker, uids: list[str], gap: float) -> dict[str, float]:
    """File ``uids`` from threads of their own, ``gap`` seconds apart; when each answer came."""
    answered: dict[str, float] = {}

    def one(uid: str, k: int) -> None:
        answer, at = _file(worker, uid, k)
        assert answer.status == 200 and answer.body["state"] in ("accepted", "rejected")
        answered[uid] = at

    threads = []
    for k, uid in enumerate(uids):
        thread = threading.Thread(target=one, args=(uid, k + 1))
        thread.start()
        threads.append(thread)
        time.sleep(gap)
    for thread in threads:
        thread.join(timeout=120)
    assert sorted(answered) == sorted(uids)
    return answered


def _batch_of(store: Store) -> dict[str, int]:
    return {row["id"]: b for b, rows in store.decisions_by_batch().items() for row in rows}


def test_calls_queued_behind_a_busy_worker_are_planned_when_it_is_free(
    worker: tuple[PlanningWorker, Store],
) -> None:
    running, store = worker
    busy_until: list[float] = []

    def slow(engine: Engine) -> Answer:
        time.sleep(WINDOW + 0.5)
        answer = engine.airspace()
        busy_until.append(time.monotonic())
        return answer

    busy = threading.Thread(target=running.submit, args=(Job(run=slow),))
    busy.start()
    time.sleep(0.2)
    answered = _in_threads(running, ["q-1", "q-2", "q-3"], gap=0.1)
    busy.join(timeout=60)
    # they queued more than a window before the worker was free: planned at once, where a
    # window counted from the pick-up would have held them a window more
    assert max(answered.values()) - busy_until[0] < WINDOW / 3, (answered, busy_until)
    batches = _batch_of(store)
    assert batches["q-1"] == batches["q-2"] == batches["q-3"] > batches["warm-1"]


def test_a_window_holds_the_calls_of_its_span_only(worker: tuple[PlanningWorker, Store]) -> None:
    running, store = worker
    started = time.monotonic()
    answered = _in_threads(running, ["w-1", "w-2", "w-3"], gap=WINDOW / 2 + 0.3)
    batches = _batch_of(store)
    # w-1 and w-2 arrived within one window: decided together, once it closed
    assert batches["w-1"] == batches["w-2"] != batches["w-3"]
    assert answered["w-1"] - started >= WINDOW
    # w-3 arrived after that window closed: a window of its own
    assert answered["w-3"] - answered["w-1"] >= WINDOW / 2
