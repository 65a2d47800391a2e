"""Schemathesis over the running service's ``/openapi.json`` with valid tokens: whatever it
sends, no answer is a 500, and every answer's status, content type and body match the
schema the service publishes."""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Iterator
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.checks import (
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
)

from tests.service_server import AUTHORITY, USS_A, Server

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    running = Server(tmp_path_factory.mktemp("serve-schema")).start()
    yield running
    running.stop()


def _operations(server: Server) -> list[Any]:
    schema = schemathesis.openapi.from_url(server.url + "/openapi.json")
    return [result.ok() for result in schema.get_all_operations()]


def test_every_call_of_the_table_is_in_the_schema(server: Server) -> None:
    labels = {op.label for op in _operations(server)}
    assert {
        "GET /healthz",
        "PUT /v1/operations/{uid}",
        "GET /v1/operations/{uid}",
        "DELETE /v1/operations/{uid}",
        "GET /v1/operations/{uid}/f3548",
        "PUT /v1/constraints/{cid}",
        "POST /v1/clock",
        "GET /v1/airspace",
        "GET /v1/events",
    } <= labels


def _fuzz(operation: Any, url: str, token: str, seen: Counter[str], mode: Any) -> None:
    headers = {"Authorization": f"Bearer {token}"}

    @given(case=operation.as_strategy(mode))
    @settings(
        max_examples=20,
        deadline=None,
        derandomize=True,
        suppress_health_check=list(HealthCheck),
        database=None,
    )
    def check(case: Any) -> None:
        response = case.call(base_url=url, headers=headers)
        seen[f"{operation.label} {response.status_code}"] += 1
        case.validate_response(response, checks=CHECKS)

    check()


def test_no_server_errors_and_answers_match_the_schema(server: Server) -> None:
    # The operations are driven one by one with their hypothesis strategies (schemathesis's
    # pytest plugin does not load under this pytest).
    seen: Counter[str] = Counter()
    for operation in _operations(server):
        governs = operation.path.startswith(("/v1/constraints", "/v1/clock"))
        token = AUTHORITY if governs else USS_A
        _fuzz(operation, server.url, token, seen, GenerationMode.POSITIVE)
        with contextlib.suppress(Unsatisfiable):  # a call without parameters: nothing to break
            _fuzz(operation, server.url, token, seen, GenerationMode.NEGATIVE)
    # The generated calls reached past the body checks: some were planned, some refused.
    assert seen["PUT /v1/operations/{uid} 422"] > 0, seen
    assert seen["PUT /v1/operations/{uid} 400"] + seen["PUT /v1/constraints/{cid} 400"] > 0, seen
    assert sum(seen.values()) >= 9 * 20, seen
