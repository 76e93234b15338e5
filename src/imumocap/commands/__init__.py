"""Subcommands of the ``imumocap`` command, one module each (see :mod:`imumocap.cli`)."""
