"""``python -m factorgraph_ai``: the same command line as ``fgai``."""

import sys

from .cli import main

sys.exit(main())
