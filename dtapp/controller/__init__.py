"""The controller (FORMATS.md, "Request streams"): requests decided in batches against the
approved airspace, constraints that replan what they cut, cancels, and the decision log."""

from dtapp.controller.config import DEFAULT_BATCH_WINDOW, ControllerConfig
from dtapp.controller.controller import Controller
from dtapp.controller.decisions import Decision, without_timing
from dtapp.controller.operations import MemoryArchive, Record, SpoolArchive

__all__ = [
    "DEFAULT_BATCH_WINDOW",
    "Controller",
    "ControllerConfig",
    "Decision",
    "MemoryArchive",
    "Record",
    "SpoolArchive",
    "without_timing",
]
