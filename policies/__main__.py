"""``python -m policies ...`` (and ``torchrun -m policies train ...``): the ``policies`` command line."""

import sys

from policies.cli import main

if __name__ == "__main__":
    sys.exit(main())
