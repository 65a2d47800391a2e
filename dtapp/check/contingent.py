"""Contingent operations (FORMATS.md, "Request streams", C4): an approved flight that a
no-fly zone announced later makes impossible to keep valid. It keeps its path, and the
airspace's solution lists it under ``"x-contingent": {"<id>": "<reason>"}``; the reason
names the rule and the zone, and only that zone's rule-4 breach is then allowed.

The reason reads ``rule 4: no-fly zone "<id>" ...``: the zone's id in JSON quotes, so any
id can be read back (:func:`contingent_zones`). An operation that a second zone cuts too
adds a second such clause after ``"; "``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from typing import Any

CONTINGENT_KEY = "x-contingent"
_ZONE = re.compile(r'(?:^|; )rule 4: no-fly zone ("(?:[^"\\]|\\.)*")')


def contingent_reason(zone_id: str, detail: str, before: str | None = None) -> str:
    """The reason of an operation that now breaks rule 4 for the zone ``zone_id``, after the
    clauses of its earlier reason ``before`` (when it was contingent already)."""
    clause = f"rule 4: no-fly zone {json.dumps(zone_id)} {detail.replace('; ', ', ')}"
    return clause if not before else f"{before}; {clause}"


def contingent_zones(reason: str) -> set[str]:
    """The zones a contingent reason names (none when it names none)."""
    return {json.loads(m.group(1)) for m in _ZONE.finditer(reason)}


def contingent_map(extensions: Mapping[str, Any]) -> tuple[dict[str, str], str | None]:
    """The ``x-contingent`` record of a solution's extensions, and a complaint when it is not
    an object of reasons."""
    value = extensions.get(CONTINGENT_KEY, {})
    if not isinstance(value, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in value.items()
    ):
        return {}, f"{CONTINGENT_KEY} must map UAV ids to reasons (strings)"
    return dict(value), None
