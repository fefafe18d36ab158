"""``python -m graphnav.cli``: the ``graphnav`` command."""

import sys

from graphnav.cli.commands import main

__all__: list[str] = []

sys.exit(main())
