"""What a scenario generator is: a typed, frozen config and a pure ``generate`` function.

The config's dataclass fields are the generator's options; the CLI turns each into a flag
(``agents`` -> ``--agents``, help from the field's ``metadata["help"]``, choices from a
``Literal`` type), and the Python API builds the same config directly. The same config
(seed included) must give the same scenario, byte for byte once saved.
"""

from __future__ import annotations

from typing import Any, Protocol

from dtapp.model import Scenario


class Generator(Protocol):
    """A scenario generator plugin."""

    config_type: type[Any]
    """The frozen dataclass of options; every field has a default."""

    def generate(self, config: Any) -> Scenario:
        """Build the scenario described by ``config``."""
        ...
