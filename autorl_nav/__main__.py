"""`python -m autorl_nav`: the `autorl-nav` command line."""

import sys

from autorl_nav.cli import main

if __name__ == "__main__":
    sys.exit(main())
