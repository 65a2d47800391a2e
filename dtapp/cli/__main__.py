"""``python -m dtapp.cli``: the ``dtapp`` command."""

from dtapp.cli.main import main

raise SystemExit(main())
