"""The plugin manager: built-in parts first, then third-party plugins, then a spec check.

Built-ins are registered by module name, like any plugin, so none is special for shipping
with dtapp; third-party plugins are modules or objects named in the entry-point group
``dtapp`` (set ``DTAPP_DISABLE_PLUGIN_AUTOLOAD=1`` to skip them).
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass, field
from functools import cache

import pluggy

from dtapp import hookspecs
from dtapp.registry import Registry

BUILTIN_PLUGINS: tuple[str, ...] = (
    "dtapp.plugins.conflict_checkers",
    "dtapp.plugins.generators",
    "dtapp.plugins.pruning",
    "dtapp.plugins.planners",
    "dtapp.plugins.neighbourhoods",
    "dtapp.plugins.solvers",
)

KINDS: dict[str, str] = {
    "solver": "dtapp_register_solvers",
    "planner": "dtapp_register_planners",
    "pruning": "dtapp_register_pruning_rules",
    "neighbourhood": "dtapp_register_neighbourhoods",
    "conflict-checker": "dtapp_register_conflict_checkers",
    "generator": "dtapp_register_generators",
}
"""Kind of part -> the hook that registers parts of that kind."""


@dataclass
class Parts:
    """Every registered part, by kind."""

    manager: pluggy.PluginManager
    registries: dict[str, Registry] = field(default_factory=dict)

    def __getitem__(self, kind: str) -> Registry:
        return self.registries[kind]


def get_plugin_manager(*, autoload: bool | None = None) -> pluggy.PluginManager:
    """A new manager with dtapp's hooks, the built-ins and (unless disabled) entry points."""
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    for name in BUILTIN_PLUGINS:
        pm.register(importlib.import_module(name), name=name)
    if autoload is None:
        autoload = not os.environ.get("DTAPP_DISABLE_PLUGIN_AUTOLOAD")
    if autoload:
        pm.load_setuptools_entrypoints(hookspecs.PROJECT)
    pm.check_pending()
    return pm


def collect_parts(pm: pluggy.PluginManager) -> Parts:
    """Call every registration hook; each plugin's parts are tagged with its name."""
    parts = Parts(manager=pm)
    for kind, hook_name in KINDS.items():
        registry = Registry(kind)
        hook = getattr(pm.hook, hook_name)
        for impl in reversed(hook.get_hookimpls()):
            registry.current_plugin = pm.get_name(impl.plugin) or repr(impl.plugin)
            impl.function(registry=registry)
        registry.current_plugin = ""
        parts.registries[kind] = registry
    return parts


@cache
def default_parts() -> Parts:
    """The parts of the default plugin manager, built once per process."""
    return collect_parts(get_plugin_manager())
