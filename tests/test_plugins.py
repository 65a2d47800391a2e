"""The plugin system: hooks documented, built-ins registered, outside plugins by entry point."""

from __future__ import annotations

import importlib.metadata
import inspect
import sys
import types
from typing import Any

import pytest

from dtapp import hookspecs
from dtapp.hookspecs import hookimpl
from dtapp.plugin_manager import KINDS, collect_parts, get_plugin_manager
from dtapp.registry import Registry, UnknownPartError


def test_every_hook_is_documented_and_has_a_kind() -> None:
    hooks = {
        name
        for name, _ in inspect.getmembers(hookspecs, inspect.isfunction)
        if name.startswith("dtapp_")
    }
    assert hooks == set(KINDS.values())
    for name in hooks:
        doc = inspect.getdoc(getattr(hookspecs, name)) or ""
        assert ":param registry:" in doc, name


def test_builtins_are_registered() -> None:
    parts = collect_parts(get_plugin_manager(autoload=False))
    assert parts["conflict-checker"].names() == ["taichi", "numpy-reference"]
    assert set(parts["generator"].names()) >= {"mcs", "city"}
    assert parts["conflict-checker"].get("taichi").plugin == "dtapp.plugins.conflict_checkers"


def test_unknown_part_names_the_known_ones() -> None:
    registry = Registry("planner")
    registry.add("a", lambda: 1, "first")
    with pytest.raises(UnknownPartError, match="unknown planner 'b' \\(known: a\\)"):
        registry.get("b")
    with pytest.raises(ValueError, match="registered twice"):
        registry.add("a", lambda: 2, "again")


class _FakeEntryPoint:
    def __init__(self, name: str, module: types.ModuleType) -> None:
        self.name = name
        self.group = "dtapp"
        self.value = module.__name__
        self._module = module

    def load(self) -> Any:
        return self._module


class _FakeDistribution:
    def __init__(self, ep: _FakeEntryPoint) -> None:
        self.entry_points = [ep]
        self.metadata = {"name": "dtapp-extra"}
        self.version = "1.0"

    @property
    def name(self) -> str:
        return "dtapp-extra"


def test_outside_plugin_through_an_entry_point(monkeypatch: pytest.MonkeyPatch) -> None:
    module = types.ModuleType("dtapp_extra_plugin")

    @hookimpl
    def dtapp_register_conflict_checkers(registry: Registry) -> None:
        registry.add("never", lambda: lambda *a: None, "reports nothing (for tests)")

    module.dtapp_register_conflict_checkers = dtapp_register_conflict_checkers  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, module.__name__, module)
    dist = _FakeDistribution(_FakeEntryPoint("extra", module))
    monkeypatch.setattr(importlib.metadata, "distributions", lambda: [dist])
    monkeypatch.delenv("DTAPP_DISABLE_PLUGIN_AUTOLOAD", raising=False)

    parts = collect_parts(get_plugin_manager())
    checkers = parts["conflict-checker"]
    assert "never" in checkers.names()
    assert checkers.get("never").plugin == "extra"
    assert checkers.create("never")() is None

    monkeypatch.setenv("DTAPP_DISABLE_PLUGIN_AUTOLOAD", "1")
    assert "never" not in collect_parts(get_plugin_manager())["conflict-checker"].names()


def test_importing_dtapp_does_not_start_taichi() -> None:
    import subprocess

    code = (
        "import sys, dtapp, dtapp.kernels.runtime as r;"
        "print(r.is_initialised(), 'taichi' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
