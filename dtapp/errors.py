"""Errors dtapp reports to its users: one line, starting with where the problem is."""

from __future__ import annotations


class DtappError(Exception):
    """Base of every error dtapp reports as a one-line message (CLI exit code 2)."""


class ScenarioError(DtappError, ValueError):
    """A scenario that cannot be read or breaks a rule of ``dtapp-scenario/1``.

    The message starts with the JSON path of the first offending value, e.g.
    ``uavs[12].speed: must be > 0, got -1``.
    """


class SolutionError(DtappError, ValueError):
    """A solution file that cannot be read, or is not of the ``dtapp-solution/1`` shape.

    Only the file's form is judged here; whether its plan is valid is the validator's job.
    """


class EventsError(DtappError, ValueError):
    """A request stream (``dtapp-events/1``) line that cannot be read or breaks its rules.

    The message starts with the line number, then the JSON path, e.g.
    ``line 7: uav.t_init: must be >= t (120.5), got 100``.
    """
