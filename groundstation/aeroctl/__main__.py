"""``python -m aeroctl``: the same command line as the ``aeroctl`` console script."""

import sys

from .cli import main

sys.exit(main())
