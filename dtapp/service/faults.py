"""Fault injection for the crash tests: ``DTAPP_SERVICE_FAULT=POINT[@N]`` makes the server
kill itself with SIGKILL the ``N``-th time (default 1) it reaches ``POINT``, as a power cut
would stop it there. Nothing else sets it; unset, :meth:`Faults.hit` does nothing.

The points: ``before-commit`` (a batch planned, nothing written), ``after-commit`` (a batch
committed, not yet answered), ``constraint-journaled`` (a constraint written, its
replanning not started), ``constraint-before-commit`` (its replanning done in memory, not
written).
"""

from __future__ import annotations

import os
import signal

FAULT_ENV = "DTAPP_SERVICE_FAULT"
POINTS = ("before-commit", "after-commit", "constraint-journaled", "constraint-before-commit")


class Faults:
    def __init__(self, spec: str | None) -> None:
        self.point: str | None = None
        self.left = 0
        if spec:
            point, _, count = spec.partition("@")
            if point not in POINTS:
                raise ValueError(f"{FAULT_ENV}: unknown point {point!r} (one of {POINTS})")
            self.point, self.left = point, int(count or 1)

    @staticmethod
    def from_env() -> Faults:
        return Faults(os.environ.get(FAULT_ENV))

    def hit(self, point: str) -> None:
        if point != self.point:
            return
        self.left -= 1
        if self.left == 0:
            os.kill(os.getpid(), signal.SIGKILL)
