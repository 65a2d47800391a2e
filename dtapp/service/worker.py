"""The planning worker: one thread that owns the :class:`~dtapp.service.engine.Engine` and
takes the calls that change or read the airspace one at a time, in arrival order.

Operation requests that arrive within ``window`` wall seconds of the first one waiting are
decided as one batch (the repair settles them together); any other call ends the batch, so
that no call overtakes another. The HTTP handlers put a job on the queue and wait for its
future.

The window is counted from the instant its first call *arrived*, not from when the worker
takes it up: a batch closes ``window`` seconds after its first call arrived, or as soon as
the worker is free if that is later, and holds the operation calls received by then. Calls
that queued while the worker planned the previous batch have waited long enough already;
waiting a window more would only add to their latency and idle the planner (at 12 calls a
second, counting from the pick-up cost a fifth of a window per batch, 44 s in a 120 s run).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field

from .answers import Answer, Refusal
from .engine import Engine, OperationCall

log = logging.getLogger("dtapp.service")


@dataclass
class Job:
    """A call for the worker; ``run`` takes the engine (operation calls are batched)."""

    run: Callable[[Engine], Answer] | None = None
    call: OperationCall | None = None
    future: Future[Answer] = field(default_factory=Future)
    received: float = field(default_factory=time.monotonic)
    """When the call arrived (``time.monotonic``)."""


class PlanningWorker:
    def __init__(self, engine: Engine, window: float) -> None:
        self.engine = engine
        self.window = window
        self.queue: queue.Queue[Job | None] = queue.Queue()
        self._thread = threading.Thread(target=self._loop, name="dtapp-planner", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self.queue.put(None)
        self._thread.join(timeout=30)

    def submit(self, job: Job) -> Answer:
        """Queue ``job`` and wait for its answer."""
        self.queue.put(job)
        return job.future.result()

    def _loop(self) -> None:
        later: deque[Job | None] = deque()
        while True:
            job = later.popleft() if later else self.queue.get()
            if job is None:
                return
            if job.call is None:
                self._one(job)
                continue
            batch = [job]
            close = max(job.received + self.window, time.monotonic())
            while True:
                left = close - time.monotonic()
                try:
                    nxt = self.queue.get(timeout=left) if left > 0 else self.queue.get_nowait()
                except queue.Empty:
                    break
                if nxt is not None and nxt.call is not None and nxt.received <= close:
                    batch.append(nxt)
                    continue
                later.append(nxt)
                break
            self._batch(batch)

    def _one(self, job: Job) -> None:
        assert job.run is not None
        try:
            answer = job.run(self.engine)
        except Refusal as refusal:
            answer = refusal.answer()
        except Exception:
            answer = self._recover()
        job.future.set_result(answer)

    def _batch(self, jobs: list[Job]) -> None:
        calls = [job.call for job in jobs if job.call is not None]
        try:
            answers = self.engine.operations(calls)
        except Exception:
            failed = self._recover()
            answers = dict.fromkeys(range(len(jobs)), failed)
        for k, job in enumerate(jobs):
            job.future.set_result(answers[k])

    def _recover(self) -> Answer:
        """An unexpected failure: rebuild the controller from the store (nothing answered
        was lost; whatever was not committed is dropped) and answer 503."""
        log.exception("planning failed; rebuilding the controller from the database")
        try:
            self.engine.resume(self.engine.rebuild())
        except Exception:
            log.exception("the rebuild failed")
        return Answer(503, {"detail": "the planner failed on this call; retry it"})
