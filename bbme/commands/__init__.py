"""The ``bbme`` subcommands, one module each (see :mod:`bbme.cli`)."""
