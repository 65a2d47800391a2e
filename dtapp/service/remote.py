"""``dtapp replay EVENTS --server URL --token T --out DIR``: a request stream through a
running ``dtapp serve``, into the same outputs as the in-process replay
(:mod:`dtapp.controller.replay`).

The stream is sent one event at a time, in order, each call waiting for its answer: a
request is ``PUT /v1/operations/{id}`` (its ``request_id`` is its id, so a retry is
idempotent), a constraint ``PUT /v1/constraints/{id}``, a cancel ``DELETE``. On a service
with ``--clock manual`` the clock is first set to the event's ``t``, so each event is
decided at its own instant, alone: the decisions then equal those of the in-process replay
with ``--batch-window 0`` (first come, first served), byte for byte but for ``latency_s``.
On a wall clock the service decides at its own instants instead.

A call that finds the service down (a restart) is retried for up to a minute. A refusal
(4xx) stops the replay with the line's number and the service's message; the outputs are
written only at the end, each complete or absent. Ctrl-C stops sending and writes what the
service decided so far.
"""

from __future__ import annotations

import os
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dtapp.errors import DtappError, EventsError
from dtapp.formats import jsontext
from dtapp.formats.atomic import write_text_atomic
from dtapp.formats.events import parse_line

Progress = Callable[[float, int, int, int], None]
"""``(the event's t, requests decided, accepted, requests sent)``, after each event."""

RETRY_FOR = 60.0
"""Seconds a call is retried while the service cannot be reached."""


class Remote:
    """A thin client of the service's API (httpx), with retries across restarts."""

    def __init__(self, url: str, token: str | None) -> None:
        import httpx

        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=url.rstrip("/"), headers=headers, timeout=600.0)

    def close(self) -> None:
        self.http.close()

    def call(self, method: str, path: str, body: Any = None) -> tuple[int, Any]:
        import httpx

        give_up = time.monotonic() + RETRY_FOR
        while True:
            try:
                reply = self.http.request(method, path, json=body)
            except httpx.TransportError:
                if time.monotonic() > give_up:
                    raise DtappError(f"--server: no answer from {self.http.base_url}") from None
                time.sleep(0.5)
                continue
            if reply.status_code == 503 and time.monotonic() < give_up:
                time.sleep(0.5)
                continue
            try:
                data = reply.json()
            except ValueError:
                data = {"detail": reply.text[:200]}
            return reply.status_code, data

    def events(self) -> list[dict[str, Any]]:
        rows: list[dict[str, Any]] = []
        while True:
            status, data = self.call("GET", f"/v1/events?after={len(rows)}&limit=10000")
            _ok(status, data, "GET /v1/events")
            if not data["events"]:
                return rows
            rows += data["events"]


def replay_remote(
    lines: Any,
    url: str,
    token: str | None,
    out: str | os.PathLike[str],
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Send the stream ``lines`` to the service at ``url``; write the outputs into ``out``
    and return the summary. Ctrl-C stops sending; the outputs then hold what was decided,
    with ``"interrupted": true``."""
    from dtapp.controller.replay import AIRSPACE_SCENARIO, AIRSPACE_SOLUTION, DECISIONS, SUMMARY

    remote = Remote(url, token)
    started = time.perf_counter()
    latency: list[float] = []
    sent: Counter[str] = Counter()
    try:
        status, health = remote.call("GET", "/healthz")
        _ok(status, health, "GET /healthz")
        manual = health["clock"] == "manual"
        clock = float(health["t"])
        seen_log = len(remote.events())
        header = False
        interrupted = False
        decided = accepted = 0
        in_flight: tuple[str, str, Any] | None = None
        try:
            for number, text in enumerate(lines, start=1):
                if not text.strip():
                    continue
                event = parse_line(text, number)
                if not header:
                    header = True
                    continue
                if not isinstance(event, dict) or not isinstance(event.get("t"), int | float):
                    raise EventsError(f"line {number}: t: an event needs a number t")
                if manual and event["t"] > clock:
                    status, data = remote.call("POST", "/v1/clock", {"t": event["t"]})
                    _ok(status, data, f"line {number}: clock")
                    clock = float(event["t"])
                method, path, body, ok = _call_of(event, number)
                sent[event["type"]] += 1
                begun = time.perf_counter()
                in_flight = (method, path, body)
                status, data = remote.call(method, path, body)
                in_flight = None
                if status not in ok:
                    raise EventsError(f"line {number}: {data.get('detail', status)}")
                if event["type"] == "request":
                    latency.append(time.perf_counter() - begun)
                    decided += 1
                    accepted += data.get("state") == "accepted"
                if progress is not None:
                    progress(float(event["t"]), decided, accepted, sent["request"])
        except KeyboardInterrupt:
            interrupted = True  # the outputs hold what the service decided so far
            if in_flight is not None:
                # The service may still commit the call it was answering: every call is
                # idempotent, so taking its answer again waits for that decision.
                remote.call(*in_flight)
        if not header and not interrupted:
            raise EventsError("line 1: the stream is empty (expected its header)")
        rows = [_without_seq(r) for r in remote.events()[seen_log:]]
        status, airspace = remote.call("GET", "/v1/airspace")
        _ok(status, airspace, "GET /v1/airspace")
    finally:
        remote.close()
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    write_text_atomic(folder / DECISIONS, "".join(jsontext.dumps_line(r) + "\n" for r in rows))
    write_text_atomic(folder / AIRSPACE_SCENARIO, jsontext.dumps(airspace["scenario"]))
    write_text_atomic(folder / AIRSPACE_SOLUTION, jsontext.dumps(airspace["solution"]))
    summary = _summary(rows, sent, latency, time.perf_counter() - started, url)
    summary["interrupted"] = interrupted
    write_text_atomic(folder / SUMMARY, jsontext.dumps(summary))
    return summary


def _call_of(event: dict[str, Any], number: int) -> tuple[str, str, Any, tuple[int, ...]]:
    from urllib.parse import quote

    kind = event.get("type")
    try:
        if kind == "request":
            uav = event["uav"]
            uid = str(uav["id"])
            return (
                "PUT",
                f"/v1/operations/{quote(uid, safe='')}",
                {
                    "request_id": uid,
                    "uav": uav,
                },
                (200,),
            )
        if kind == "constraint":
            nfz = dict(event["nfz"])
            cid = str(nfz.pop("id"))
            return "PUT", f"/v1/constraints/{quote(cid, safe='')}", nfz, (200,)
        if kind == "cancel":
            return (
                "DELETE",
                f"/v1/operations/{quote(str(event['id']), safe='')}",
                None,
                (
                    200,
                    409,
                ),
            )
    except (KeyError, TypeError):
        raise EventsError(f"line {number}: a {kind} event without its object or id") from None
    raise EventsError(f"line {number}: type: must be request, constraint or cancel")


def _ok(status: int, data: Any, what: str) -> None:
    if status != 200:
        detail = data.get("detail", status) if isinstance(data, dict) else status
        raise DtappError(f"--server: {what}: {status}: {detail}")


def _without_seq(row: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in row.items() if k != "seq"}


def _summary(
    rows: list[dict[str, Any]],
    sent: Counter[str],
    latency: list[float],
    wall: float,
    url: str,
) -> dict[str, Any]:
    events = Counter(r["event"] for r in rows)
    reasons = Counter(r.get("reason", "") for r in rows if r["event"] == "rejected")
    decided = events["accepted"] + events["rejected"]
    lat = np.asarray(latency, np.float64)

    def pct(q: float) -> float:
        return float(np.percentile(lat, q)) if len(lat) else 0.0

    return {
        "server": url,
        "requests": sent["request"],
        "accepted": events["accepted"],
        "rejected": events["rejected"],
        "rejected_by_reason": dict(sorted(reasons.items())),
        "accepted_share": events["accepted"] / decided if decided else 0.0,
        "replanned": events["replanned"],
        "contingent": events["contingent"],
        "cancelled": events["cancelled"],
        "cancel_refused": events["cancel-refused"],
        "constraints": sent["constraint"],
        "decision_latency_s": {
            "p50": pct(50),
            "p95": pct(95),
            "max": float(lat.max()) if len(lat) else 0.0,
            "what": "each request's round trip over HTTP",
        },
        "wall_s": wall,
    }
