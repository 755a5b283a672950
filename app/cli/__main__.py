"""``python -m app.cli``: the command line, as the ``baseplace`` script runs it."""

import sys

from app.cli import main

sys.exit(main())
