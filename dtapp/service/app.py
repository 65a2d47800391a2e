"""The routes of ``dtapp serve`` (FastAPI): the contract of the service's table in
``docs/service.md``. Handlers check the caller and the body, then hand the call to the
planning worker and wait for its committed answer; reads of one operation and of the event
log go to the store directly.

Every refusal is a JSON ``{"detail": "<one line>"}`` with its status: 400 for a body that is
not JSON, 401 without a known token, 403 for a role or owner mismatch, 404, 409 for clashes
with the record (write-once ids, a clock going back, a cancel of an airborne flight), 413
for a body over 1 MiB, 422 for a body that breaks the formats' rules, naming its JSON path.
"""

import json
import threading
from typing import Annotated, Any

from fastapi import Depends, FastAPI, Header, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from . import models
from .answers import Answer, Refusal
from .auth import LOCAL, Caller, Tokens
from .engine import Engine, OperationCall
from .f3548 import operation_f3548
from .store import Store
from .worker import Job, PlanningWorker

MAX_BODY = 1 << 20
"""Bytes: a longer body is refused with 413 before it is read whole."""

_ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": models.Error, "description": text}
    for code, text in (
        (400, "not JSON"),
        (401, "no known bearer token"),
        (403, "not allowed for this caller"),
        (404, "not found"),
        (409, "clashes with the record"),
        (413, "body over 1 MiB"),
        (422, "breaks the formats' rules"),
        (503, "the planner failed on this call: retry"),
    )
}


def _errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    return {code: _ERRORS[code] for code in (401, 503, *codes)}


class BodyLimit:
    """ASGI middleware: 413 for a body over ``MAX_BODY`` bytes, declared or streamed. The
    body is read here first (a streamed one cannot be refused halfway once the app reads
    it), then handed to the app."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", []):
            if name == b"content-length" and value.isdigit() and int(value) > MAX_BODY:
                await _too_large(send)
                return
        chunks: list[bytes] = []
        seen = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                return  # the client went away
            chunk = message.get("body", b"")
            seen += len(chunk)
            if seen > MAX_BODY:
                await _too_large(send)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


async def _too_large(send: Send) -> None:
    body = json.dumps({"detail": f"body: over {MAX_BODY} bytes"}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [(b"content-type", b"application/json")],
        }
    )
    await send({"type": "http.response.body", "body": body})


def create_app(engine: Engine, worker: PlanningWorker, tokens: Tokens | None) -> FastAPI:
    """The application over a started worker; ``tokens=None``: no authentication."""
    app = FastAPI(
        title="dtapp serve",
        version="1",
        description="Plans, deconflicts and replans delivery UAV operations (dtapp).",
    )
    local = threading.local()
    db_path = engine.store.db.execute("PRAGMA database_list").fetchone()[2]

    def store() -> Store:
        if not hasattr(local, "store"):
            local.store = Store(db_path)
        return local.store

    def caller(authorization: Annotated[str | None, Header()] = None) -> Caller:
        if tokens is None:
            return LOCAL
        scheme, _, token = (authorization or "").partition(" ")
        if scheme.lower() != "bearer" or not token:
            raise Refusal(401, "Authorization: a bearer token is needed")
        found = tokens.caller(token.strip())
        if found is None:
            raise Refusal(401, "Authorization: unknown token")
        return found

    @app.exception_handler(Refusal)
    async def refused(_: Request, exc: Refusal) -> JSONResponse:
        return JSONResponse({"detail": exc.detail}, status_code=exc.status)

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        try:  # a caller without a known token learns nothing of its body
            caller(request.headers.get("authorization"))
        except Refusal as refusal:
            return JSONResponse({"detail": refusal.detail}, status_code=refusal.status)
        first = exc.errors()[0] if exc.errors() else {"loc": ("body",), "msg": "invalid"}
        where = [str(p) for p in first.get("loc", ()) if p != "body"]
        if first.get("type") == "json_invalid":
            return JSONResponse({"detail": f"body: not JSON: {first['msg']}"}, status_code=400)
        path = ".".join(where) or "body"
        return JSONResponse({"detail": f"{path}: {first['msg']}"}, status_code=422)

    Who = Annotated[Caller, Depends(caller)]

    def answer(result: Answer) -> JSONResponse:
        return JSONResponse(result.body, status_code=result.status)

    @app.get("/healthz", response_model=models.Health)
    def healthz() -> dict[str, Any]:
        return {"status": "ok", "clock": engine.clock_mode, "t": engine.now()}

    @app.put(
        "/v1/operations/{uid}",
        response_model=models.Operation,
        responses=_errors(400, 403, 409, 413, 422),
    )
    def put_operation(uid: str, body: models.OperationRequest, who: Who) -> JSONResponse:
        known = store().operation(uid)
        if known is not None and known.operator != who.name:
            raise Refusal(403, f"operation {uid!r} belongs to another operator")
        uav = models.dump(body.uav)
        if uav.get("id", uid) != uid:
            raise Refusal(422, f"uav.id: must equal the URL's id {uid!r}, got {uav['id']!r}")
        uav["id"] = uid
        call = OperationCall(uid, who.name, body.request_id, uav)
        return answer(worker.submit(Job(call=call)))

    @app.get("/v1/operations/{uid}", response_model=models.Operation, responses=_errors(404))
    def get_operation(uid: str, who: Who) -> dict[str, Any]:
        return _operation(store(), uid).answer()

    @app.delete(
        "/v1/operations/{uid}", response_model=models.Operation, responses=_errors(403, 404, 409)
    )
    def delete_operation(uid: str, who: Who) -> JSONResponse:
        row = _operation(store(), uid)
        if row.operator != who.name and not who.governs:
            raise Refusal(403, f"operation {uid!r} belongs to another operator")
        return answer(worker.submit(Job(run=lambda e: e.cancel(uid))))

    @app.get("/v1/operations/{uid}/f3548", responses=_errors(404, 409))
    def get_f3548(uid: str, who: Who) -> dict[str, Any]:
        return operation_f3548(
            engine.map, store().constraints(), _operation(store(), uid), engine.now()
        )

    @app.put(
        "/v1/constraints/{cid}",
        response_model=models.ConstraintAnswer,
        responses=_errors(400, 403, 409, 413, 422),
    )
    def put_constraint(cid: str, body: models.Constraint, who: Who) -> JSONResponse:
        if not who.governs:
            raise Refusal(403, "role: only the authority announces constraints")
        nfz = models.dump(body)
        return answer(worker.submit(Job(run=lambda e: e.constraint(cid, nfz))))

    @app.post("/v1/clock", response_model=models.Clock, responses=_errors(400, 403, 409, 413, 422))
    def post_clock(body: models.Clock, who: Who) -> JSONResponse:
        if not who.governs:
            raise Refusal(403, "role: only the authority sets the clock")
        return answer(worker.submit(Job(run=lambda e: e.set_clock(body.t))))

    @app.get("/v1/airspace", response_model=models.Airspace, responses=_errors())
    def get_airspace(who: Who) -> JSONResponse:
        return answer(worker.submit(Job(run=lambda e: e.airspace())))

    @app.get("/v1/events", response_model=models.Events, responses=_errors(422))
    def get_events(
        who: Who,
        after: Annotated[int, Query(ge=0)] = 0,
        limit: Annotated[int, Query(ge=1, le=10_000)] = 1000,
    ) -> dict[str, Any]:
        return {"events": store().decisions(after, limit)}

    app.add_middleware(BodyLimit)
    return app


def _operation(store: Store, uid: str) -> Any:
    row = store.operation(uid)
    if row is None:
        raise Refusal(404, f"operation {uid!r}: not found")
    return row
