"""``python -m wcopt.cli``: the command line."""

import sys

from wcopt.cli.commands import main

sys.exit(main())
