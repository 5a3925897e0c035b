"""``python -m sglib``: the same entry point as the ``sglib`` console script."""

from sglib.cli import main

raise SystemExit(main())
