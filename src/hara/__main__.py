"""`python -m hara` runs the `hara` command."""

import sys

from hara.cli import main

sys.exit(main())
