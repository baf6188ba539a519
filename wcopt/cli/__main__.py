"""``python -m wcopt.cli``: the command line."""

import sys

from wcopt.cli.process import main

sys.exit(main())
