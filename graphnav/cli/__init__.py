"""The ``graphnav`` command line."""

from graphnav.cli.commands import main

__all__ = ["main"]
