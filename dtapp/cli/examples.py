"""The built-in example scenarios (``--example NAME``): generated on demand from a fixed
seed, so that every process gets the same scenario."""

from __future__ import annotations

from typing import Any

EXAMPLES: dict[str, tuple[str, dict[str, Any]]] = {
    "mcs-100": ("mcs", {"agents": 100, "seed": 1}),
    "mcs-10": ("mcs", {"agents": 10, "seed": 1}),
    "city-50": ("city", {"agents": 50, "seed": 1}),
}
"""Built-in examples: name -> (generator, config fields)."""


def example_scenario(name: str) -> Any:
    """The built-in example scenario ``name`` (see :data:`EXAMPLES`)."""
    from dtapp.plugin_manager import default_parts

    generator_name, fields = EXAMPLES[name]
    generator = default_parts()["generator"].create(generator_name)
    return generator.generate(generator.config_type(**fields))
