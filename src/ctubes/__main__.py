"""``python -m ctubes``: the same as the ``ctubes`` command."""

import sys

from ctubes.cli import main

sys.exit(main())
