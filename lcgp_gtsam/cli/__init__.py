"""The ``lcgp`` command line: one module per command, ``main`` in :mod:`lcgp_gtsam.cli.main`."""

from lcgp_gtsam.cli.main import main

__all__ = ["main"]
