"""The service's store of record: one SQLite file (WAL, ``synchronous=FULL``, explicit
transactions), written by the planning worker only.

What it keeps:

- ``meta``: the map (its canonical JSON), the planner settings, the clock mode, the wall
  clock's epoch and the last clock value. A restart must name the same map and settings:
  the decisions are rebuilt from them.
- ``inputs``: every event the controller took, in order, each with its batch number (the
  requests decided together), ``applied`` once its decisions are committed. A constraint is
  written here before its replanning starts, so that a replanning cut short by a crash
  resumes at start-up; a batch of requests is written with its decisions, in one
  transaction, so an unanswered request leaves no trace.
- ``operations``: the answer of every operation (operator, ``request_id`` and body for the
  idempotency rules, state, version, OVN, path, reason).
- ``constraints``: each constraint's body and, once applied, the operations it replanned or
  left contingent.
- ``decisions``: the decision log of FORMATS.md, one JSON object a row, ``seq`` gap-free,
  each with the batch number of the input it answers.
"""

from __future__ import annotations

import json
import os
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS inputs (
    seq INTEGER PRIMARY KEY, batch INTEGER NOT NULL, kind TEXT NOT NULL, id TEXT NOT NULL,
    event TEXT NOT NULL, applied INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS operations (
    id TEXT PRIMARY KEY, operator TEXT NOT NULL, request_id TEXT NOT NULL, body TEXT NOT NULL,
    state TEXT NOT NULL, version INTEGER NOT NULL, ovn TEXT NOT NULL, path TEXT,
    reason TEXT);
CREATE TABLE IF NOT EXISTS constraints (
    id TEXT PRIMARY KEY, body TEXT NOT NULL, replanned TEXT, contingent TEXT);
CREATE TABLE IF NOT EXISTS decisions (
    seq INTEGER PRIMARY KEY, batch INTEGER NOT NULL, row TEXT NOT NULL);
"""


@dataclass(frozen=True)
class OperationRow:
    id: str
    operator: str
    request_id: str
    body: str
    state: str
    version: int
    ovn: str
    path: list[list[float]] | None
    reason: str | None

    def answer(self) -> dict[str, Any]:
        """The operation as the API returns it."""
        return {
            "id": self.id,
            "operator": self.operator,
            "state": self.state,
            "version": self.version,
            "ovn": self.ovn,
            "path": self.path,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class ConstraintRow:
    id: str
    body: str
    replanned: list[str] | None
    contingent: list[str] | None

    def answer(self) -> dict[str, Any]:
        return {"id": self.id, "replanned": self.replanned, "contingent": self.contingent}


@dataclass(frozen=True)
class InputRow:
    seq: int
    batch: int
    kind: str
    id: str
    event: dict[str, Any]
    applied: bool


def canonical(value: Any) -> str:
    """A body as compact JSON with sorted keys: equal bodies, equal text."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def connect(path: str | os.PathLike[str]) -> sqlite3.Connection:
    """A connection in autocommit mode (transactions are opened explicitly), WAL and
    ``synchronous=FULL``: a committed transaction survives a kill and a power cut."""
    db = sqlite3.connect(os.fspath(path), isolation_level=None, check_same_thread=False)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=FULL")
    db.execute("PRAGMA busy_timeout=10000")
    return db


class Store:
    """Reads and writes of the service's tables. One instance per thread."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.db = connect(path)
        self.db.executescript(SCHEMA)

    def close(self) -> None:
        self.db.close()

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """``BEGIN IMMEDIATE`` ... ``COMMIT``; rolled back on any exception."""
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield self.db
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    # ------------------------------------------------------------------ meta

    def meta(self, key: str) -> str | None:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else str(row[0])

    @staticmethod
    def set_meta(db: sqlite3.Connection, key: str, value: str) -> None:
        db.execute(
            "INSERT INTO meta (key, value) VALUES (?, ?) "
            "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
            (key, value),
        )

    # ------------------------------------------------------------------ reads

    def operation(self, uid: str) -> OperationRow | None:
        row = self.db.execute(
            "SELECT id, operator, request_id, body, state, version, ovn, path, reason "
            "FROM operations WHERE id = ?",
            (uid,),
        ).fetchone()
        if row is None:
            return None
        path = None if row[7] is None else json.loads(row[7])
        return OperationRow(
            str(row[0]), str(row[1]), str(row[2]), str(row[3]), str(row[4]), int(row[5]),
            str(row[6]), path, row[8],
        )  # fmt: skip

    def constraint(self, cid: str) -> ConstraintRow | None:
        row = self.db.execute(
            "SELECT id, body, replanned, contingent FROM constraints WHERE id = ?", (cid,)
        ).fetchone()
        if row is None:
            return None
        return ConstraintRow(
            row[0],
            row[1],
            None if row[2] is None else json.loads(row[2]),
            None if row[3] is None else json.loads(row[3]),
        )

    def constraints(self) -> list[tuple[str, dict[str, Any]]]:
        """Every constraint announced: ``(id, body)`` in order."""
        rows = self.db.execute("SELECT id, body FROM constraints ORDER BY rowid").fetchall()
        return [(cid, json.loads(body)) for cid, body in rows]

    def inputs(self) -> list[InputRow]:
        rows = self.db.execute(
            "SELECT seq, batch, kind, id, event, applied FROM inputs ORDER BY seq"
        ).fetchall()
        return [InputRow(r[0], r[1], r[2], r[3], json.loads(r[4]), bool(r[5])) for r in rows]

    def decisions(self, after: int = 0, limit: int | None = None) -> list[dict[str, Any]]:
        sql = "SELECT seq, row FROM decisions WHERE seq > ? ORDER BY seq"
        args: tuple[int, ...] = (after,)
        if limit is not None:
            sql += " LIMIT ?"
            args = (after, limit)
        return [{"seq": seq, **json.loads(row)} for seq, row in self.db.execute(sql, args)]

    def last_decision(self) -> int:
        row = self.db.execute("SELECT MAX(seq) FROM decisions").fetchone()
        return int(row[0] or 0)

    def last_batch(self) -> int:
        row = self.db.execute("SELECT MAX(batch) FROM inputs").fetchone()
        return int(row[0] or 0)

    # ------------------------------------------------------------------ writes

    @staticmethod
    def add_input(
        db: sqlite3.Connection,
        batch: int,
        kind: str,
        uid: str,
        event: dict[str, Any],
        applied: bool,
    ) -> None:
        db.execute(
            "INSERT INTO inputs (batch, kind, id, event, applied) VALUES (?, ?, ?, ?, ?)",
            (batch, kind, uid, json.dumps(event, allow_nan=False), int(applied)),
        )

    @staticmethod
    def mark_applied(db: sqlite3.Connection, batch: int) -> None:
        db.execute("UPDATE inputs SET applied = 1 WHERE batch = ?", (batch,))

    def decisions_by_batch(self) -> dict[int, list[dict[str, Any]]]:
        out: dict[int, list[dict[str, Any]]] = {}
        for batch, row in self.db.execute("SELECT batch, row FROM decisions ORDER BY seq"):
            out.setdefault(int(batch), []).append(json.loads(row))
        return out

    @staticmethod
    def add_decision(db: sqlite3.Connection, batch: int, row: dict[str, Any]) -> None:
        db.execute(
            "INSERT INTO decisions (batch, row) VALUES (?, ?)",
            (batch, json.dumps(row, allow_nan=False)),
        )

    @staticmethod
    def put_operation(db: sqlite3.Connection, op: OperationRow) -> None:
        db.execute(
            "INSERT INTO operations (id, operator, request_id, body, state, version, ovn, path, "
            "reason) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT(id) DO UPDATE SET "
            "state = excluded.state, version = excluded.version, ovn = excluded.ovn, "
            "path = excluded.path, reason = excluded.reason",
            (
                op.id,
                op.operator,
                op.request_id,
                op.body,
                op.state,
                op.version,
                op.ovn,
                None if op.path is None else json.dumps(op.path, allow_nan=False),
                op.reason,
            ),
        )

    @staticmethod
    def put_constraint(db: sqlite3.Connection, row: ConstraintRow) -> None:
        db.execute(
            "INSERT INTO constraints (id, body, replanned, contingent) VALUES (?, ?, ?, ?) "
            "ON CONFLICT(id) DO UPDATE SET replanned = excluded.replanned, "
            "contingent = excluded.contingent",
            (
                row.id,
                row.body,
                None if row.replanned is None else json.dumps(row.replanned),
                None if row.contingent is None else json.dumps(row.contingent),
            ),
        )
