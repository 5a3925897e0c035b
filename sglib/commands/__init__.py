"""The ``sglib`` subcommands, one module per group; :mod:`sglib.cli` assembles them."""
