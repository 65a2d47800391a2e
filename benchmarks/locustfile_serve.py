"""Locust users for ``benchmarks/bench_serve.py``: operators filing operations with
``dtapp serve``, as fast as it answers or on a random schedule of their own.

Each user takes the next request of a pool (a ``dtapp-events/1`` day's requests, in order),
moves it to the service's clock (take-off the same lead after now as in the day, at least a
minute, the deadline with it), and files it with ``PUT /v1/operations/{id}``. An answer counts as a
decision when it is 200 with state ``accepted`` or ``rejected``.

Environment: ``DTAPP_POOL`` (the day's events file), ``DTAPP_TOKENS`` (a JSON list of
operator tokens, dealt to the users in turn), ``DTAPP_USER_RATE`` (calls a second per user;
absent or 0: none between calls).

With a rate, each user files on a schedule of its own: the gaps between its calls are drawn
from an exponential distribution of that mean (a Poisson process, seeded by the user's
number), and a call whose scheduled instant has passed while the previous one was waiting
for its answer goes at once. The offered load thus stays the rate whatever the latency (an
open model). A fixed pace would not: after one slow batch every user waits for it, files at
the same instant, and the users stay in step, filing in bursts of all of them at once.
"""

from __future__ import annotations

import itertools
import json
import os
import random
import time
from typing import Any

from locust import HttpUser, task

MIN_LEAD = 60.0
"""Seconds: the day's first requests are filed at its start for take-offs moments later;
here every one is filed at least a minute ahead, as the generator's lead does elsewhere."""


def _pool() -> list[tuple[float, dict[str, Any]]]:
    out = []
    with open(os.environ["DTAPP_POOL"], encoding="utf-8") as handle:
        for line in handle:
            event = json.loads(line)
            if event.get("type") == "request":
                uav = event["uav"]
                lead = max(float(uav["t_init"]) - float(event["t"]), MIN_LEAD)
                out.append((lead, uav))
    return out


POOL = _pool()
with open(os.environ["DTAPP_TOKENS"], encoding="utf-8") as _tokens:
    TOKENS: list[str] = json.load(_tokens)
USER_RATE = float(os.environ.get("DTAPP_USER_RATE", "0"))
"""Calls a second each user files (on average); 0: no pause between calls."""
USERS = itertools.count()
REQUESTS = itertools.count()


class Operator(HttpUser):
    def wait_time(self) -> float:
        if USER_RATE <= 0:
            return 0.0
        self.due += self.gaps.expovariate(USER_RATE)
        return max(0.0, self.due - time.monotonic())

    def on_start(self) -> None:
        number = next(USERS)
        self.gaps = random.Random(number)
        self.due = time.monotonic()
        token = TOKENS[number % len(TOKENS)]
        self.client.headers["Authorization"] = f"Bearer {token}"
        health = self.client.get("/healthz").json()
        self.offset = float(health["t"]) - time.time()

    @task
    def file_operation(self) -> None:
        k = next(REQUESTS)
        lead, uav = POOL[k % len(POOL)]
        shift = time.time() + self.offset + lead - float(uav["t_init"])
        item = {**uav, "id": f"op{k:06d}", "t_init": float(uav["t_init"]) + shift}
        if "deadline" in item:
            item["deadline"] = float(item["deadline"]) + shift
        body = {"request_id": item["id"], "uav": item}
        with self.client.put(
            f"/v1/operations/{item['id']}",
            json=body,
            name="PUT /v1/operations/{id}",
            catch_response=True,
        ) as reply:
            state = reply.json().get("state") if reply.status_code == 200 else None
            if state in ("accepted", "rejected"):
                reply.success()
            else:
                reply.failure(f"{reply.status_code}: {reply.text[:200]}")
