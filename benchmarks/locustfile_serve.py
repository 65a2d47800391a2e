"""Locust users for ``benchmarks/bench_serve.py``: operators filing operations with
``dtapp serve`` as fast as it answers.

Each user takes the next request of a pool (a ``dtapp-events/1`` day's requests, in order),
moves it to the service's clock (take-off the same lead after now as in the day, at least a
minute, the deadline with it), and files it with ``PUT /v1/operations/{id}``. An answer counts as a
decision when it is 200 with state ``accepted`` or ``rejected``.

Environment: ``DTAPP_POOL`` (the day's events file), ``DTAPP_TOKENS`` (a JSON list of
operator tokens, dealt to the users in turn), ``DTAPP_USER_RATE`` (calls a second per user,
at an even pace; absent or 0: none between calls).
"""

from __future__ import annotations

import itertools
import json
import os
import time
from typing import Any

from locust import HttpUser, constant, constant_throughput, task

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
"""Calls a second each user files at (an even pace); 0: no pause between calls."""
USERS = itertools.count()
REQUESTS = itertools.count()


class Operator(HttpUser):
    wait_time = constant_throughput(USER_RATE) if USER_RATE > 0 else constant(0)

    def on_start(self) -> None:
        token = TOKENS[next(USERS) % len(TOKENS)]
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
