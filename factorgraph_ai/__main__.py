"""``python -m factorgraph_ai``: the same command line as ``fgai``."""

import sys

from .cli import main

if __name__ == "__main__":  # importing this module (docs tools do) must not run the CLI
    sys.exit(main())
