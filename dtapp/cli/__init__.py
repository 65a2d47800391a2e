"""The ``dtapp`` command line: ``validate``, ``generate``, ``plan``, ``bench``, ``show``,
``import``, ``export`` and ``plugins`` (:mod:`dtapp.cli.main`)."""

from dtapp.cli.main import main

__all__ = ["main"]
