"""What the service answers: an operation's standing after each decision, its version and
OVN, and the errors a call gets (an HTTP status with a one-line detail).

``version`` is the operation's plan version, the one the decision log writes (1 when
accepted, one more at each replan), so the API and the log agree. The OVN (F3548's opaque
version number) names a version *and* a state: it changes when a flight is replanned, turns
contingent or is cancelled, and equal inputs give equal OVNs.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace
from typing import Any

from .store import OperationRow


@dataclass(frozen=True)
class Answer:
    """A call's outcome: an HTTP status and its JSON body."""

    status: int
    body: dict[str, Any]


class Refusal(Exception):
    """A call refused with ``status`` and a one-line ``detail``."""

    def __init__(self, status: int, detail: str) -> None:
        super().__init__(detail)
        self.status = status
        self.detail = detail

    def answer(self) -> Answer:
        return Answer(self.status, {"detail": self.detail})


def ovn(uid: str, version: int, state: str) -> str:
    return hashlib.sha256(f"{uid}\x1f{version}\x1f{state}".encode()).hexdigest()[:32]


def decided(
    uid: str, operator: str, request_id: str, body: str, decision: dict[str, Any]
) -> OperationRow:
    """A new operation's row from its ``accepted`` or ``rejected`` decision."""
    if decision["event"] == "accepted":
        version = int(decision["version"])
        return OperationRow(
            uid, operator, request_id, body, "accepted", version,
            ovn(uid, version, "accepted"), decision["path"], None,
        )  # fmt: skip
    return OperationRow(
        uid, operator, request_id, body, "rejected", 1, ovn(uid, 1, "rejected"), None,
        decision.get("reason"),
    )  # fmt: skip


def changed(row: OperationRow, decision: dict[str, Any]) -> OperationRow:
    """An operation's row after a ``replanned``, ``contingent`` or ``cancelled`` decision."""
    event = decision["event"]
    if event == "replanned":
        version = int(decision["version"])
        return replace(
            row, state="accepted", version=version, ovn=ovn(row.id, version, "accepted"),
            path=decision["path"], reason=None,
        )  # fmt: skip
    if event == "contingent":
        return replace(
            row, state="contingent", ovn=ovn(row.id, row.version, "contingent"),
            reason=decision.get("reason"),
        )  # fmt: skip
    if event == "cancelled":
        return replace(row, state="cancelled", ovn=ovn(row.id, row.version, "cancelled"), path=None)
    return row
