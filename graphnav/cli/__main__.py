import sys

from graphnav.cli.commands import main

sys.exit(main())
