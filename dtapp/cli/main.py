"""The ``dtapp`` command line: ``validate``, ``generate``, ``plan``, ``bench``, ``show``,
``import``, ``export`` and ``plugins``.

Bad input gets one line on stderr naming the offending JSON path or flag and exit code 2,
never a traceback; output files are written atomically. Machine-readable output (``--json``,
``-o -``) goes to stdout, everything else to stderr.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from dtapp.cli.commands import COMMANDS
from dtapp.cli.exits import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE
from dtapp.cli.parser import build_parser
from dtapp.errors import DtappError


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dtapp`` console script; returns the exit code."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return COMMANDS[args.command](args)
    except SystemExit as done:
        return done.code if isinstance(done.code, int) else EXIT_USAGE
    except DtappError as err:
        print(f"dtapp: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("dtapp: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_OK
